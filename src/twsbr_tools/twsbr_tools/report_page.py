"""The HTML page of ``twsbr-report``: one self-contained file that works offline.

Reading order: the verdict (did it balance, the three main errors with units, pass/fail
against :data:`twsbr_offline.metrics.SCENARIO_1_BOUNDS`), the interactive plots with the robot's
animation beside them, the scenario table, the metrics with units and meaning
(:data:`twsbr_offline.metrics.METRIC_INFO`), the run and its topics, and the PNG figures (the
ones for papers). plotly.js, the figure data, the GIF and the PNGs are all inside the file.

Element ids a browser check relies on: ``verdict`` (attributes ``data-fell`` and
``data-passed``: ``yes`` / ``no`` / ``unknown``), ``plots`` (the plotly figure), ``animation``
(its ``img``), ``scenario``, ``metrics``.
"""

from __future__ import annotations

import base64
import datetime
import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twsbr_common.series import COLUMN_TOPICS, GROUND_TRUTH_TOPICS
from twsbr_core.loop import COLUMNS
from twsbr_offline.metrics import (
    METRIC_INFO,
    METRICS_BY_KEY,
    TRANSIENT_S,
    BoundCheck,
    Verdict,
    flatten_metrics,
)

from . import bag as bagmod
from .animation import Animation
from .report_plots import DIV_ID, Plots, plot_script

_GROUND_TRUTH_COLUMNS = frozenset(
    c for c, t in COLUMN_TOPICS.items() if t in GROUND_TRUTH_TOPICS
)
#: Keys of metrics.json that describe the run rather than measure it (shown elsewhere).
_NOT_METRICS = frozenset({'scenario', 'mode', 'samples', 'source', 'steps_per_second'})


@dataclass(frozen=True)
class PageInputs:
    """Everything :func:`render_page` shows (computed by :mod:`twsbr_tools.report`)."""

    title: str
    series: Mapping[str, np.ndarray]
    info: Mapping[str, Any]
    metrics: Mapping[str, Any]
    verdict: Verdict
    scenario_rows: Sequence[tuple[str, str, str]]
    scenario_note: str
    plots: Plots | None
    plotly_js: str
    animation: Animation | None
    figures: Sequence[Path]
    skipped_figures: Mapping[str, str]


def _fmt(value: Any) -> str:
    if value is None:
        return 'n/a'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return 'inf' if math.isinf(value) else f'{value:.4g}'
    return str(value)


def column_note(columns: Sequence[str], info: Mapping[str, Any]) -> str:
    """Why these columns have no data: ground truth absent, topic absent, or only NaN."""
    gt = [c for c in columns if c in _GROUND_TRUTH_COLUMNS]
    rest = [c for c in columns if c not in _GROUND_TRUTH_COLUMNS]
    notes = []
    if gt:
        if info.get('kind') == 'bag':
            needed = sorted({COLUMN_TOPICS[c] for c in gt})
            where = (f'needs ground truth ({", ".join(needed)}), which only a simulator '
                     'publishes and this bag does not have')
        else:
            where = 'needs ground truth, which this run does not have'
        notes.append(f'no data for {", ".join(gt)}: {where}')
    if rest:
        text = f'no data for {", ".join(rest)}'
        if info.get('kind') == 'bag':
            present = set(info.get('present_roles', []))
            absent = sorted({COLUMN_TOPICS[c] for c in rest
                             if c in COLUMN_TOPICS} - present)
            text += (f': topic(s) {", ".join(absent)} not in the bag' if absent
                     else ': published as NaN or left out of the messages')
        notes.append(text)
    return '; '.join(notes)


