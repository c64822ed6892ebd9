"""The paper's two scenarios end to end (offline), and the scenario schema's validation."""

from __future__ import annotations

import dataclasses

import pytest

from twsbr_core.params import ConfigError
from twsbr_core.scenario import load_scenario, scenario_from_mapping, shipped_scenarios


def _minimal(**extra):
    return {"name": "t", "duration": 1.0, **extra}


def test_shipped_scenarios_load():
    assert {"paper_scenario_1", "paper_scenario_2"} <= set(shipped_scenarios())
    s1 = load_scenario("paper_scenario_1")
    assert s1.initial_state[1] == 0.5
    assert s1.observer.initial_estimate == (0.1, 0.24, 0.5, 0.5, 0.5, 0.0)
    assert s1.slope(19.99) == 0.0 and s1.slope(25.0) == pytest.approx(0.1)
    s2 = load_scenario("paper_scenario_2")
    assert s2.noise_power == 1e-9
    assert s2.delta_reference.sample(44.0)[0] == 0.0 and s2.delta_reference.sample(59.0)[0] == 1.0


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


def test_overrides_are_checked_like_the_file():
    scenario = load_scenario("paper_scenario_1", {"rate": 100, "observer.theta": 12.0})
    assert scenario.control_rate == 100.0 and scenario.observer.theta == 12.0
    assert scenario.controller == load_scenario("paper_scenario_1").controller
    with pytest.raises(ConfigError, match="'observer.theta' must be in"):
        load_scenario("paper_scenario_1", {"observer.theta": -1.0})
    with pytest.raises(ConfigError, match="'mode' is not a scenario key"):
        load_scenario("paper_scenario_1", {"mode": "realtime"})


def test_numbers_with_an_exponent_are_numbers(tmp_path):
    """YAML 1.2, as rcl reads params files: PyYAML alone would read 1e-9 as a string."""
    path = tmp_path / "exp.yaml"
    path.write_text("name: exp\nduration: 2\nnoise: {power: 1e-9}\n")
    assert load_scenario(path).noise_power == 1e-9
    path.write_text("name: exp\nduration: 1e308\n")
    with pytest.raises(ConfigError, match=r"'duration' must be in \(0, 3600\] s, got 1e\+308"):
        load_scenario(path)
