"""The paper's two scenarios end to end (offline), and the scenario schema's validation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twsbr_core.metrics import SCENARIO_1_BOUNDS, result_metrics, result_series, run_verdict
from twsbr_core.params import ConfigError
from twsbr_core.scenario import load_scenario, scenario_from_mapping, shipped_scenarios
from twsbr_core.simulation import simulate


def test_shipped_scenarios_load():
    assert {"paper_scenario_1", "paper_scenario_2"} <= set(shipped_scenarios())
    s1 = load_scenario("paper_scenario_1")
    assert s1.initial_state[1] == 0.5
    assert s1.observer.initial_estimate == (0.1, 0.24, 0.5, 0.5, 0.5, 0.0)
    assert s1.slope(19.99) == 0.0 and s1.slope(25.0) == pytest.approx(0.1)
    s2 = load_scenario("paper_scenario_2")
    assert s2.noise_power == 1e-9
    assert s2.delta_reference.sample(44.0)[0] == 0.0 and s2.delta_reference.sample(59.0)[0] == 1.0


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


def test_noise_is_seeded_and_reproducible():
    scenario = load_scenario("paper_scenario_2").with_overrides(duration=1.0)
    a, b = simulate(scenario), simulate(scenario)
    np.testing.assert_array_equal(a.data, b.data)
    other = dataclasses.replace(scenario, noise_seed=99)
    assert not np.array_equal(simulate(other).column("y_x"), a.column("y_x"))


def _minimal(**extra):
    return {"name": "t", "duration": 1.0, **extra}


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (_minimal(observer={"theta": -1}), "observer.theta"),
        (_minimal(control={"law": "pid"}), "control.law"),
        (_minimal(control={"sliding_poles": [-1, -2]}), "control.sliding_poles"),
        (_minimal(plant={"mismatch": {"M_p": 0}}), "plant.mismatch.M_p"),
        (_minimal(robot={"M_p": -3}), "M_p"),
        (_minimal(slope={"changes": [{"time": 5}]}), "slope.changes[0]"),
        (_minimal(disturbance=[{"channel": "z", "amplitude": 1, "frequency": 1}]), "channel"),
        (_minimal(bogus=1), "bogus"),
        ({"duration": 1.0}, "name"),
        ({"name": "t"}, "duration"),
        (_minimal(initial_state=[0, 0.1]), "initial_state"),
        (_minimal(noise={"seed": -1}), "noise.seed"),
        (_minimal(observer={"start_at_measurement": "yes"}), "observer.start_at_measurement"),
    ],
)
def test_bad_scenarios_name_the_field(data, field):
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        scenario_from_mapping(data)


def test_observer_start_at_measurement_is_read():
    assert not scenario_from_mapping(_minimal()).observer.start_at_measurement
    data = _minimal(observer={"start_at_measurement": True})
    assert scenario_from_mapping(data).observer.start_at_measurement


def test_bad_scenario_file_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\nduration: [1\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_scenario(path)
    with pytest.raises(ConfigError, match="unknown scenario"):
        load_scenario("no_such_scenario")


def test_parameter_mismatch_changes_only_the_true_plant():
    base = load_scenario("paper_scenario_1")
    mismatched = dataclasses.replace(base, mismatch={"M_p": 1.2})
    assert mismatched.true_robot.M_p == pytest.approx(1.2 * base.robot.M_p)
    assert mismatched.robot == base.robot
