"""The disturbance-aware observer through the offline loop: scenario 2 against the
scenario-1 bounds, the compiled loop against the classes, observer (7) untouched when off."""

from __future__ import annotations

import numpy as np
import pytest

from twsbr_core.disturbance_observer import DisturbanceObserver
from twsbr_core.loop import ClosedLoop
from twsbr_core.observer import AdaptiveObserver
from twsbr_core.scenario import load_scenario
from twsbr_offline.batch import simulate_batch
from twsbr_offline.metrics import result_metrics, result_series, run_verdict
from twsbr_offline.simulation import simulate

#: Scenario 2's d1, d2, d3 frequencies [rad/s], as the observer is told them.
KNOWN = {
    "observer.disturbance_model.x": [3.0],
    "observer.disturbance_model.psi": [2.0],
    "observer.disturbance_model.delta": [5.0],
}


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))


def _verdict(scenario):  # noqa: ANN001, ANN202
    result = simulate(scenario)
    return run_verdict(result_series(result), result_metrics(result))


def test_scenario_2_meets_the_scenario_1_bounds_with_the_disturbance_model():
    """The issue's acceptance: x < 0.05 m after 5 s, alpha-hat within 0.005 rad 2 s after the
    slope change and from then on; observer (7) on the same run fails the slope bound."""
    with_model = _verdict(load_scenario("paper_scenario_2", KNOWN))
    assert with_model.passed, with_model.summary()
    x_check, alpha_check = with_model.checks
    assert x_check.value < 0.05 and alpha_check.value <= 2.0
    without = _verdict(load_scenario("paper_scenario_2"))
    assert without.passed is False and without.checks[1].passed is False, without.summary()


def test_compiled_loop_equals_the_classes_with_the_disturbance_model():
    scenario = load_scenario("paper_scenario_2", KNOWN).with_overrides(duration=6.0)
    loop = ClosedLoop.from_scenario(scenario)
    assert isinstance(loop.observer, DisturbanceObserver)
    assert _same(simulate(scenario).data, loop.run())


@pytest.mark.parametrize("plant", ["physical", "paper"])
def test_observer_7_is_unchanged_beside_a_disturbance_aware_robot(plant: str):
    """Off (the default) the loop runs observer (7): the same numbers alone, in a batch next
    to a robot with the disturbance model, and on the classes."""
    default = load_scenario("paper_scenario_2").with_overrides(duration=6.0, plant=plant)
    aware = load_scenario("paper_scenario_2", KNOWN).with_overrides(duration=4.0, plant=plant)
    loop = ClosedLoop.from_scenario(default)
    assert type(loop.observer) is AdaptiveObserver
    classes = loop.run()
    batch = list(simulate_batch([aware, default, aware], chunk_size=3))
    assert _same(batch[1].data, classes)
    assert _same(simulate(default).data, classes)
    assert not _same(batch[0].data[:, :], classes[: len(batch[0].data)])
