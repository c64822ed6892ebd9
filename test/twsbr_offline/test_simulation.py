"""The paper's two scenarios end to end (offline), and the scenario schema's validation."""

from __future__ import annotations

import pytest

from twsbr_core.scenario import load_scenario
from twsbr_offline.metrics import SCENARIO_1_BOUNDS, result_metrics, result_series, run_verdict
from twsbr_offline.simulation import simulate


@pytest.mark.parametrize("plant", ["physical", "paper"])
@pytest.mark.parametrize("rate", [200.0, 1000.0])
def test_default_law_and_observer_meet_scenario_1(plant, rate):
    scenario = load_scenario("paper_scenario_1").with_overrides(plant=plant, control_rate=rate)
    result = simulate(scenario)
    metrics = result_metrics(result)
    bounds = SCENARIO_1_BOUNDS
    assert not metrics["fell"]
    assert metrics["x_max_abs_error_m"] < bounds.x_error_m
    # After the slope change, |alpha-hat - alpha| < 0.005 rad within 2 s and from then on.
    assert metrics["alpha_settle_s"] is not None
    assert metrics["alpha_settle_s"] < bounds.alpha_settle_s
    assert metrics["alpha_final_abs_error_rad"] < bounds.alpha_error_rad
    assert run_verdict(result_series(result), metrics).passed is True  # the report's verdict


@pytest.mark.parametrize("plant", ["physical", "paper"])
def test_default_law_balances_scenario_2_within_its_disturbance_limits(plant):
    """Scenario 2's disturbances are ten times larger on the pitch; see README for the limits.

    d2 = -0.2 cos(2t) rad/s^2 on psi'' is, to observer (7), indistinguishable from a slope
    oscillation of about +-0.008 rad (inside its adaptation bandwidth ~theta), and the unmatched
    d1 moves x by a few cm: measured bounds, not the scenario-1 ones.
    """
    metrics = result_metrics(
        simulate(load_scenario("paper_scenario_2").with_overrides(plant=plant))
    )
    assert not metrics["fell"]
    assert metrics["x_max_abs_error_m"] < 0.08
    assert metrics["alpha_final_abs_error_rad"] < 0.012
    assert metrics["delta_max_abs_error_rad"] < 0.05


@pytest.mark.parametrize("plant", ["physical", "paper"])
def test_paper_law_falls_in_scenario_1(plant):
    scenario = load_scenario("paper_scenario_1").with_overrides(plant=plant, law="paper")
    result = simulate(scenario)
    assert result.fell
    assert result.sim_seconds < 5.0
