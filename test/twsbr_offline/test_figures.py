"""twsbr-simulate in-process: outputs, CSV round trip, figures, errors, atomic output folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from twsbr_core.scenario import load_scenario
from twsbr_offline.figures import write_figures
from twsbr_offline.metrics import result_series
from twsbr_offline.simulation import simulate
from twsbr_testing.figures import FIGURES

TRUTH = ("x", "psi", "delta", "x_dot", "psi_dot", "delta_dot", "alpha")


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
