"""twsbr-simulate in-process: outputs, CSV round trip, figures, errors, atomic output folder."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yaml

from twsbr_core import cli
from twsbr_core.figures import write_figures
from twsbr_core.io import (
    atomic_output_dir,
    read_timeseries_csv,
    write_json_atomic,
    write_timeseries_csv,
)
from twsbr_core.metrics import result_series
from twsbr_core.scenario import load_scenario
from twsbr_core.simulation import COLUMNS, simulate

FIGURES = {
    "fig_x.png", "fig_psi.png", "fig_delta.png", "fig_x_dot.png", "fig_psi_dot.png",
    "fig_delta_dot.png", "fig_alpha.png", "fig_torques.png", "fig_wheel_torques.png",
    "fig_sliding.png",
}  # fmt: skip
TRUTH = ("x", "psi", "delta", "x_dot", "psi_dot", "delta_dot", "alpha")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """6 s of paper_scenario_1 without figures; returns the output folder."""
    out = tmp_path_factory.mktemp("cli") / "run"
    code = cli.main(
        ["--scenario", "paper_scenario_1", "--duration", "6", "--no-figures", "--quiet",
         "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    return out


def test_metrics_json_keys(short_run: Path) -> None:
    metrics = json.loads((short_run / "metrics.json").read_text())
    for key in (
        "fell", "x_max_abs_error_m", "x_rms_error_m", "psi_ref_max_abs_error_rad",
        "delta_max_abs_error_rad", "alpha_final_abs_error_rad", "alpha_settle_s",
        "velocity_rmse", "torque_max_abs_Nm", "sim_seconds", "wall_seconds", "scenario",
    ):  # fmt: skip
        assert key in metrics, key
    assert set(metrics["velocity_rmse"]) == {"x_dot", "psi_dot", "delta_dot"}
    assert set(metrics["torque_max_abs_Nm"]) == {"c_psi", "c_delta", "c_left", "c_right"}
    assert metrics["fell"] is False
    assert metrics["sim_seconds"] == pytest.approx(6.0)
    assert metrics["wall_seconds"] > 0
    assert metrics["scenario"] == {
        "name": "paper_scenario_1", "law": "coupled", "plant_model": "physical",
        "control_model": "physical", "control_rate": 200.0, "duration": 6.0,
    }  # fmt: skip
    assert not (short_run / "figures").exists()


def test_timeseries_csv_round_trip_is_exact(short_run: Path) -> None:
    result = simulate(load_scenario("paper_scenario_1").with_overrides(duration=6.0))
    read = read_timeseries_csv(short_run / "timeseries.csv")
    assert list(read) == list(COLUMNS)
    for name, column in result_series(result).items():
        assert np.array_equal(read[name], column, equal_nan=True), name


def test_csv_round_trip_special_values(tmp_path: Path) -> None:
    values = np.array([0.1, -0.0, 1e-310, np.nan, np.inf, -np.inf, 1 / 3, 2.0**60])
    series = {"t": np.arange(len(values), dtype=float), "v": values}
    write_timeseries_csv(tmp_path / "a.csv", series, columns=("t", "v"))
    read = read_timeseries_csv(tmp_path / "a.csv")
    assert np.array_equal(read["v"], values, equal_nan=True)
    assert np.signbit(read["v"][1])


def test_run_with_figures(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert cli.main(["--scenario", "paper_scenario_1", "--duration", "2", "--quiet",
                     "--out", str(out)]) == 0  # fmt: skip
    written = {p.name for p in (out / "figures").iterdir()}
    assert written == FIGURES
    for name in written:
        assert (out / "figures" / name).read_bytes()[:8] == PNG_MAGIC
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temp folder left


def test_rerun_replaces_output(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    args = ["--scenario", "paper_scenario_1", "--duration", "0.5", "--no-figures", "--quiet"]
    assert cli.main([*args, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "timeseries.csv"]


def _bad_scenario(tmp_path: Path) -> Path:
    text = (resources.files("twsbr_core") / "scenarios" / "paper_scenario_1.yaml").read_text()
    data = yaml.safe_load(text)
    data["observer"]["theta"] = -1
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_bad_scenario_file_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _bad_scenario(tmp_path)
    out = tmp_path / "run"
    assert cli.main(["--scenario", str(bad), "--duration", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "observer.theta" in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


@pytest.mark.parametrize(
    "flags",
    [
        ["--scenario", "no_such_scenario"],
        ["--scenario", "paper_scenario_1", "--control-rate", "0"],
        ["--scenario", "paper_scenario_1", "--duration", "-1"],
        ["--scenario", "paper_scenario_1", "--law", "pid"],
        ["--scenario", "paper_scenario_1", "--bogus"],
    ],
)
def test_bad_flags_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str]
) -> None:
    out = tmp_path / "run"
    assert cli.main([*flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("twsbr-simulate: error:") and len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--list"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert "paper_scenario_1" in names and "paper_scenario_2" in names


def _truthless_series(duration: float = 1.0, all_nan: bool = False) -> dict[str, np.ndarray]:
    result = simulate(load_scenario("paper_scenario_1").with_overrides(duration=duration))
    series = result_series(result)
    for name in TRUTH:
        if all_nan:
            series[name] = np.full_like(series[name], np.nan)
        else:
            del series[name]
    return series


@pytest.mark.parametrize("all_nan", [False, True])
def test_figures_skip_ground_truth_panels(tmp_path: Path, all_nan: bool) -> None:
    figures = write_figures(_truthless_series(all_nan=all_nan), tmp_path / "figures")
    truth_panels = {"fig_x_dot", "fig_psi_dot", "fig_delta_dot", "fig_alpha"}
    assert set(figures.skipped) == truth_panels
    assert all(("all-NaN" if all_nan else "missing") in r for r in figures.skipped.values())
    written = {p.name for p in figures.written}
    # Position figures fall back to the measurements; torques and sliding need no truth.
    assert written == FIGURES - {f"{name}.png" for name in truth_panels}
    assert {p.name for p in (tmp_path / "figures").iterdir()} == written


def test_atomic_output_dir_failure_leaves_nothing(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with pytest.raises(RuntimeError), atomic_output_dir(out) as tmp:
        write_json_atomic(tmp / "metrics.json", {"a": 1})
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    out.mkdir()
    (out / "keep.txt").write_text("old")
    with pytest.raises(RuntimeError), atomic_output_dir(out) as tmp:
        (tmp / "new.txt").write_text("new")
        raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_write_json_atomic_strict(tmp_path: Path) -> None:
    path = write_json_atomic(tmp_path / "m.json", {"a": float("nan"), "b": np.float64(2.5)})
    assert json.loads(path.read_text()) == {"a": None, "b": 2.5}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]
