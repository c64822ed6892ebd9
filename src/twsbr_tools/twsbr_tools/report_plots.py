"""Interactive plots of a run for the HTML report (plotly; plotly.js embedded in the page).

One figure of stacked panels with a shared time axis (zoom one, all follow): position and
its error against the bound, pitch, slope and its estimation error against the bound, yaw,
wheel torques, speeds. A panel shows what the series has: ground truth when present, the
measured positions in its place when not (a real robot's bag), and it is left out when it
has nothing to show (:attr:`Plots.skipped` says why).

Long series are reduced for the browser to the min/max envelope of :data:`MAX_POINTS` / 2
time buckets per trace (every peak is kept; ``timeseries.csv`` has every sample).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from twsbr_offline.metrics import TRANSIENT_S, Bounds, slope_settle_times

#: Most points per trace sent to the browser.
MAX_POINTS = 6000
#: Height of one panel [px].
PANEL_PX = 190
#: Element id of the plot in the page.
DIV_ID = 'plots'


@dataclass(frozen=True)
class _Trace:
    name: str
    column: str  # a column, or 'a-b' for a difference of two columns
    dash: str = 'solid'
    colour: str | None = None


@dataclass(frozen=True)
class _Panel:
    title: str
    ylabel: str
    options: tuple[tuple[_Trace, ...], ...]  # first option whose first trace has data wins
    bound: str = ''  # 'x' or 'alpha': draw that bound


_BLUE, _ORANGE, _GREEN, _RED, _GREY = '#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#7f7f7f'
PANELS: tuple[_Panel, ...] = (
    _Panel('position x', 'x [m]', (
        (_Trace('x (true)', 'x', colour=_BLUE), _Trace('x_r (reference)', 'x_r', 'dash', _ORANGE),
         _Trace('x-hat (estimate)', 'x_hat', 'dot', _GREEN)),
        (_Trace('y_x (measured)', 'y_x', colour=_BLUE),
         _Trace('x_r (reference)', 'x_r', 'dash', _ORANGE),
         _Trace('x-hat (estimate)', 'x_hat', 'dot', _GREEN)),
    )),
    _Panel('position error x - x_r', 'x - x_r [m]', (
        (_Trace('x - x_r', 'x-x_r', colour=_BLUE),),
        (_Trace('y_x - x_r (measured)', 'y_x-x_r', colour=_BLUE),),
    ), bound='x'),
    _Panel('pitch psi', 'psi [rad]', (
        (_Trace('psi (true)', 'psi', colour=_BLUE),
         _Trace('psi_ref (reference)', 'psi_ref', 'dash', _ORANGE),
         _Trace('psi-hat (estimate)', 'psi_hat', 'dot', _GREEN)),
        (_Trace('y_psi (measured)', 'y_psi', colour=_BLUE),
         _Trace('psi_ref (reference)', 'psi_ref', 'dash', _ORANGE),
         _Trace('psi-hat (estimate)', 'psi_hat', 'dot', _GREEN)),
    )),
    _Panel('slope alpha', 'alpha [rad]', (
        (_Trace('alpha (true)', 'alpha', colour=_BLUE),
         _Trace('alpha-hat (estimate)', 'alpha_hat', 'dot', _GREEN)),
        (_Trace('alpha-hat (estimate)', 'alpha_hat', 'dot', _GREEN),),
    )),
    _Panel('slope estimation error alpha-hat - alpha', 'alpha-hat - alpha [rad]', (
        (_Trace('alpha-hat - alpha', 'alpha_hat-alpha', colour=_GREEN),),
    ), bound='alpha'),
    _Panel('yaw delta', 'delta [rad]', (
        (_Trace('delta (true)', 'delta', colour=_BLUE),
         _Trace('delta_r (reference)', 'delta_r', 'dash', _ORANGE),
         _Trace('delta-hat (estimate)', 'delta_hat', 'dot', _GREEN)),
        (_Trace('y_delta (measured)', 'y_delta', colour=_BLUE),
         _Trace('delta_r (reference)', 'delta_r', 'dash', _ORANGE),
         _Trace('delta-hat (estimate)', 'delta_hat', 'dot', _GREEN)),
    )),
    _Panel('wheel torques', 'torque [N m]', (
        (_Trace('C_L (left)', 'c_left', colour=_BLUE),
         _Trace('C_R (right)', 'c_right', 'dot', _RED)),
    )),
    _Panel("forward speed x'", "x' [m/s]", (
        (_Trace("x' (true)", 'x_dot', colour=_BLUE),
         _Trace("x_r' (reference)", 'x_r_dot', 'dash', _ORANGE),
         _Trace("x'-hat (estimate)", 'x_dot_hat', 'dot', _GREEN)),
        (_Trace("x'-hat (estimate)", 'x_dot_hat', 'dot', _GREEN),
         _Trace("x_r' (reference)", 'x_r_dot', 'dash', _ORANGE)),
    )),
    _Panel("pitch rate psi'", "psi' [rad/s]", (
        (_Trace("psi' (true)", 'psi_dot', colour=_BLUE),
         _Trace("psi'-hat (estimate)", 'psi_dot_hat', 'dot', _GREEN)),
        (_Trace("psi'-hat (estimate)", 'psi_dot_hat', 'dot', _GREEN),),
    )),
)


@dataclass
class Plots:
    """What :func:`build_plots` made.

    Attributes:
        figure_json: the plotly figure (data + layout) as JSON, for ``Plotly.newPlot``.
        panels: titles of the panels drawn, top to bottom.
        skipped: panel title -> why it was not drawn.
        reduced: True when some trace was reduced to its min/max envelope.
    """

    figure_json: str
    panels: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)
    reduced: bool = False


def _values(series: Mapping[str, np.ndarray], column: str) -> np.ndarray | None:
    if '-' in column:
        a, b = (_values(series, c) for c in column.split('-'))
        return None if a is None or b is None else a - b
    value = series.get(column)
    if value is None:
        return None
    value = np.asarray(value, dtype=float)
    return value if np.isfinite(value).any() else None


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
             ) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_points`` points of (t, y) that keep each bucket's min and max, in order.

    Buckets of equal length; one with only NaN keeps a NaN (a gap in the line).
    """
    n = len(t)
    if n <= max_points:
        return t, y
    size = -(-n // (max_points // 2))  # samples per bucket, so that 2 * buckets <= max_points
    rows = -(-n // size)
    padded = np.full(rows * size, np.nan)
    padded[:n] = y
    block = padded.reshape(rows, size)
    finite = np.isfinite(block)
    low = np.argmin(np.where(finite, block, np.inf), axis=1)
    high = np.argmax(np.where(finite, block, -np.inf), axis=1)
    base = np.arange(rows) * size
    first, second = base + np.minimum(low, high), base + np.maximum(low, high)
    idx = np.stack([first, second], axis=1).ravel()
    keep = np.ones(len(idx), dtype=bool)
    keep[1::2] = second != first  # a flat bucket needs one point
    idx = np.minimum(idx[keep], n - 1)
    return t[idx], y[idx]


def _bound_lines(kind: str, t: np.ndarray, series: Mapping[str, np.ndarray], bounds: Bounds
                 ) -> tuple[list[float | None], list[float | None], str] | None:
    """(x, y, name) of the +-bound lines of a panel, over the time the bound applies."""
    end = float(t[-1])
    if kind == 'x':
        level, start = bounds.x_error_m, TRANSIENT_S
        name = f'bound +-{level:g} m (after {TRANSIENT_S:g} s)'
    else:
        level = bounds.alpha_error_rad
        alpha = _values(series, 'alpha')
        changes = slope_settle_times(t, alpha) if alpha is not None else []
        if changes:
            start = changes[0] + bounds.alpha_settle_s
            name = (f'bound +-{level:g} rad ({bounds.alpha_settle_s:g} s after the slope '
                    'change)')
        else:
            start, name = TRANSIENT_S, f'bound +-{level:g} rad (after {TRANSIENT_S:g} s)'
    if start >= end:
        return None
    return [start, end, None, start, end], [level, level, None, -level, -level], name


def _error_range(t: np.ndarray, error: np.ndarray | None,
                 lines: tuple[list[float | None], list[float | None], str]) -> list[float]:
    """Initial y range of an error panel: the bound and the error where it applies (the
    start-up swing would squash both; zooming out shows it)."""
    start, level = float(lines[0][0]), float(lines[1][0])
    half = 2.0 * level
    if error is not None:
        late = error[(t >= start) & np.isfinite(error)]
        if len(late):
            half = max(half, 1.15 * float(np.max(np.abs(late))))
    return [-half, half]


def build_plots(
    series: Mapping[str, np.ndarray],
    bounds: Bounds,
    *,
    fall_time_s: float | None = None,
    torque_limit: float | None = None,
    panels: Sequence[_Panel] = PANELS,
) -> Plots | None:
    """The report's figure; None when no panel has data."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    t = np.asarray(series['t'], dtype=float)
    chosen: list[tuple[_Panel, tuple[_Trace, ...]]] = []
    plots = Plots('')
    for panel in panels:
        option = next((o for o in panel.options if _values(series, o[0].column) is not None),
                      None)
        if option is None:
            needs = sorted({c for o in panel.options for c in o[0].column.split('-')})
            plots.skipped[panel.title] = f'no data for {" / ".join(needs)}'
            continue
        chosen.append((panel, option))
    if not chosen:
        return None
    fig = make_subplots(rows=len(chosen), cols=1, shared_xaxes=True, vertical_spacing=0.045 /
                        max(1.0, len(chosen) / 6), subplot_titles=[p.title for p, _ in chosen])
    legends: dict[str, dict[str, object]] = {}
    for row, (panel, traces) in enumerate(chosen, start=1):
        legend = 'legend' if row == 1 else f'legend{row}'  # one legend inside each panel
        for trace in traces:
            y = _values(series, trace.column)
            if y is None:
                continue
            tt, yy = envelope(t, y)
            plots.reduced |= len(tt) < len(t)
            fig.add_trace(go.Scatter(  # float32: 7 digits are plenty on screen, half the bytes
                x=tt.astype(np.float32), y=yy.astype(np.float32), name=trace.name,
                mode='lines', legend=legend,
                line={'dash': trace.dash, 'color': trace.colour, 'width': 1.5},
            ), row=row, col=1)
        top = fig.get_subplot(row, 1).yaxis.domain[1]
        legends[legend] = {'x': 1.0, 'xanchor': 'right', 'y': top, 'yanchor': 'top',
                           'bgcolor': 'rgba(255,255,255,0.75)', 'font': {'size': 10},
                           'orientation': 'h'}
        lines = None
        if panel.bound:
            lines = _bound_lines(panel.bound, t, series, bounds)
            if lines is not None:
                y_range = _error_range(t, _values(series, traces[0].column), lines)
                fig.update_yaxes(range=y_range, row=row, col=1)
        elif panel.title == 'wheel torques' and torque_limit:
            lines = ([t[0], t[-1], None, t[0], t[-1]],
                     [torque_limit, torque_limit, None, -torque_limit, -torque_limit],
                     f'limit +-{torque_limit:g} N m')
        if lines is not None:
            fig.add_trace(go.Scatter(
                x=lines[0], y=lines[1], name=lines[2], mode='lines', legend=legend,
                line={'dash': 'dash', 'color': _RED, 'width': 1}, hoverinfo='skip',
            ), row=row, col=1)
        fig.update_yaxes(title_text=panel.ylabel, row=row, col=1)
        plots.panels.append(panel.title)
    fig.update_xaxes(showticklabels=True)  # time on every panel, not only the bottom one
    fig.update_xaxes(title_text='t [s]', row=len(chosen), col=1)
    if fall_time_s is not None:
        fig.add_vline(x=fall_time_s, line={'color': _RED, 'width': 2},
                      annotation_text=f'fell at {fall_time_s:.3f} s', annotation_position='top')
    fig.update_layout(
        template='plotly_white', height=PANEL_PX * len(chosen) + 80,
        margin={'l': 70, 'r': 10, 't': 40, 'b': 40}, hovermode='x unified', **legends,
    )
    plots.figure_json = fig.to_json()
    return plots


def plot_script(plots: Plots) -> str:
    """The ``<script>`` body that draws :func:`build_plots`' figure into ``#plots``."""
    config = {'displaylogo': False, 'responsive': True, 'scrollZoom': False,
              'toImageButtonOptions': {'format': 'png', 'scale': 2}}
    # data-plotted on <body> once plotly has drawn: what a browser check waits for.
    return (f'(function () {{ var fig = {plots.figure_json};\n'
            f'Plotly.newPlot({json.dumps(DIV_ID)}, fig.data, fig.layout, '
            f'{json.dumps(config)}).then(function () {{ '
            f'document.body.setAttribute("data-plotted", "yes"); }}); }})();')