def metric_note(key: str, value: Any, available: Mapping[str, np.ndarray],
                info: Mapping[str, Any]) -> str:
    """Why a metric is null (or, for ``fell``, why it could not be decided)."""
    meta = METRICS_BY_KEY.get(key)
    needs = meta.needs if meta else ()
    missing = [c for c in needs if c not in available]
    if missing and (value is None or key == 'fell'):
        return column_note(missing, info) + ('; reported as no' if key == 'fell' else '')
    if value is None and key == 'alpha_settle_s':
        return 'the slope estimate never settled (or the slope never changed)'
    if value is None and needs and key not in ('fell',):
        return f'no samples after the {TRANSIENT_S:g} s transient'
    return ''


def skip_reason(reason: str, info: Mapping[str, Any]) -> str:
    """``write_figures``' reason, with the topics (and ground truth) it comes down to."""
    columns = [c for c in COLUMNS if f"'{c}'" in reason]
    if not columns:
        return reason
    return f'{reason} ({column_note(columns, info)})'


_CSS = """
:root { --pass: #1e7e34; --pass-bg: #e8f5ea; --fail: #b3261e; --fail-bg: #fdecea;
        --unknown: #8a5a00; --unknown-bg: #fff4dc; }
* { box-sizing: border-box; }
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 0; color: #222;
       background: #fafafa; }
.page { max-width: 100em; margin: 0 auto; padding: 0.8em 1.2em 3em; }
h1 { font-size: 1.05em; font-weight: 600; margin: 0 0 0.5em; color: #555; }
h2 { font-size: 1.15em; margin: 1.6em 0 0.5em; }
#verdict { border: 2px solid; border-radius: 8px; padding: 0.7em 1em; }
#verdict.pass { border-color: var(--pass); background: var(--pass-bg); }
#verdict.fail { border-color: var(--fail); background: var(--fail-bg); }
#verdict.unknown { border-color: var(--unknown); background: var(--unknown-bg); }
#verdict .headline { font-size: 1.6em; font-weight: 700; }
#verdict.pass .headline { color: var(--pass); } #verdict.fail .headline { color: var(--fail); }
#verdict.unknown .headline { color: var(--unknown); }
#verdict .context { color: #444; margin: 0.2em 0 0.6em; }
.cards { display: flex; flex-wrap: wrap; gap: 0.7em; }
.card { background: #fff; border: 1px solid #ddd; border-radius: 6px; padding: 0.45em 0.8em;
        min-width: 16em; flex: 1; }
.card .label { color: #555; font-size: 0.9em; }
.card .value { font-size: 1.5em; font-weight: 600; font-variant-numeric: tabular-nums; }
.card .bound { font-size: 0.85em; }
.ok { color: var(--pass); font-weight: 600; } .bad { color: var(--fail); font-weight: 600; }
.na { color: var(--unknown); font-weight: 600; }
.main { display: grid; grid-template-columns: minmax(0, 1fr) 380px; gap: 1em; margin-top: 1em; }
#plots { background: #fff; border: 1px solid #ddd; border-radius: 6px; min-height: 400px; }
#animation { position: sticky; top: 0.5em; align-self: start; background: #fff;
             border: 1px solid #ddd; border-radius: 6px; padding: 0.5em; margin: 0; }
#animation img { width: 100%; image-rendering: auto; display: block; }
#animation figcaption, .note, figcaption { color: #666; font-size: 0.85em; }
@media (max-width: 60em) { .main { grid-template-columns: 1fr; } #animation { position: static; } }
table { border-collapse: collapse; margin: 0.4em 0; background: #fff; }
td, th { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; } td.num { text-align: right; font-variant-numeric: tabular-nums;
     white-space: nowrap; }
td.group { font-weight: 600; color: #444; }
code { font-size: 0.9em; }
figure.png { margin: 1em 0; } figure.png img { max-width: 100%; border: 1px solid #ddd; }
"""


def _check_html(check: BoundCheck | None, explained: bool = False) -> str:
    """A bound's result; ``explained``: the card already says why the value is missing."""
    esc = html.escape
    if check is None:
        return '<span class="note">no bound on this error in the bounds checked</span>'
    if check.passed is None:
        why = '' if explained else f': {esc(check.why)}'
        return f'<span class="na">not checked</span>{why} (bound: {esc(check.text)})'
    mark = '<span class="ok">PASS</span>' if check.passed else '<span class="bad">FAIL</span>'
    return f'{mark} {esc(check.measured)} &middot; bound: {esc(check.text)}'


