"""The tunables table: one name per quantity, every value checked, and adding a row is enough."""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
from importlib import resources

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from twsbr_core import tunables
from twsbr_core.params import ConfigError
from twsbr_core.scenario import load_scenario, scenario_from_mapping, scenario_value
from twsbr_core.tunables import (
    FLOAT,
    FLOATS,
    FROM_FIELD,
    INT,
    MAX_SAMPLES,
    RECORDS,
    REQUIRED,
    SCENARIO_ROWS,
    TUNABLES,
    UNSET,
    Range,
    Tunable,
    add_flags,
    closest,
    flag,
    flag_values,
    read_mapping,
    tunable,
)

#: A ROS 2 parameter name: tokens of [A-Za-z0-9_] joined by '.'.
ROS_PARAMETER = re.compile(r"[A-Za-z][A-Za-z0-9_]*(\.[A-Za-z][A-Za-z0-9_]*)*")


def _minimal(**extra):
    return {"name": "t", "duration": 1.0, **extra}


def test_one_name_one_flag_one_row() -> None:
    flags = [flag(n) for n in TUNABLES]
    assert len(set(flags)) == len(flags)  # no two names collapse onto one flag
    for name, row in TUNABLES.items():
        assert row.name == name and ROS_PARAMETER.fullmatch(name), name
    # Two quantities with the same leaf are told apart by their section, not by a synonym.
    assert {"control.torque_limit", "actuator.torque_limit"} <= set(TUNABLES)
    assert flag("control.torque_limit") == "--control-torque-limit"
    assert flag("actuator.torque_limit") == "--actuator-torque-limit"
    assert flag("rate") == "--rate"  # issue 12's `twsbr-launch --rate 100`


def test_every_row_is_complete() -> None:
    for name, row in TUNABLES.items():
        assert row.description and row.kind, name
        default = row.default_value()
        assert default is not FROM_FIELD, name
        if default is UNSET:
            assert row.unset or row.unset_from, f"{name}: unset must say what it means"
        if row.unset_from:
            assert row.unset_from in TUNABLES, name
        if row.kind in (FLOAT, INT, FLOATS):
            assert row.range is not None, f"{name}: every number has a documented range"
            assert math.isfinite(row.range.low) and math.isfinite(row.range.high), name
        if default not in (UNSET, REQUIRED) and row.kind != RECORDS:
            assert row.parse(default) == (tuple(default) if isinstance(default, list | tuple)
                                          else default), f"{name}: default out of its range"
        if row.kind == RECORDS:
            for key in row.fields:
                assert key.range is not None or key.choices, f"{name}.{key.name}"


def test_scenario_rows_feed_their_dataclass_field() -> None:
    base = load_scenario("paper_scenario_1")
    for name in SCENARIO_ROWS:
        value = scenario_value(base, name)  # the field exists and is reachable
        assert value is not None, name


@pytest.mark.parametrize("name", [n for n, r in SCENARIO_ROWS.items()
                                  if r.kind in (FLOAT, INT) and n != "duration"])
def test_each_scalar_key_reaches_the_scenario(name: str) -> None:
    row = tunable(name)
    low, high = row.range.low, row.range.high
    value = (low + high) / 2 if row.kind == FLOAT else int(low) + 1
    if name == "rate":
        value = 400.0  # inside the sample limit with duration 1 s
    scenario = scenario_from_mapping(tunables.set_path(_minimal(), name, value))
    assert scenario_value(scenario, name) == value


def test_shipped_scenarios_are_within_every_range() -> None:
    folder = resources.files("twsbr_core") / "scenarios"
    for path in folder.iterdir():
        if path.name.endswith(".yaml"):
            values = read_mapping(yaml.safe_load(path.read_text()), path.name)
            assert values["rate"] == 200.0 and "name" in values


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (_minimal(duration=1e308), "'duration' must be in (0, 3600] s, got 1e+308"),
        (_minimal(rate=1e12), "'rate' must be in [1, 10000] Hz, got 1000000000000.0"),
        (_minimal(control={"rate": 200.0}), "unknown key 'control.rate'; did you mean 'rate'?"),
        (_minimal(control={"torque_limt": 5.0}),
         "unknown key 'control.torque_limt'; did you mean 'control.torque_limit'?"),
        (_minimal(observer={"theta": math.nan}), "'observer.theta' must be finite, got nan"),
        (_minimal(observer={"theta": True}), "'observer.theta' must be a number, got True"),
        (_minimal(noise={"seed": 1.5}), "'noise.seed' must be an integer, got 1.5"),
        (_minimal(noise={"power": -1e-9}), "'noise.power' must be in [0, 1] SI^2 s"),
        (_minimal(slope={"changes": [{"time": 1, "value": 2.0}]}),
         "'slope.changes[0].value' must be in [-1.5, 1.5] rad, got 2.0"),
        (_minimal(reference={"x": {"moves": [{"start": 1, "distance": 1, "max_speed": 1,
                                              "max_accel": 1}]}}),
         "did you mean 'max_acceleration'?"),
        (_minimal(duration=3600.0, rate=1000.0), f"at most {MAX_SAMPLES} samples"),
        (_minimal(control={"sliding_poles": [-1.0, 2.0, -3.0]}),
         "'control.sliding_poles[1]' must be in [-10000, 0) 1/s, got 2.0"),
    ],
)
def test_bad_values_are_refused_naming_the_key(data, message) -> None:
    with pytest.raises(ConfigError) as info:
        scenario_from_mapping(data)
    assert message in str(info.value)


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_parse_accepts_exactly_the_finite_numbers_in_range(value: float) -> None:
    row = Tunable("x", FLOAT, "s", "test", Range(0.0, 10.0, low_open=True))
    ok = math.isfinite(value) and 0.0 < value <= 10.0
    if ok:
        assert row.parse(value) == value
    else:
        with pytest.raises(ConfigError, match="'x' must be"):
            row.parse(value)


