"""Run metrics (``metrics.json``), computed from a time series of named columns.

The same function serves the offline simulator, the ROS launcher and the bag report: it only
needs the columns of :data:`twsbr_core.loop.COLUMNS` that it uses; a metric whose inputs
are missing (e.g. no ground truth from a real robot) is reported as ``None``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from twsbr_core.kernels import FALL_PITCH, first_fall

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
    fell = psi is not None and first_fall(psi) >= 0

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


# --------------------------------------------------------------------------------------------
# What each metric means, the bounds a run is held to, and the verdict of one run.
@dataclass(frozen=True)
class MetricInfo:
    """One entry of ``metrics.json``: what it is, in which unit, from which columns.

    Attributes:
        key: the key in ``metrics.json``; nested entries joined by ``.`` (``velocity_rmse.x_dot``).
        label: the quantity as a formula (``max |x - x_r| after 5 s``).
        unit: SI unit (``m``, ``rad``, ``s``, ``m/s``, ``rad/s``, ``N m``), ``-`` if none.
        meaning: one sentence for a reader who did not write the code.
        needs: the columns of :data:`~twsbr_core.loop.COLUMNS` it is computed from
            (without them it is ``null``).
    """

    key: str
    label: str
    unit: str
    meaning: str
    needs: tuple[str, ...] = ()


_T = f"{TRANSIENT_S:g} s"
#: Every entry :func:`compute_metrics` returns, in its order (a test keeps the two in step).
METRIC_INFO: tuple[MetricInfo, ...] = (
    MetricInfo("fell", "fell", "-", f"|psi| exceeded {FALL_PITCH:g} rad (or became "
               "non-finite): the robot fell (the simulators stop there)", ("psi",)),
    MetricInfo("x_max_abs_error_m", f"max |x - x_r| after {_T}", "m",
               "worst position tracking error once the start-up transient is over",
               ("x", "x_r")),
    MetricInfo("x_rms_error_m", f"rms(x - x_r) after {_T}", "m",
               "typical position tracking error after the transient", ("x", "x_r")),
    MetricInfo("psi_ref_max_abs_error_rad", f"max |psi - psi_ref| after {_T}", "rad",
               "worst pitch error against the pitch reference (the slope equilibrium from "
               "alpha-hat)", ("psi", "psi_ref")),
    MetricInfo("delta_max_abs_error_rad", f"max |delta - delta_r| after {_T}", "rad",
               "worst yaw tracking error after the transient", ("delta", "delta_r")),
    MetricInfo("alpha_final_abs_error_rad", "final |alpha-hat - alpha|", "rad",
               "slope estimation error at the end of the run", ("alpha", "alpha_hat")),
    MetricInfo("alpha_settle_s", f"alpha-hat settle time (|error| < {ALPHA_TOLERANCE_RAD:g} rad)",
               "s", "after the slope change that took longest: seconds until the slope "
               "estimate stays within the tolerance to the end (null: never, or no change)",
               ("alpha", "alpha_hat")),
    MetricInfo("velocity_rmse.x_dot", f"rms(x'-hat - x') after {_T}", "m/s",
               "observer error of the forward speed", ("x_dot", "x_dot_hat")),
    MetricInfo("velocity_rmse.psi_dot", f"rms(psi'-hat - psi') after {_T}", "rad/s",
               "observer error of the pitch rate", ("psi_dot", "psi_dot_hat")),
    MetricInfo("velocity_rmse.delta_dot", f"rms(delta'-hat - delta') after {_T}", "rad/s",
               "observer error of the yaw rate", ("delta_dot", "delta_dot_hat")),
    MetricInfo("torque_max_abs_Nm.c_psi", "max |C_psi|", "N m",
               "peak mean wheel torque (C_L + C_R) / 2, whole run", ("c_psi",)),
    MetricInfo("torque_max_abs_Nm.c_delta", "max |C_delta|", "N m",
               "peak half torque difference (C_R - C_L) / 2, whole run", ("c_delta",)),
    MetricInfo("torque_max_abs_Nm.c_left", "max |C_L|", "N m",
               "peak left wheel torque, whole run (at the limit: saturated)", ("c_left",)),
    MetricInfo("torque_max_abs_Nm.c_right", "max |C_R|", "N m",
               "peak right wheel torque, whole run (at the limit: saturated)", ("c_right",)),
    MetricInfo("sim_seconds", "simulated time", "s", "time span of the series", ("t",)),
    MetricInfo("wall_seconds", "wall-clock time", "s",
               "how long the run took on this machine (null when not measured)"),
)
METRICS_BY_KEY: dict[str, MetricInfo] = {m.key: m for m in METRIC_INFO}
#: The three errors a verdict states: position, pitch, slope estimate.
HEADLINE_METRICS = ("x_max_abs_error_m", "psi_ref_max_abs_error_rad", "alpha_final_abs_error_rad")


def flatten_metrics(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``metrics.json`` as one level, nested keys joined by ``.`` (the keys of METRIC_INFO)."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if isinstance(value, Mapping):
            out.update(flatten_metrics(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


@dataclass(frozen=True)
class Bounds:
    """What a run must achieve to pass (SI units).

    Attributes:
        name: how the report names them.
        x_error_m: max |x - x_r| after :data:`TRANSIENT_S` must be below this [m].
        alpha_error_rad: |alpha-hat - alpha| must be below this [rad] ...
        alpha_settle_s: ... within this many seconds [s] of each slope change (its end), and
            stay below to the end of the run. Without a slope change: after TRANSIENT_S.
    """

    name: str
    x_error_m: float
    alpha_error_rad: float
    alpha_settle_s: float


#: The bounds this project holds runs to: the paper's scenario-1 results (section 4) as the
#: README states them: x error < 0.05 m after 5 s; |alpha-hat - alpha| < 0.005 rad within 2 s
#: of a slope change and after. The tests, the report and the README use this one definition.
SCENARIO_1_BOUNDS = Bounds("scenario-1 bounds", 0.05, ALPHA_TOLERANCE_RAD, 2.0)


@dataclass(frozen=True)
class BoundCheck:
    """One bound applied to one run.

    Attributes:
        text: the bound as a sentence with its number and unit.
        value: the measured quantity (None: not measurable from this series).
        unit: unit of ``value``.
        passed: True / False; None when not checked (``why`` says why).
        why: empty, or why it was not checked (or, with a value of None, why it failed).
        measured: ``value`` in words (``0.029 m``, ``settled in 0.275 s``).
    """

    text: str
    value: float | None
    unit: str
    passed: bool | None
    why: str = ""
    measured: str = ""


def _column(series: Mapping[str, np.ndarray], name: str) -> np.ndarray | None:
    value = series.get(name)
    if value is None:
        return None
    value = np.asarray(value, dtype=float)
    return value if np.isfinite(value).any() else None


def check_bounds(
    series: Mapping[str, np.ndarray],
    metrics: Mapping[str, Any],
    bounds: Bounds = SCENARIO_1_BOUNDS,
) -> tuple[BoundCheck, BoundCheck]:
    """(position bound, slope-estimate bound) of one run.

    ``metrics`` is :func:`compute_metrics` of ``series``; the slope bound is evaluated on the
    series itself with ``bounds.alpha_error_rad`` (the same rule as ``alpha_settle_s``).
    """
    x_err = metrics.get("x_max_abs_error_m")
    x_check = BoundCheck(
        f"max |x - x_r| after {_T} < {bounds.x_error_m:g} m",
        x_err,
        "m",
        None if x_err is None else bool(x_err < bounds.x_error_m),
        "needs x and x_r after the transient" if x_err is None else "",
        "" if x_err is None else f"{x_err:.3g} m",
    )
    t, alpha, alpha_hat = (_column(series, c) for c in ("t", "alpha", "alpha_hat"))
    tol = bounds.alpha_error_rad
    if t is None or alpha is None or alpha_hat is None:
        return x_check, BoundCheck(
            f"|alpha-hat - alpha| < {tol:g} rad", None, "rad", None,
            "needs the true slope alpha and its estimate alpha-hat",
        )
    error = alpha_hat - alpha
    changes = slope_settle_times(t, alpha)
    if changes:
        worst = max(settle_time(t, error, s, float(t[-1]) + 1e-9, tol) for s in changes)
        text = (f"|alpha-hat - alpha| < {tol:g} rad within {bounds.alpha_settle_s:g} s of "
                "each slope change, and after")
        if math.isinf(worst):
            return x_check, BoundCheck(text, None, "s", False, "never settled", "never settled")
        return x_check, BoundCheck(text, worst, "s", worst <= bounds.alpha_settle_s, "",
                                   f"settled in {worst:.3g} s")
    late = t > TRANSIENT_S
    text = f"|alpha-hat - alpha| < {tol:g} rad after {_T} (no slope change)"
    if not late.any():
        return x_check, BoundCheck(text, None, "rad", None, f"no samples after {_T}")
    worst_err = float(np.nanmax(np.abs(error[late])))
    return x_check, BoundCheck(text, worst_err, "rad", worst_err < tol, "",
                               f"max {worst_err:.3g} rad")


@dataclass(frozen=True)
class Verdict:
    """Did it balance, how well, against which bounds.

    Attributes:
        fell: True / False; None when the series has no pitch at all.
        fall_time_s: first time [s] |pitch| > FALL_PITCH (or non-finite); None if it balanced.
        pitch_column: the column the fall was decided on (``psi``; ``y_psi``, the measured
            pitch, when there is no ground truth).
        errors: (MetricInfo, value) of :data:`HEADLINE_METRICS`; value None when unavailable.
        checks: :func:`check_bounds`.
        bounds: the bounds checked.
        passed: True when it did not fall and every check passed; False when it fell or a
            check failed; None when nothing failed but something could not be checked.
    """

    fell: bool | None
    fall_time_s: float | None
    pitch_column: str | None
    errors: tuple[tuple[MetricInfo, float | None], ...]
    checks: tuple[BoundCheck, ...]
    bounds: Bounds
    passed: bool | None

    def headline(self) -> str:
        """``balanced``, ``fell at t = 0.525 s`` or ``balance unknown (no pitch data)``."""
        if self.fell is None:
            return "balance unknown (no pitch data)"
        if self.fell:
            return "fell" if self.fall_time_s is None else f"fell at t = {self.fall_time_s:.3f} s"
        return "balanced"

    @property
    def result(self) -> str:
        """``PASS``, ``FAIL`` or ``NOT FULLY CHECKED`` (:attr:`passed`)."""
        return {True: "PASS", False: "FAIL", None: "NOT FULLY CHECKED"}[self.passed]

    def summary(self) -> str:
        """The verdict as one line of text (terminal, report title)."""
        head = self.headline()
        if self.fell:
            head = head.replace("fell", "FELL", 1)
        errs = ", ".join(
            f"{info.label} {'n/a' if v is None else f'{v:.3g} {info.unit}'}"
            for info, v in self.errors
        )
        return f"{head}; {errs}; {self.bounds.name}: {self.result}"


def run_verdict(
    series: Mapping[str, np.ndarray],
    metrics: Mapping[str, Any],
    bounds: Bounds = SCENARIO_1_BOUNDS,
) -> Verdict:
    """The verdict of one run from its series and :func:`compute_metrics` of it."""
    t = np.asarray(series["t"], dtype=float)
    pitch_column = next((c for c in ("psi", "y_psi") if _column(series, c) is not None), None)
    fell: bool | None = None
    fall_time = None
    if pitch_column is not None:
        pitch = np.asarray(series[pitch_column], dtype=float)
        if pitch_column == "y_psi":  # a missing measurement is not a fall
            pitch = np.nan_to_num(pitch)
        down = first_fall(pitch)  # the fall rule: NaN counts as down
        fell = down >= 0 or (pitch_column == "psi" and bool(metrics.get("fell")))
        if down >= 0:
            fall_time = float(t[down])
        elif fell:
            fall_time = float(t[-1])  # the simulator stopped it without a sample past the limit
    checks = check_bounds(series, metrics, bounds)
    errors = tuple((METRICS_BY_KEY[k], metrics.get(k)) for k in HEADLINE_METRICS)
    if fell:
        passed: bool | None = False
    elif any(c.passed is False for c in checks):
        passed = False
    elif fell is None or any(c.passed is None for c in checks):
        passed = None
    else:
        passed = True
    return Verdict(fell, fall_time, pitch_column, errors, checks, bounds, passed)


# --------------------------------------------------------------------------------------------
# The README's table of metrics and the bounds (generated from METRIC_INFO, checked by a test).
METRICS_BEGIN, METRICS_END = "<!-- metrics:begin -->", "<!-- metrics:end -->"


def metrics_markdown(bounds: Bounds = SCENARIO_1_BOUNDS) -> str:
    """The README block between :data:`METRICS_BEGIN` and :data:`METRICS_END`."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    lines = [
        METRICS_BEGIN,
        "",
        "_Generated from `twsbr_offline.metrics.METRIC_INFO` "
        "(`python -m twsbr_offline.metrics --readme README.md`)._",
        "",
        "| key in metrics.json | quantity | unit | meaning |",
        "|---|---|---|---|",
    ]
    lines += [f"| `{m.key}` | {cell(m.label)} | {m.unit} | {cell(m.meaning)} |"
              for m in METRIC_INFO]
    lines += [
        "",
        f"The {bounds.name} (`SCENARIO_1_BOUNDS`, the one definition the tests, the report "
        f"and the launcher's verdict use): max |x - x_r| after {_T} < "
        f"{bounds.x_error_m:g} m; |alpha-hat - alpha| < {bounds.alpha_error_rad:g} "
        f"rad within {bounds.alpha_settle_s:g} s of each slope change and from then on "
        f"(without a slope change: after {_T}); and no fall (|psi| > {FALL_PITCH:g} rad).",
        "",
        METRICS_END,
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m twsbr_offline.metrics [--readme README.md]``: print or rewrite the block."""
    import argparse
    from pathlib import Path

    parser = argparse.ArgumentParser(
        prog="python -m twsbr_offline.metrics", description=main.__doc__
    )
    parser.add_argument("--readme", type=Path, help="rewrite this README's metrics block")
    args = parser.parse_args(argv)
    block = metrics_markdown()
    if args.readme is None:
        print(block)
        return 0
    text = args.readme.read_text(encoding="utf-8")
    if METRICS_BEGIN not in text or METRICS_END not in text:
        print(f"{parser.prog}: error: {args.readme} has no {METRICS_BEGIN} ... {METRICS_END}")
        return 2
    head, rest = text.split(METRICS_BEGIN, 1)
    args.readme.write_text(head + block + rest.split(METRICS_END, 1)[1], encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
