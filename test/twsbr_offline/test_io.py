"""twsbr-simulate in-process: outputs, CSV round trip, figures, errors, atomic output folder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from twsbr_core.loop import COLUMNS
from twsbr_core.scenario import load_scenario
from twsbr_offline.io import (
    atomic_output_dir,
    read_timeseries_csv,
    write_json_atomic,
    write_timeseries_csv,
)
from twsbr_offline.metrics import result_series
from twsbr_offline.simulation import simulate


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
