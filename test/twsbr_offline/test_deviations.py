"""The README's deviations section is what the code computes, and its analyses are right."""

from __future__ import annotations

import math

import numpy as np

from twsbr_core.scenario import load_scenario
from twsbr_offline.deviations import (
    BEGIN,
    END,
    after_settle,
    known_frequencies,
    render,
    slope_sensitivity,
    x_peak,
)
from twsbr_offline.simulation import simulate
from twsbr_testing.paths import README


def test_the_deviations_section_is_current():
    text = README.read_text(encoding="utf-8")
    assert text.count(BEGIN) == 1 and text.count(END) == 1
    assert text[text.index(BEGIN) : text.index(END) + len(END)] == render()


def test_known_frequencies_are_the_scenarios_own():
    assert known_frequencies(load_scenario("paper_scenario_2")) == {
        "observer.disturbance_model.x": [3.0],
        "observer.disturbance_model.psi": [2.0],
        "observer.disturbance_model.delta": [5.0],
    }


def test_observer_7_stays_above_its_lower_bound_on_scenario_2():
    """d2 / |d(F2 + G21 u)/d alpha| = 0.0085 rad is a lower bound of (7)'s slope error."""
    bound = 0.2 / abs(slope_sensitivity("physical"))
    assert 0.005 < bound < 0.009
    worst, outside, _ = after_settle(simulate(load_scenario("paper_scenario_2")))
    assert worst >= bound and outside > 0


def test_x_peak_is_the_amplitude_of_a_known_response():
    """x'' = -w0^2 x - 2 z w0 x' + d, d = a sin(w t): |x| = a / |w0^2 - w^2 + 2j z w0 w|."""
    w0, zeta = 4.0, 0.3
    closed_loop = np.zeros((6, 6))
    closed_loop[:3, 3:] = np.eye(3)
    closed_loop[3, 0], closed_loop[3, 3] = -(w0**2), -2 * zeta * w0
    closed_loop[4, 1] = closed_loop[5, 2] = -1.0
    closed_loop[4, 4] = closed_loop[5, 5] = -1.0
    scenario = load_scenario(
        "paper_scenario_1",
        {"disturbance": [{"channel": "x", "amplitude": 0.2, "frequency": 3.0}]},
    )
    expected = 0.2 / abs(w0**2 - 9.0 + 2j * zeta * w0 * 3.0)
    assert math.isclose(x_peak(closed_loop, scenario), expected, rel_tol=1e-6)