def test_integers_pass_where_a_float_is_expected_and_arrays_become_tuples() -> None:
    assert tunable("rate").parse(100) == 100.0 and isinstance(tunable("rate").parse(100), float)
    assert tunable("control.sliding_poles").parse([-1, -2, -3]) == (-1.0, -2.0, -3.0)
    with pytest.raises(ConfigError, match="list of 3 numbers"):
        tunable("control.sliding_poles").parse([-1.0, -2.0])
    with pytest.raises(ConfigError, match="must be one of"):
        tunable("mode").parse("fast")


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("rate_hz", "rate"), ("control_rate", "rate"), ("lam", "control.lambda"),
        ("lambda", "control.lambda"), ("seed", "noise.seed"), ("noise_seed", "noise.seed"),
        ("psi_reference_mode", "control.psi_reference"), ("plant_model", "plant.model"),
        ("theta", "observer.theta"), ("timestep", "plant.step"),
        ("effort_limit", "actuator.torque_limit"), ("torque_limt", "control.torque_limit"),
    ],
)
def test_the_old_names_point_to_the_new_ones(old: str, new: str) -> None:
    assert closest(old, TUNABLES) == new


def test_reference_alpha_limit_has_a_home_of_its_own() -> None:
    scenario = scenario_from_mapping(_minimal(reference={"alpha_limit": 0.3}))
    assert scenario.alpha_limit == 0.3
    assert scenario.controller.bounds.alpha == scenario.observer.bounds.alpha == 0.6
    # Unset: the prolongation bound (what it always was).
    fallback = scenario_from_mapping(_minimal(control={"bounds": {"alpha": 0.5}}))
    assert fallback.alpha_limit == 0.5


def test_flags_parse_through_the_rows() -> None:
    names = ["rate", "control.law", "control.sliding_poles", "observer.start_at_measurement"]
    parser = argparse.ArgumentParser(allow_abbrev=False)
    add_flags(parser, names)
    args = parser.parse_args(["--rate", "100", "--control-sliding-poles", "-1", "-2", "-3",
                              "--observer-start-at-measurement", "true"])
    assert flag_values(args, names) == {
        "rate": 100.0, "control.sliding_poles": (-1.0, -2.0, -3.0),
        "observer.start_at_measurement": True,
    }  # fmt: skip
    with pytest.raises(SystemExit):
        parser.parse_args(["--control-law", "pid"])


def test_adding_a_tunable_is_one_row(monkeypatch: pytest.MonkeyPatch) -> None:
    """The README's developer-notes example: observer.p_max, with nothing else edited."""
    row = Tunable("observer.p_max", FLOAT, "", "Upper bound on the adaptation gain P of (7).",
                  tunables.positive(1e6), field="observer.p_max")
    monkeypatch.setitem(TUNABLES, row.name, row)
    monkeypatch.setitem(SCENARIO_ROWS, row.name, row)
    assert row.default_value() == 1e3  # read from ObserverConfig, not repeated
    scenario = scenario_from_mapping(_minimal(observer={"p_max": 500}))
    assert scenario.observer.p_max == 500.0
    with pytest.raises(ConfigError, match="'observer.p_max' must be in"):
        scenario_from_mapping(_minimal(observer={"p_max": -1}))
    with pytest.raises(ConfigError, match="did you mean 'observer.p_max'"):
        scenario_from_mapping(_minimal(observer={"p_mx": 500}))
    parser = argparse.ArgumentParser()
    add_flags(parser, [row.name])
    assert flag_values(parser.parse_args(["--observer-p-max", "500"]), [row.name]) == {
        "observer.p_max": 500.0}


def test_records_build_their_entries() -> None:
    scenario = scenario_from_mapping(_minimal(
        disturbance=[{"channel": "psi", "amplitude": 0.1, "frequency": 2.0}],
        slope={"changes": [{"time": 0.5, "value": 0.1}]},
    ))
    assert scenario.disturbance[0].channel == 1 and scenario.disturbance[0].phase == 0.0
    assert scenario.slope.changes[0].duration == 0.0
    assert dataclasses.is_dataclass(scenario.slope.changes[0])
