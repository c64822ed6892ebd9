"""Run metrics (``metrics.json``), computed from a time series of named columns.

The same function serves the offline simulator, the ROS launcher and the bag report: it only
needs the columns of :data:`twsbr_core.loop.COLUMNS` that it uses; a metric whose inputs
are missing (e.g. no ground truth from a real robot) is reported as ``None``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from twsbr_core.loop import FALL_PITCH

from .simulation import SimulationResult

#: Metrics ignore the first seconds (balancing from the initial lean, observer convergence).
TRANSIENT_S = 5.0
#: |alpha-hat - alpha| must stay below this [rad] for the slope estimate to count as settled.
ALPHA_TOLERANCE_RAD = 0.005


def slope_settle_times(t: np.ndarray, alpha: np.ndarray) -> list[float]:
    """Times [s] at which each change of the true slope is complete (from the alpha column)."""
    if len(alpha) < 2:
        return []
    moving = np.abs(np.diff(alpha)) > 1e-12
    ends = [
        i + 1
        for i in range(len(moving))
        if moving[i] and (i + 1 == len(moving) or not moving[i + 1])
    ]
    return [float(t[i]) for i in ends]


def settle_time(t: np.ndarray, error: np.ndarray, start: float, stop: float, tol: float) -> float:
    """Seconds after ``start`` until |error| stays below ``tol`` up to ``stop`` (inf if never)."""
    window = (t >= start) & (t < stop)
    if not window.any():
        return math.inf
    tw, ew = t[window], np.abs(error[window])
    bad = np.nonzero(ew >= tol)[0]
    if len(bad) == 0:
        return 0.0
    if bad[-1] == len(ew) - 1:
        return math.inf
    return float(tw[bad[-1] + 1] - start)


def _max_abs(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.max(np.abs(values))) if len(values) else None


def _rms(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values**2))) if len(values) else None


def compute_metrics(
    series: Mapping[str, np.ndarray], *, wall_seconds: float | None = None
) -> dict[str, Any]:
    """Metrics of one run. ``series`` maps column names (see COLUMNS) to equal-length arrays."""

    def col(name: str) -> np.ndarray | None:
        value = series.get(name)
        return None if value is None else np.asarray(value, dtype=float)

    t = col("t")
    if t is None or len(t) == 0:
        raise ValueError("time series has no samples")
    late = t > TRANSIENT_S

    def late_error(a: str, b: str, reducer: Any) -> float | None:
        ca, cb = col(a), col(b)
        if ca is None or cb is None or not late.any():
            return None
        return reducer((ca - cb)[late])

    psi = col("psi")
    fell = bool(
        psi is not None and (np.nanmax(np.abs(psi)) > FALL_PITCH or not np.isfinite(psi).all())
    )

    alpha, alpha_hat = col("alpha"), col("alpha_hat")
    alpha_final = alpha_settle = None
    if alpha is not None and alpha_hat is not None:
        alpha_final = float(abs(alpha_hat[-1] - alpha[-1]))
        settles = [
            settle_time(t, alpha_hat - alpha, start, float(t[-1]) + 1e-9, ALPHA_TOLERANCE_RAD)
            for start in slope_settle_times(t, alpha)
        ]
        if settles:
            worst = max(settles)
            alpha_settle = None if math.isinf(worst) else worst

    velocity_rmse = {
        name: late_error(f"{name}_hat", name, _rms) for name in ("x_dot", "psi_dot", "delta_dot")
    }
    torques = {}
    for name in ("c_psi", "c_delta", "c_left", "c_right"):
        values = col(name)
        torques[name] = None if values is None else _max_abs(values)

    return {
        "fell": fell,
        "x_max_abs_error_m": late_error("x", "x_r", _max_abs),
        "x_rms_error_m": late_error("x", "x_r", _rms),
        "psi_ref_max_abs_error_rad": late_error("psi", "psi_ref", _max_abs),
        "delta_max_abs_error_rad": late_error("delta", "delta_r", _max_abs),
        "alpha_final_abs_error_rad": alpha_final,
        "alpha_settle_s": alpha_settle,
        "velocity_rmse": velocity_rmse,
        "torque_max_abs_Nm": torques,
        "sim_seconds": float(t[-1] - t[0]),
        "wall_seconds": wall_seconds,
    }


def result_series(result: SimulationResult) -> dict[str, np.ndarray]:
    """Columns of an offline result as a name -> array mapping."""
    from twsbr_core.loop import COLUMNS

    return {name: result.data[:, i] for i, name in enumerate(COLUMNS)}


def result_metrics(result: SimulationResult) -> dict[str, Any]:
    metrics = compute_metrics(result_series(result), wall_seconds=result.wall_seconds)
    metrics["fell"] = metrics["fell"] or result.fell
    return metrics


# --------------------------------------------------------------------------------------------
# Extra metrics for Monte Carlo comparisons (not part of metrics.json).
#: Window [s] at the end of a run over which :func:`final_mean_offset` averages.
FINAL_WINDOW_S = 2.0


def torque_total_variation(
    series: Mapping[str, np.ndarray], *, start: float = TRANSIENT_S
) -> tuple[float | None, float | None]:
    """Chattering as the total variation of the applied torques after ``start`` [s].

    TV = sum_k |C_psi[k+1] - C_psi[k]| + |C_delta[k+1] - C_delta[k]| over the control samples
    with t_k > ``start`` (both samples of a difference in the window), in [N m], and TV divided
    by the time the window spans, in [N m/s] (comparable between runs of different length,
    e.g. runs that fell). A smooth torque that moves from 0 to 10 N m and back contributes
    20 N m whatever the control rate; chattering adds with every sample, so the rate grows
    with the control rate.

    Returns:
        (total [N m], per second [N m/s]); (None, None) without two samples in the window
        (the run ended or fell first) or without the ``c_psi``/``c_delta`` columns.
    """
    t = series.get("t")
    c_psi, c_delta = series.get("c_psi"), series.get("c_delta")
    if t is None or c_psi is None or c_delta is None:
        return None, None
    t = np.asarray(t, dtype=float)
    window = t > start
    if np.count_nonzero(window) < 2:
        return None, None
    total = float(
        np.sum(np.abs(np.diff(np.asarray(c_psi, dtype=float)[window])))
        + np.sum(np.abs(np.diff(np.asarray(c_delta, dtype=float)[window])))
    )
    span = float(t[window][-1] - t[window][0])
    return total, (total / span if span > 0 else None)


def final_mean_offset(
    series: Mapping[str, np.ndarray], a: str, b: str, *, window: float = FINAL_WINDOW_S
) -> float | None:
    """|mean(a - b)| over the last ``window`` [s] of the run (units of the columns).

    E.g. ``final_mean_offset(series, "x", "x_r")`` [m]: where the robot rests relative to its
    reference at the end (on a slope: how well it holds its position). The mean removes the
    zero-mean sinusoidal disturbances (exactly over whole periods). None if the run is not
    longer than TRANSIENT_S + ``window`` or a column is missing.
    """
    t, ca, cb = series.get("t"), series.get(a), series.get(b)
    if t is None or ca is None or cb is None or len(t) == 0:
        return None
    t = np.asarray(t, dtype=float)
    if t[-1] - t[0] <= TRANSIENT_S + window:
        return None
    mask = t >= t[-1] - window
    diff = np.asarray(ca, dtype=float)[mask] - np.asarray(cb, dtype=float)[mask]
    return float(abs(np.mean(diff))) if np.isfinite(diff).all() else None
