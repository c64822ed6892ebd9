"""Monte Carlo runs: the --vary language, seeded sampling, scenarios, the CLI, the README table."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twsbr_core.params import ConfigError
from twsbr_core.scenario import load_scenario
from twsbr_offline import montecarlo
from twsbr_offline.metrics import final_mean_offset, torque_total_variation
from twsbr_offline.montecarlo import (
    DEFAULT_VARY,
    Distribution,
    Draw,
    VarySpec,
    parse_spec,
    parse_specs,
    read_runs_csv,
    sample_draws,
    scenario_for_draw,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------------------------
# Sampling.
bounds = st.tuples(
    st.floats(-1.0, 1.0, allow_nan=False), st.floats(1e-6, 1.0, allow_nan=False)
).map(lambda lw: (lw[0], lw[0] + lw[1]))


# --------------------------------------------------------------------------------------------
# Scenarios.
BASE = load_scenario("paper_scenario_1")


def _differences(a: object, b: object) -> set[str]:
    return {
        f.name
        for f in dataclasses.fields(a)  # type: ignore[arg-type]
        if getattr(a, f.name) != getattr(b, f.name)
    }


# --------------------------------------------------------------------------------------------
# The command line.
def _cli(out: Path, *extra: str) -> int:
    return montecarlo.main(
        ["--scenario", "paper_scenario_1", "--n", "3", "--duration", "6", "--seed", "5",
         "--quiet", "--out", str(out), *extra]
    )  # fmt: skip


@pytest.fixture(scope="module")
def mc_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mc") / "run"
    assert _cli(out) == 0
    return out


# --------------------------------------------------------------------------------------------
# The spec language.
@pytest.mark.parametrize(
    ("text", "name", "kind", "args"),
    [
        ("slope=uniform(-0.3,0.3)", "slope", "uniform", (-0.3, 0.3)),
        (" mismatch.M_p = normal( 1 , 0.05 ) ", "mismatch.M_p", "normal", (1.0, 0.05)),
        ("noise_power=choice(0,1e-9)", "noise_power", "choice", (0.0, 1e-9)),
        ("initial.psi=constant(0.2)", "initial.psi", "constant", (0.2,)),
        ("estimate.x_dot=-0.5", "estimate.x_dot", "constant", (-0.5,)),
        ("slope_ramp=choice(0)", "slope_ramp", "choice", (0.0,)),
    ],
)
def test_good_specs(text: str, name: str, kind: str, args: tuple[float, ...]) -> None:
    spec = parse_spec(text)
    assert spec == VarySpec(name, Distribution(kind, args))
    assert parse_spec(str(spec)) == spec  # the canonical text parses back


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("slope", "expected NAME=DIST"),
        ("slope=", "expected DIST"),
        ("mass=uniform(0,1)", "unknown quantity 'mass'"),
        ("mismatch.mass=1.1", "unknown quantity"),
        ("initial.theta=0.1", "unknown quantity"),
        ("slope=gauss(0,1)", "unknown distribution 'gauss'"),
        ("slope=uniform(0.3,-0.3)", "LOW < HIGH"),
        ("slope=uniform(0)", "takes 2 argument(s), got 1"),
        ("slope=choice()", "one or more"),
        ("slope=uniform(0,x)", "'x' is not a number"),
        ("slope=uniform(0,inf)", "not a number"),
        ("slope=normal(0,0)", "STD > 0"),
        ("slope=uniform(-2,2)", "|v| < pi/2"),
        ("mismatch.M_p=uniform(-0.1,1.2)", "> 0"),
        ("noise_power=choice(0,-1e-9)", ">= 0"),
        ("slope_time=-1", ">= 0"),
    ],
)
def test_bad_specs_name_the_spec(text: str, reason: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_spec(text)
    assert repr(text) in str(info.value)
    assert reason in str(info.value)


def test_a_quantity_twice_is_an_error() -> None:
    with pytest.raises(ConfigError, match="more than once"):
        parse_specs(["slope=0.1", "slope=uniform(0,0.2)"])


def test_every_listed_quantity_parses() -> None:
    for name in montecarlo.quantity_names():
        assert parse_spec(f"{name}=constant(1.0)").name == name


def test_a_normal_draw_outside_the_domain_names_spec_and_run() -> None:
    specs = parse_specs(["mismatch.M_p=normal(0.1,1)"])
    with pytest.raises(ConfigError, match=r"mismatch.M_p=normal\(0.1,1.0\).*run \d+ drew"):
        sample_draws(specs, 0, 50)


@settings(max_examples=40, deadline=None)
@given(bounds=bounds, seed=st.integers(0, 2**32), n=st.integers(1, 20))
def test_uniform_draws_stay_in_bounds(bounds: tuple[float, float], seed: int, n: int) -> None:
    low, high = bounds
    specs = parse_specs([f"initial.psi=uniform({low!r},{high!r})"])
    for draw in sample_draws(specs, seed, n):
        assert low <= draw.values["initial.psi"] <= high


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32), n=st.integers(1, 12), split=st.integers(0, 12))
def test_draws_depend_on_seed_and_index_only(seed: int, n: int, split: int) -> None:
    specs = parse_specs(DEFAULT_VARY)
    whole = sample_draws(specs, seed, n)
    split = min(split, n)
    assert whole == sample_draws(specs, seed, split) + sample_draws(
        specs, seed, n - split, start=split
    )
    # Another spec does not change the draws of the others.
    more = sample_draws((*specs, parse_spec("slope_time=uniform(10,20)")), seed, n)
    for a, b in zip(whole, more):
        assert all(b.values[k] == v for k, v in a.values.items())
        assert a.noise_seed == b.noise_seed


def test_seeds_differ_and_choice_hits_every_value() -> None:
    specs = parse_specs(["noise_power=choice(0,1e-9,2e-9)"])
    draws = sample_draws(specs, 3, 200)
    assert {d.values["noise_power"] for d in draws} == {0.0, 1e-9, 2e-9}
    assert len({d.noise_seed for d in draws}) == 200
    assert sample_draws(specs, 4, 5) != draws[:5]


def test_a_mismatch_draw_changes_the_true_robot_only() -> None:
    scenario = scenario_for_draw(BASE, Draw(4, {"mismatch.M_p": 1.2, "mismatch.J_p": 0.9}, 11))
    assert _differences(scenario, BASE) == {"name", "mismatch", "noise_seed"}
    assert scenario.robot == BASE.robot  # the controller's nominal parameters
    assert scenario.true_robot.M_p == pytest.approx(1.2 * BASE.robot.M_p)
    assert scenario.true_robot.J_p == pytest.approx(0.9 * BASE.robot.J_p)
    assert scenario.true_robot.M_r == BASE.robot.M_r
    assert (scenario.name, scenario.noise_seed) == ("paper_scenario_1#4", 11)


def test_slope_disturbance_noise_and_initial_draws() -> None:
    values = {
        "slope": -0.25,
        "disturbance_scale": 2.0,
        "noise_power": 1e-9,
        "initial.psi": -0.3,
        "estimate.psi": 0.1,
    }
    scenario = scenario_for_draw(BASE, Draw(0, values, 5))
    assert _differences(scenario, BASE) == {
        "name", "noise_seed", "slope", "disturbance", "noise_power", "initial_state", "observer",
    }  # fmt: skip
    assert scenario.slope(0.0) == BASE.slope(0.0) == 0.0
    assert scenario.slope(20.5) == pytest.approx(-0.125)  # the scenario's 1 s ramp at 20 s
    assert scenario.slope(60.0) == -0.25
    assert [d.amplitude for d in scenario.disturbance] == [
        2 * d.amplitude for d in BASE.disturbance
    ]
    assert scenario.initial_state == (0.0, -0.3, 0.0, 0.0, 0.0, 0.0)
    assert scenario.observer.initial_estimate[1] == 0.1
    assert scenario.observer.theta == BASE.observer.theta
    step = scenario_for_draw(BASE, Draw(0, {"slope_time": 8.0, "slope_ramp": 0.0}, 5))
    assert (step.slope(7.99), step.slope(8.0)) == (0.0, 0.1)  # the scenario's final slope


# --------------------------------------------------------------------------------------------
# Metrics added for Monte Carlo.
def test_torque_total_variation_and_final_offset() -> None:
    t = np.arange(0.0, 10.01, 0.5)
    c_psi = np.where(t > 5.0, np.where(np.arange(t.size) % 2, 1.0, -1.0), 50.0)
    series = {"t": t, "c_psi": c_psi, "c_delta": np.full_like(t, 3.0)}
    total, rate = torque_total_variation(series)
    n_late = int(np.count_nonzero(t > 5.0))
    assert total == pytest.approx(2.0 * (n_late - 1))  # the jump into the window not counted
    assert rate == pytest.approx(total / (10.0 - 5.5))
    assert torque_total_variation({**series, "t": t * 0.4}) == (None, None)
    series = {"t": t, "x": np.sin(2 * np.pi * t) + 0.25, "x_r": np.zeros_like(t)}
    assert final_mean_offset(series, "x", "x_r", window=2.0) == pytest.approx(0.25)
    assert final_mean_offset(series, "x", "x_r", window=6.0) is None


def test_cli_writes_runs_summary_and_figures(mc_run: Path) -> None:
    rows = read_runs_csv(mc_run / "runs.csv")
    header = (mc_run / "runs.csv").read_text().splitlines()[0].split(",")
    names = [parse_spec(s).name for s in DEFAULT_VARY]
    assert header == ["index", "noise_seed", *names, "success", *montecarlo.METRIC_COLUMNS]
    assert [r["index"] for r in rows] == [0.0, 1.0, 2.0]
    for row in rows:
        assert row["success"] == (
            row["fell"] == 0 and row["x_max_abs_error_m"] is not None
            and row["x_max_abs_error_m"] < 0.1
        )  # fmt: skip
        assert row["sim_seconds"] == pytest.approx(6.0) or row["fell"]
    summary = json.loads((mc_run / "summary.json").read_text())
    assert summary["n"] == 3 and summary["seed"] == 5 and summary["law"] == "coupled"
    assert summary["vary"] == [str(parse_spec(s)) for s in DEFAULT_VARY]
    assert summary["successes"] == sum(r["success"] for r in rows)
    assert summary["success_rate"] == pytest.approx(summary["successes"] / 3)
    assert summary["fell"] == sum(r["fell"] for r in rows)
    x_err = [r["x_max_abs_error_m"] for r in rows if r["x_max_abs_error_m"] is not None]
    stats = summary["percentiles"]["x_max_abs_error_m"]
    assert stats["n"] == len(x_err) and stats["max"] == pytest.approx(max(x_err))
    assert stats["p50"] == pytest.approx(float(np.median(x_err)))
    pngs = sorted(p.name for p in (mc_run / "figures").iterdir())
    assert len(pngs) == len(montecarlo.HISTOGRAM_METRICS) + len(DEFAULT_VARY)
    for name in pngs:
        assert (mc_run / "figures" / name).read_bytes()[:8] == PNG_MAGIC
    assert not list(mc_run.parent.glob(".*tmp"))  # no temp folder left


def test_same_seed_same_csv_whatever_the_chunking(mc_run: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    assert _cli(again, "--chunk-size", "2", "--no-figures") == 0
    assert (again / "runs.csv").read_bytes() == (mc_run / "runs.csv").read_bytes()
    assert not (again / "figures").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--vary", "slope=uniform(1,0)"], "'slope=uniform(1,0)'"),
        (["--vary", "mass=1"], "unknown quantity"),
        (["--control-law", "pid"], "'control.law' must be one of"),
        (["--law", "lqr"], "did you mean --control-law?"),
        (["--noise-seed", "3"], "unrecognized arguments"),  # each run draws its own
        (["--n", "0"], "--n"),
    ],
)
def test_cli_errors_leave_no_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    out = tmp_path / "out"
    argv = ["--scenario", "paper_scenario_1", "--n", "2", "--out", str(out), *args]
    assert montecarlo.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("twsbr-montecarlo: error:") and message in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_success_rule() -> None:
    assert montecarlo.is_success({"fell": False, "x_max_abs_error_m": 0.099})
    assert not montecarlo.is_success({"fell": False, "x_max_abs_error_m": 0.1})
    assert not montecarlo.is_success({"fell": True, "x_max_abs_error_m": 0.01})
    assert not montecarlo.is_success({"fell": False, "x_max_abs_error_m": None})
    assert math.isclose(montecarlo.SUCCESS_X_ERROR_M, 0.1)


def test_progress_bar_follows_the_fraction(capsys: pytest.CaptureFixture[str]) -> None:
    from twsbr_offline.cli import progress_bar

    assert progress_bar(4, False) == (None, None)
    update, bar = progress_bar(4, True, unit="run")
    assert update is not None
    update(0.5)
    update(0.25)  # never backwards
    assert bar.n == 2
    update(2.0)
    assert bar.n == 4
    bar.close()
    assert "run" in capsys.readouterr().err


def test_progress_reaches_one_across_chunks() -> None:
    fractions: list[float] = []
    base = BASE.with_overrides(duration=0.5)
    specs = parse_specs(["slope=0.1"])
    mc = montecarlo.run_montecarlo(base, specs, 3, 1, progress=fractions.append, chunk_size=2)
    assert [r["index"] for r in mc.rows] == [0, 1, 2]
    assert fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)
