"""twsbr-simulate in-process: outputs, CSV round trip, figures, errors, atomic output folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest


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
        "name": "paper_scenario_1", "law": "robust", "plant_model": "physical",
        "control_model": "physical", "control_rate": 200.0, "duration": 6.0,
    }  # fmt: skip
    assert not (short_run / "figures").exists()