def _verdict_html(inputs: PageInputs) -> list[str]:
    esc = html.escape
    v = inputs.verdict
    css = {True: 'pass', False: 'fail', None: 'unknown'}[v.passed]
    head = v.headline()
    head = head[0].upper() + head[1:]
    if v.fell is False and v.pitch_column == 'y_psi':
        head += ' (from the measured pitch)'
    yn = {True: 'yes', False: 'no', None: 'unknown'}
    parts = [
        f'<section id="verdict" class="{css}" data-fell="{yn[v.fell]}" '
        f'data-passed="{yn[v.passed]}">',
        f'<div class="headline">{esc(head)} &middot; {v.result} '
        f'<span style="font-weight:400;font-size:0.6em">against the {esc(v.bounds.name)}</span>'
        '</div>',
        f'<div class="context">{esc(_context_line(inputs))}</div>',
        '<div class="cards">',
    ]
    x_check, alpha_check = v.checks
    for (info, value), check in zip(v.errors, (x_check, None, alpha_check)):
        shown = 'n/a' if value is None else f'{value:.3g} {info.unit}'
        why = ''
        if value is None:
            why = metric_note(info.key, value, bagmod.available_columns(inputs.series),
                              inputs.info)
        parts.append(
            f'<div class="card" data-metric="{esc(info.key)}"><div class="label">'
            f'{esc(info.label)} [{esc(info.unit)}]</div><div class="value">{esc(shown)}</div>'
            + (f'<div class="note">{esc(why)}</div>' if why else '')
            + f'<div class="bound">{_check_html(check, bool(why))}</div></div>'
        )
    parts += ['</div>', '</section>']
    return parts


def _context_line(inputs: PageInputs) -> str:
    """scenario, law, plant, rate, mode, span: what was run, in one line."""
    info, metrics = inputs.info, inputs.metrics
    rows = {(g, k): val for g, k, val in inputs.scenario_rows}
    bits = []
    if rows:
        bits.append(rows[('run', 'name')])
        bits.append(f"law {rows[('law', 'control law')]}")
        bits.append(f"plant {rows[('plant', 'plant model')]}")
        bits.append(rows[('rate', 'observer and controller rate')].split(' (')[0])
    elif isinstance(metrics.get('scenario'), Mapping):
        bits.append(str(metrics['scenario'].get('name')))
    if info.get('mode'):
        bits.append(str(info['mode']))
    bits.append('rosbag2 bag' if info.get('kind') == 'bag' else 'run directory')
    t = np.asarray(inputs.series['t'], dtype=float)
    bits.append(f'{t[-1] - t[0]:.2f} s, {len(t)} samples')
    return ' \u00b7 '.join(bits)


