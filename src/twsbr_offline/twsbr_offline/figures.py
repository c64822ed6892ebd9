"""PNG figures of one run, after the paper's figures 2-18, and a multi-run comparison plot.

Works from a name -> array mapping of :data:`twsbr_core.loop.COLUMNS` (SI units), so the
same code draws offline results, ROS runs and real-robot logs. A figure whose essential
columns are missing or all-NaN (e.g. no ground truth on a real robot) is skipped, and the
reason recorded in :attr:`FigureSet.skipped`.

Rendering uses matplotlib's Agg canvas directly (no pyplot, no display, no global state).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .metrics import TRANSIENT_S

LOG = logging.getLogger(__name__)

#: Resolution of the PNGs [dots per inch].
DPI = 110
#: Figure size [inch] of a single-axes figure; multi-axes figures grow in height.
FIGSIZE = (8.0, 4.2)

#: A figure gets an extra "detail" row from this time [s] (the metrics' transient) on ...
DETAIL_FROM_S = TRANSIENT_S
#: ... when the whole run spans more than this many times the range after DETAIL_FROM_S.
DETAIL_RATIO = 3.0

#: Axis label (symbol [unit]) per column.
LABELS = {
    "x": "x [m]", "x_r": "x [m]", "x_hat": "x [m]", "y_x": "x [m]",
    "psi": "psi [rad]", "psi_ref": "psi [rad]", "psi_hat": "psi [rad]", "y_psi": "psi [rad]",
    "delta": "delta [rad]", "delta_r": "delta [rad]", "delta_hat": "delta [rad]",
    "y_delta": "delta [rad]",
    "x_dot": "x' [m/s]", "x_dot_hat": "x' [m/s]", "x_r_dot": "x' [m/s]",
    "psi_dot": "psi' [rad/s]", "psi_dot_hat": "psi' [rad/s]",
    "delta_dot": "delta' [rad/s]", "delta_dot_hat": "delta' [rad/s]",
    "delta_r_dot": "delta' [rad/s]",
    "alpha": "alpha [rad]", "alpha_hat": "alpha [rad]",
    "c_psi": "C_psi [N m]", "c_delta": "C_delta [N m]",
    "c_left": "wheel torque [N m]", "c_right": "wheel torque [N m]",
    "P": "P [-]",
}  # fmt: skip


@dataclass
class FigureSet:
    """What :func:`write_figures` did.

    Attributes:
        written: the PNG files written, in panel order.
        skipped: figure name (e.g. ``'fig_alpha'``) -> why it was not drawn.
    """

    written: list[Path] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class _Line:
    column: str
    label: str
    style: Mapping[str, Any] = field(default_factory=dict)
    #: Draw this line only when that column is unavailable (e.g. measurement instead of truth).
    unless: str | None = None


@dataclass(frozen=True)
class _Axes:
    ylabel: str
    lines: tuple[_Line, ...]


@dataclass(frozen=True)
class _Panel:
    name: str
    title: str
    axes: tuple[_Axes, ...]
    #: Each group needs at least one available column, else the figure is skipped.
    needs: tuple[tuple[str, ...], ...]


_TRUE = {"color": "C0", "lw": 1.4}
_REF = {"color": "k", "ls": "--", "lw": 1.1}
_EST = {"color": "C3", "ls": "-", "lw": 1.0, "alpha": 0.85}
_MEAS = {"color": "C0", "lw": 0.8, "alpha": 0.8}

PANELS: tuple[_Panel, ...] = (
    _Panel("fig_x", "Linear displacement and its reference (paper fig. 2)", (
        _Axes("x [m]", (
            _Line("x", "x (true)", _TRUE),
            _Line("y_x", "x (measured)", _MEAS, unless="x"),
            _Line("x_r", "x_r (reference)", _REF),
        )),
    ), (("x", "y_x"), ("x_r",))),
    _Panel("fig_psi", "Pitch angle and its reference psi_ref(alpha-hat) (paper fig. 3)", (
        _Axes("psi [rad]", (
            _Line("psi", "psi (true)", _TRUE),
            _Line("y_psi", "psi (measured)", _MEAS, unless="psi"),
            _Line("psi_ref", "psi_ref (reference)", _REF),
        )),
    ), (("psi", "y_psi"), ("psi_ref",))),
    _Panel("fig_delta", "Yaw angle and its reference (paper figs. 4, 10)", (
        _Axes("delta [rad]", (
            _Line("delta", "delta (true)", _TRUE),
            _Line("y_delta", "delta (measured)", _MEAS, unless="delta"),
            _Line("delta_r", "delta_r (reference)", _REF),
        )),
    ), (("delta", "y_delta"), ("delta_r",))),
    _Panel("fig_x_dot", "Linear speed: estimate, truth and reference (paper figs. 5, 13)", (
        _Axes("x' [m/s]", (
            _Line("x_dot", "x' (true)", _TRUE),
            _Line("x_dot_hat", "x' (estimate)", _EST),
            _Line("x_r_dot", "x_r' (reference)", _REF),
        )),
    ), (("x_dot",), ("x_dot_hat",))),
    _Panel("fig_psi_dot", "Pitch rate and its estimate (paper figs. 6, 14)", (
        _Axes("psi' [rad/s]", (
            _Line("psi_dot", "psi' (true)", _TRUE),
            _Line("psi_dot_hat", "psi' (estimate)", _EST),
        )),
    ), (("psi_dot",), ("psi_dot_hat",))),
    _Panel("fig_delta_dot", "Yaw rate and its estimate (paper figs. 7, 15)", (
        _Axes("delta' [rad/s]", (
            _Line("delta_dot", "delta' (true)", _TRUE),
            _Line("delta_dot_hat", "delta' (estimate)", _EST),
            _Line("delta_r_dot", "delta_r' (reference)", _REF),
        )),
    ), (("delta_dot",), ("delta_dot_hat",))),
    _Panel("fig_alpha", "Terrain inclination and its estimate (paper figs. 8, 16)", (
        _Axes("alpha [rad]", (
            _Line("alpha", "alpha (true)", _TRUE),
            _Line("alpha_hat", "alpha (estimate)", _EST),
        )),
    ), (("alpha",), ("alpha_hat",))),
    _Panel("fig_torques", "Control inputs C_psi and C_delta (paper figs. 9, 17, 18)", (
        _Axes("C_psi [N m]", (_Line("c_psi", "C_psi", {"color": "C0", "lw": 0.9}),)),
        _Axes("C_delta [N m]", (_Line("c_delta", "C_delta", {"color": "C1", "lw": 0.9}),)),
    ), (("c_psi", "c_delta"),)),
    _Panel("fig_wheel_torques", "Wheel torques C_L = C_psi - C_delta, C_R = C_psi + C_delta", (
        _Axes("wheel torque [N m]", (
            _Line("c_left", "C_L (left)", {"color": "C2", "lw": 0.9}),
            _Line("c_right", "C_R (right)", {"color": "C4", "lw": 0.9, "alpha": 0.8}),
        )),
    ), (("c_left", "c_right"),)),
)  # fmt: skip

#: Sliding-variable labels. The coupled law fills s_0, s_1 (s_2 NaN); the paper law all three.
_SLIDING_COUPLED = ("s (coupled x/psi surface) [rad/s]", "S_delta [rad/s]")
_SLIDING_PAPER = ("S_x [m/s]", "S_psi [rad/s]", "S_delta [rad/s]")


def _available(series: Mapping[str, np.ndarray], name: str) -> np.ndarray | None:
    """The column as a float array, or None if missing or all-NaN."""
    if name not in series:
        return None
    values = np.asarray(series[name], dtype=float)
    if values.size == 0 or not np.isfinite(values).any():
        return None
    return values


def _missing_reason(series: Mapping[str, np.ndarray], names: Sequence[str]) -> str:
    absent = [n for n in names if n not in series]
    nan = [n for n in names if n in series]
    parts = []
    if absent:
        parts.append(f"column(s) {absent} missing")
    if nan:
        parts.append(f"column(s) {nan} all-NaN")
    return "; ".join(parts)


def _new_figure(n_axes: int, title: str) -> tuple[Figure, list[Any]]:
    height = FIGSIZE[1] if n_axes == 1 else 2.6 * n_axes + 0.6
    fig = Figure(figsize=(FIGSIZE[0], height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_axes, 1, sharex=True, squeeze=False)[:, 0]
    if title:
        fig.suptitle(title, fontsize=10)
    return fig, list(axes)


def _finish_axes(ax: Any, ylabel: str, *, xlabel: bool) -> None:
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.4)
    ax.legend(loc="best", fontsize=8)
    if xlabel:
        ax.set_xlabel("t [s]")


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _needs_detail(t: np.ndarray, curves: Sequence[np.ndarray]) -> bool:
    """True when the start-up transient squeezes the rest: span before vs after DETAIL_FROM_S."""
    late = t >= DETAIL_FROM_S
    if not curves or late.sum() < 2 or late.all():
        return False
    stacked = np.concatenate(list(curves))
    late_values = np.concatenate([c[late] for c in curves])
    full_span = np.nanmax(stacked) - np.nanmin(stacked)
    late_span = np.nanmax(late_values) - np.nanmin(late_values)
    return bool(np.isfinite(full_span) and full_span > DETAIL_RATIO * max(late_span, 1e-12))


@dataclass(frozen=True)
class _Row:
    ylabel: str
    curves: tuple[tuple[_Line, np.ndarray], ...]
    detail: bool = False
    zero_line: bool = False


def _with_detail(
    t: np.ndarray, ylabel: str, curves: Sequence[tuple[_Line, np.ndarray]], zero_line: bool = False
) -> list[_Row]:
    """The row for ``curves``, plus a detail row when the transient squeezes them."""
    row = _Row(ylabel, tuple(curves), False, zero_line)
    if _needs_detail(t, [v for _, v in curves]):
        return [row, _Row(ylabel, tuple(curves), True, zero_line)]
    return [row]


def _draw(t: np.ndarray, rows: Sequence[_Row], title: str, path: Path) -> Path:
    fig, axes = _new_figure(len(rows), title)
    for i, (ax, row) in enumerate(zip(axes, rows)):
        keep = t >= DETAIL_FROM_S if row.detail else np.ones(len(t), dtype=bool)
        for line, values in row.curves:
            ax.plot(t[keep], values[keep], label=line.label, **line.style)
        if row.zero_line:
            ax.axhline(0.0, color="k", lw=0.6)
        if row.detail:
            ax.set_title(f"detail, t >= {DETAIL_FROM_S:g} s", fontsize=9)
        _finish_axes(ax, row.ylabel, xlabel=i == len(axes) - 1)
    return _save(fig, path)


def _check_lengths(series: Mapping[str, np.ndarray], n: int) -> None:
    bad = {k: np.shape(v) for k, v in series.items() if np.ndim(v) != 1 or len(v) != n}
    if bad:
        raise ValueError(f"columns must be 1-D with {n} samples like 't'; got {bad}")


def write_figures(series: Mapping[str, np.ndarray], out_dir: Path, title: str = "") -> FigureSet:
    """Draw the run's figures as PNGs into ``out_dir`` (created if needed).

    When the start-up transient dwarfs the rest of a curve, the figure gets a second row
    showing ``t >= DETAIL_FROM_S`` only.

    Figures: ``fig_x``, ``fig_psi``, ``fig_delta``, ``fig_x_dot``, ``fig_psi_dot``,
    ``fig_delta_dot``, ``fig_alpha``, ``fig_torques``, ``fig_wheel_torques``, ``fig_sliding``
    (``.png``). Time on the horizontal axis [s]; angles [rad], distances [m], torques [N m].

    Args:
        series: column name -> 1-D array, all of the length of ``series['t']`` [s].
        out_dir: folder for the PNGs (the CLI passes ``DIR/figures``).
        title: prefix of every figure title (e.g. the scenario name).

    Returns:
        The files written and, per skipped figure, the reason (also logged at INFO).

    Raises:
        ValueError: a column's length differs from that of ``t``.
    """
    out_dir = Path(out_dir)
    result = FigureSet()
    t = _available(series, "t")
    names = [p.name for p in PANELS] + ["fig_sliding"]
    if t is None:
        for name in names:
            result.skipped[name] = "no time column 't'"
        LOG.info("figures skipped: no time column 't'")
        return result
    _check_lengths(series, len(t))
    prefix = f"{title}: " if title else ""

    for panel in PANELS:
        unmet = [g for g in panel.needs if all(_available(series, c) is None for c in g)]
        if unmet:
            result.skipped[panel.name] = _missing_reason(series, [c for g in unmet for c in g])
            continue
        rows: list[_Row] = []
        for spec in panel.axes:
            drawn = []
            for line in spec.lines:
                values = _available(series, line.column)
                if values is None:
                    continue
                if line.unless is not None and _available(series, line.unless) is not None:
                    continue
                drawn.append((line, values))
            rows.extend(_with_detail(t, spec.ylabel, drawn))
        result.written.append(_draw(t, rows, prefix + panel.title, out_dir / f"{panel.name}.png"))

    sliding = [(c, _available(series, c)) for c in ("s_0", "s_1", "s_2")]
    present = [(c, v) for c, v in sliding if v is not None]
    if not present:
        result.skipped["fig_sliding"] = _missing_reason(series, ["s_0", "s_1", "s_2"])
    else:
        labels = _SLIDING_PAPER if len(present) == 3 else _SLIDING_COUPLED
        rows = []
        for i, (column, values) in enumerate(present):
            label = labels[i] if i < len(labels) else column
            line = _Line(column, f"{column}: {label.split(' [')[0]}", {"color": f"C{i}", "lw": 0.9})
            rows.extend(_with_detail(t, label, [(line, values)], zero_line=True))
        result.written.append(
            _draw(t, rows, prefix + "Sliding variables", out_dir / "fig_sliding.png")
        )

    for name, reason in result.skipped.items():
        LOG.info("figure %s skipped: %s", name, reason)
    return result


def comparison_figure(
    runs: Mapping[str, Mapping[str, np.ndarray]],
    column: str,
    reference_column: str | None,
    path: Path,
    *,
    title: str = "",
    ylabel: str | None = None,
) -> Path:
    """Overlay ``column`` of several runs (e.g. the laws or plant models) in one PNG.

    Args:
        runs: legend label -> time series (name -> array, with ``t`` [s]).
        column: the column to compare (e.g. ``'x'``).
        reference_column: drawn dashed once, from the first run that has it (or None).
        path: PNG file to write.
        title: figure title.
        ylabel: vertical-axis label; defaults to the column's symbol and unit.

    Returns:
        ``path``.

    Raises:
        ValueError: no run has a usable ``t`` and ``column``.
    """
    path = Path(path)
    fig, (ax,) = _new_figure(1, title)
    drawn = 0
    reference_drawn = reference_column is None
    for i, (label, series) in enumerate(runs.items()):
        t, values = _available(series, "t"), _available(series, column)
        if t is None or values is None:
            LOG.info("comparison %s: run %r lacks %r, left out", path.name, label, column)
            continue
        ax.plot(t, values, color=f"C{i}", lw=1.2, label=label)
        drawn += 1
        if not reference_drawn and reference_column is not None:
            ref = _available(series, reference_column)
            if ref is not None:
                ax.plot(t, ref, label=f"{reference_column} (reference)", **_REF)
                reference_drawn = True
    if drawn == 0:
        raise ValueError(f"no run has usable columns 't' and {column!r}")
    _finish_axes(ax, ylabel or LABELS.get(column, column), xlabel=True)
    return _save(fig, path)