def _run_table(inputs: PageInputs) -> list[str]:
    esc = html.escape
    info, series = inputs.info, inputs.series
    parts = ['<h2>Run</h2><table>']

    def row(key: str, value: str) -> None:
        parts.append(f'<tr><th>{esc(key)}</th><td>{value}</td></tr>')

    row('source', f'<code>{esc(str(info["source"]))}</code>')
    if info['kind'] == 'bag':
        row('input', f'rosbag2 bag, storage <code>{esc(str(info["storage"]))}</code>'
            + (f', written by <code>{esc(info["ros_distro"])}</code>' if info['ros_distro']
               else ''))
        start = datetime.datetime.fromtimestamp(info['start_ns'] / 1e9, datetime.UTC)
        row('recorded', esc(start.isoformat(timespec='seconds')) + ' (first message, UTC)')
        row('bag duration', f'{info["duration_s"]:.3f} s')
        row('messages', str(info['message_count']))
        row('rows from', f'<code>{esc(info["row_topic"])}</code> header stamps')
    else:
        row('input', 'run directory (<code>timeseries.csv</code>)')
        if 'mode' in info:
            row('mode', esc(str(info['mode'])))
    t = np.asarray(series['t'], dtype=float)
    row('samples', str(len(t)))
    if len(t):
        row('time span', f'{t[0]:.4f} s to {t[-1]:.4f} s ({t[-1] - t[0]:.4f} s)')
    available = bagmod.available_columns(series)
    no_data = [c for c in COLUMNS if c not in available]
    if no_data:
        row('columns without data', esc(column_note(no_data, info)))
    parts.append('</table>')
    if info['kind'] == 'bag':
        parts.append('<h2>Topics</h2><table><tr><th>topic</th><th>type</th>'
                     '<th>messages</th><th>type hash</th><th>used for</th></tr>')
        for topic in info['topics']:
            role = topic['role']
            used = 'time series' if role else '-'
            if role and role == info['row_topic']:
                used = 'time series (rows)'
            parts.append(
                f'<tr><td><code>{esc(topic["name"])}</code></td><td><code>{esc(topic["type"])}'
                f'</code></td><td class="num">{topic["count"]}</td>'
                f'<td><code>{esc(topic["type_hash"] or "-")}</code></td><td>{used}</td></tr>'
            )
        parts.append('</table>')
    return parts


def _scenario_table(inputs: PageInputs) -> list[str]:
    esc = html.escape
    parts = ['<h2>Scenario</h2>', f'<p class="note">{esc(inputs.scenario_note)}</p>']
    if not inputs.scenario_rows:
        block = inputs.metrics.get('scenario')
        if isinstance(block, Mapping) and block:
            parts.append('<table id="scenario">')
            parts.extend(f'<tr><th>{esc(str(k))}</th><td>{esc(_fmt(v))}</td></tr>'
                         for k, v in block.items())
            parts.append('</table>')
        else:
            parts.append('<table id="scenario"><tr><td>not known</td></tr></table>')
        return parts
    parts.append('<table id="scenario"><tr><th>group</th><th>setting</th><th>value</th></tr>')
    last = None
    for group, key, value in inputs.scenario_rows:
        shown = group if group != last else ''
        last = group
        parts.append(f'<tr data-group="{esc(group)}"><td class="group">{esc(shown)}</td>'
                     f'<td>{esc(key)}</td><td>{esc(value)}</td></tr>')
    parts.append('</table>')
    return parts


def _metrics_table(inputs: PageInputs) -> list[str]:
    esc = html.escape
    available = bagmod.available_columns(inputs.series)
    flat = flatten_metrics({k: v for k, v in inputs.metrics.items() if k not in _NOT_METRICS})
    parts = [
        '<h2>Metrics</h2>',
        f'<p class="note">Errors over t &gt; {TRANSIENT_S:g} s (the start-up transient is '
        'left out); computed by <code>twsbr_offline.metrics.compute_metrics</code>, also in '
        '<code>metrics.json</code> under the key shown.</p>',
        '<table id="metrics"><tr><th>metric</th><th>value</th><th>unit</th><th>meaning</th>'
        '<th>key</th><th>note</th></tr>',
    ]
    known = [m.key for m in METRIC_INFO]
    for key in known + [k for k in flat if k not in METRICS_BY_KEY]:
        if key not in flat:
            continue
        value = flat[key]
        meta = METRICS_BY_KEY.get(key)
        label, unit, meaning = (meta.label, meta.unit, meta.meaning) if meta else (key, '', '')
        note = metric_note(key, value, available, inputs.info)
        parts.append(
            f'<tr data-key="{esc(key)}"><td>{esc(label)}</td>'
            f'<td class="num">{esc(_fmt(value))}</td><td>{esc(unit)}</td>'
            f'<td>{esc(meaning)}</td><td><code>{esc(key)}</code></td>'
            f'<td class="note">{esc(note)}</td></tr>'
        )
    parts.append('</table>')
    return parts


def _animation_html(inputs: PageInputs) -> list[str]:
    esc = html.escape
    anim = inputs.animation
    if anim is None:
        return ['<figure id="animation"><figcaption>No animation: it needs a position and a '
                'pitch (true or measured).</figcaption></figure>']
    data = base64.b64encode(anim.gif).decode('ascii')
    src = anim.sources
    stand_in = []
    if src['position'] != 'x' or src['pitch'] != 'psi':
        stand_in.append(f'measured {src["position"]}, {src["pitch"]} (no ground truth)')
    if src['slope'] != 'alpha':
        stand_in.append(f'the slope from {src["slope"]}')
    caption = (f'The robot from the side, real time ({anim.seconds:.1f} s, {anim.frames} '
               'frames, looping): body leaning by psi from the dashed gravity vertical, '
               'the ground at the slope alpha; the orange mark is x_r. Also '
               '<code>robot.gif</code>.')
    if stand_in:
        caption += ' Drawn from ' + esc('; '.join(stand_in)) + '.'
    return [f'<figure id="animation"><img alt="animation of the robot" '
            f'src="data:image/gif;base64,{data}"><figcaption>{caption}</figcaption></figure>']


def render_page(inputs: PageInputs) -> str:
    """The report as one HTML document."""
    esc = html.escape
    parts = [
        '<!DOCTYPE html>', '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f'<title>{esc(inputs.title)}: {esc(inputs.verdict.summary())}</title>',
        f'<style>{_CSS}</style>',
    ]
    if inputs.plots is not None:
        parts.append(f'<script>{inputs.plotly_js}</script>')
    parts += ['</head><body><div class="page">', f'<h1>{esc(inputs.title)}</h1>']
    parts += _verdict_html(inputs)
    parts.append('<div class="main"><div>')
    if inputs.plots is not None:
        note = ('Drag to zoom (all panels follow), double-click to reset, click a legend '
                'entry to hide it.')
        if inputs.plots.reduced:
            note += (' Long series are drawn as their min/max envelope (every peak kept); '
                     '<code>timeseries.csv</code> has every sample.')
        if inputs.plots.skipped:
            note += ' Left out: ' + esc('; '.join(f'{k} ({v})' for k, v in
                                                  inputs.plots.skipped.items())) + '.'
        parts.append(f'<div id="{DIV_ID}"></div><p class="note">{note}</p>')
    else:
        parts.append(f'<div id="{DIV_ID}"><p>No panel has data to plot.</p></div>')
    parts.append('</div>')
    parts += _animation_html(inputs)
    parts.append('</div>')
    parts += _scenario_table(inputs)
    parts += _metrics_table(inputs)
    parts += _run_table(inputs)
    parts.append('<h2>Figures (PNG, as in <code>figures/</code>)</h2>')
    for path in inputs.figures:
        data = base64.b64encode(path.read_bytes()).decode('ascii')
        parts.append(f'<figure class="png"><img alt="{esc(path.stem)}" '
                     f'src="data:image/png;base64,{data}">'
                     f'<figcaption><code>{esc(path.name)}</code></figcaption></figure>')
    if not inputs.figures:
        parts.append('<p>No figure could be drawn.</p>')
    if inputs.skipped_figures:
        parts.append('<h2>Panels left out</h2><table><tr><th>figure</th><th>why</th></tr>')
        for name, reason in inputs.skipped_figures.items():
            why = esc(skip_reason(reason, inputs.info))
            parts.append(f'<tr><td><code>{esc(name)}</code></td><td>{why}</td></tr>')
        parts.append('</table>')
    parts.append('</div>')
    if inputs.plots is not None:
        parts.append(f'<script>{plot_script(inputs.plots)}</script>')
    parts.append('</body></html>')
    return '\n'.join(parts) + '\n'
