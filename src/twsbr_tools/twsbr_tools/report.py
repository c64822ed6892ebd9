"""``twsbr-report``: metrics, figures and one self-contained HTML report from a bag or a run.

::

    twsbr-report runs/bag1 --out runs/bag1-report        # a rosbag2 bag (MCAP or sqlite3)
    twsbr-report runs/bag1/bag1.mcap --out report         # a bare .mcap / .db3 file
    twsbr-report runs/demo --out runs/demo-report         # a run dir (timeseries.csv)

From a bag it assembles the time series of :data:`twsbr_core.loop.COLUMNS` from the
twsbr topics by header stamp, as the launcher's monitor does (see :mod:`twsbr_tools.bag`);
from a run directory it reads ``timeseries.csv`` (``twsbr-launch``, ``twsbr-simulate``). It
writes, all or nothing (a failure leaves ``--out`` untouched):

* ``DIR/metrics.json``: :func:`twsbr_offline.metrics.compute_metrics` of the series (columns
  without any data left out, so metrics that need them are ``null``), plus ``samples`` and
  ``source``;
* ``DIR/timeseries.csv``: the series (all columns, NaN where there is no data);
* ``DIR/figures/*.png``: :func:`twsbr_offline.figures.write_figures`; panels whose data is
  missing (e.g. ground truth, absent in a real robot's bag) are skipped;
* ``DIR/report.html``: run info (source, topics and message counts, duration), a metrics
  table, the figures embedded as base64 PNG, and each skipped panel with the reason.

Exit status: 0 on success, 2 when the input cannot be read (truncated or corrupt bag, not a
bag or run directory, no samples), 1 when the output cannot be written.
"""

from __future__ import annotations

import argparse
import base64
import datetime
import html
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twsbr_core.loop import COLUMNS
from twsbr_offline.io import (
    atomic_output_dir,
    read_timeseries_csv,
    write_json_atomic,
    write_timeseries_csv,
)
from twsbr_offline.metrics import TRANSIENT_S, compute_metrics

from . import bag as bagmod

PROG = 'twsbr-report'
EXIT_OK = 0
EXIT_OUTPUT = 1
EXIT_INPUT = 2

#: Columns each metric needs (to say why one is null).
METRIC_NEEDS: dict[str, tuple[str, ...]] = {
    'fell': ('psi',),
    'x_max_abs_error_m': ('x', 'x_r'),
    'x_rms_error_m': ('x', 'x_r'),
    'psi_ref_max_abs_error_rad': ('psi', 'psi_ref'),
    'delta_max_abs_error_rad': ('delta', 'delta_r'),
    'alpha_final_abs_error_rad': ('alpha', 'alpha_hat'),
    'alpha_settle_s': ('alpha', 'alpha_hat'),
    'velocity_rmse.x_dot': ('x_dot', 'x_dot_hat'),
    'velocity_rmse.psi_dot': ('psi_dot', 'psi_dot_hat'),
    'velocity_rmse.delta_dot': ('delta_dot', 'delta_dot_hat'),
    'torque_max_abs_Nm.c_psi': ('c_psi',),
    'torque_max_abs_Nm.c_delta': ('c_delta',),
    'torque_max_abs_Nm.c_left': ('c_left',),
    'torque_max_abs_Nm.c_right': ('c_right',),
}

#: Figure panel -> the columns it is about (for the "why skipped" text).
_GROUND_TRUTH_COLUMNS = frozenset(
    c for c, t in bagmod.COLUMN_TOPICS.items() if t in bagmod.GROUND_TRUTH_TOPICS
)


class InputError(Exception):
    """The input is not a readable bag or run directory (one-line text)."""


# --------------------------------------------------------------------------------------
# Inputs.
def _is_bag_dir(path: Path) -> bool:
    return (path / 'metadata.yaml').is_file()


def load_input(path: Path, namespace: str = '') -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """``(series, info)`` of a bag (dir, .mcap, .db3) or a run directory / timeseries.csv.

    Raises:
        InputError: not readable (the bag's own error, or what is wrong).
    """
    if not path.exists():
        raise InputError(f'{path}: no such file or directory')
    if path.is_dir() and not _is_bag_dir(path) and (path / 'timeseries.csv').is_file():
        return _load_run(path / 'timeseries.csv')
    if path.is_file() and path.suffix == '.csv':
        return _load_run(path)
    if path.is_dir() and not _is_bag_dir(path):
        files = sorted(p.name for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
        hint = (f' (a recording that was not closed? its storage file {files[0]} can be '
                'given directly)') if files else ''
        raise InputError(
            f'{path}: neither a rosbag2 bag (no metadata.yaml) nor a run directory '
            f'(no timeseries.csv){hint}'
        )
    try:
        contents = bagmod.read_bag(path, namespace)
    except bagmod.BagError as exc:
        raise InputError(str(exc)) from None
    series = contents.builder.series()
    row_topic = contents.builder.row_topic()
    if row_topic is None:
        wanted = ', '.join(bagmod.ROW_TOPICS)
        raise InputError(f'{path}: the bag has no messages on any of {wanted}; no time series')
    info: dict[str, Any] = {
        'kind': 'bag',
        'source': str(path.resolve()),
        'storage': contents.storage,
        'ros_distro': contents.ros_distro,
        'start_ns': contents.start_ns,
        'duration_s': contents.duration_s,
        'message_count': contents.message_count,
        'row_topic': row_topic,
        'wall_seconds': contents.row_topic_seconds,
        'topics': [
            {'name': t.name, 'type': t.type_name, 'count': t.count, 'type_hash': t.type_hash,
             'role': t.role}
            for t in sorted(contents.topics.values(), key=lambda t: t.name)
        ],
        'present_roles': sorted({t.role for t in contents.topics.values() if t.role and t.count}),
    }
    return series, info


def _load_run(csv_path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    try:
        series = read_timeseries_csv(csv_path)
    except (OSError, ValueError) as exc:
        raise InputError(' '.join(f'cannot read {csv_path}: {exc}'.split())) from None
    if 't' not in series:
        raise InputError(f'{csv_path}: no column t')
    unknown = [c for c in series if c not in COLUMNS]
    for name in unknown:
        del series[name]
    for name in COLUMNS:
        if name not in series:
            series[name] = np.full(len(series['t']), np.nan)
    info: dict[str, Any] = {'kind': 'run', 'source': str(csv_path.parent.resolve()),
                            'csv': str(csv_path.resolve()), 'wall_seconds': None}
    metrics_path = csv_path.parent / 'metrics.json'
    if metrics_path.is_file():
        try:
            previous = json.loads(metrics_path.read_text(encoding='utf-8'))
        except (OSError, ValueError):
            previous = {}
        for key in ('scenario', 'mode', 'wall_seconds'):
            if isinstance(previous, dict) and previous.get(key) is not None:
                info[key] = previous[key]
    return series, info


# --------------------------------------------------------------------------------------
# Report.
def report_metrics(series: Mapping[str, np.ndarray], info: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`compute_metrics` on the columns that have data, plus ``samples``, ``source``."""
    available = bagmod.available_columns(series)
    metrics = compute_metrics(available, wall_seconds=info.get('wall_seconds'))
    for key in ('scenario', 'mode'):
        if key in info:
            metrics[key] = info[key]
    metrics['samples'] = len(series['t'])
    metrics['source'] = info['source']
    return metrics


def _flatten(metrics: Mapping[str, Any], prefix: str = '') -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for key, value in metrics.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.extend(_flatten(value, name + '.'))
        else:
            out.append((name, value))
    return out


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return 'inf' if math.isinf(value) else f'{value:.6g}'
    return str(value)


def _column_note(columns: Sequence[str], info: Mapping[str, Any]) -> str:
    """Why these columns have no data: ground truth absent, topic absent, or only NaN."""
    gt = [c for c in columns if c in _GROUND_TRUTH_COLUMNS]
    rest = [c for c in columns if c not in _GROUND_TRUTH_COLUMNS]
    notes = []
    if gt:
        if info.get('kind') == 'bag':
            needed = sorted({bagmod.COLUMN_TOPICS[c] for c in gt})
            where = (f'needs ground truth ({", ".join(needed)}), which only a simulator '
                     'publishes and this bag does not have')
        else:
            where = 'needs ground truth, which this run does not have'
        notes.append(f'no data for {", ".join(gt)}: {where}')
    if rest:
        text = f'no data for {", ".join(rest)}'
        if info.get('kind') == 'bag':
            present = set(info.get('present_roles', []))
            absent = sorted({bagmod.COLUMN_TOPICS[c] for c in rest
                             if c in bagmod.COLUMN_TOPICS} - present)
            text += (f': topic(s) {", ".join(absent)} not in the bag' if absent
                     else ': published as NaN or left out of the messages')
        notes.append(text)
    return '; '.join(notes)


def _metric_note(name: str, value: Any, available: Mapping[str, np.ndarray],
                 info: Mapping[str, Any]) -> str:
    needs = METRIC_NEEDS.get(name, ())
    missing = [c for c in needs if c not in available]
    if missing and (value is None or name == 'fell'):
        return _column_note(missing, info) + ('; reported as no' if name == 'fell' else '')
    if value is None and name == 'alpha_settle_s':
        return 'the slope estimate never settled (or the slope never changed)'
    if value is None and name in METRIC_NEEDS:
        return f'no samples after the {TRANSIENT_S:g} s transient'
    return ''


_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 70em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.5em 0; }
td, th { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
code { font-size: 0.9em; } .note { color: #666; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 0.9em; }
"""


def render_html(
    series: Mapping[str, np.ndarray],
    info: Mapping[str, Any],
    metrics: Mapping[str, Any],
    figures: Sequence[Path],
    skipped: Mapping[str, str],
    title: str,
) -> str:
    """The self-contained report page."""
    esc = html.escape
    available = bagmod.available_columns(series)
    t = np.asarray(series['t'], dtype=float)
    parts = [
        '<!DOCTYPE html>', '<html lang="en"><head><meta charset="utf-8">',
        f'<title>{esc(title)}</title><style>{_CSS}</style></head><body>',
        f'<h1>{esc(title)}</h1>',
        '<h2>Run</h2><table>',
    ]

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
        for key in ('scenario', 'mode'):
            if key in info:
                row(key, esc(str(info[key])))
    row('samples', str(len(t)))
    if len(t):
        row('time span', f'{t[0]:.4f} s to {t[-1]:.4f} s ({t[-1] - t[0]:.4f} s)')
    no_data = [c for c in COLUMNS if c not in available]
    if no_data:
        row('columns without data', esc(_column_note(no_data, info)))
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

    parts.append(f'<h2>Metrics</h2><p class="note">Errors over t &gt; {TRANSIENT_S:g} s; '
                 'computed by <code>twsbr_offline.metrics.compute_metrics</code>, also in '
                 '<code>metrics.json</code>.</p>')
    parts.append('<table><tr><th>metric</th><th>value</th><th>note</th></tr>')
    for name, value in _flatten(metrics):
        if name in ('source',):
            continue
        shown = 'null' if value is None else _fmt(value)
        note = _metric_note(name, value, available, info)
        parts.append(f'<tr><td><code>{esc(name)}</code></td><td class="num">{esc(shown)}</td>'
                     f'<td class="note">{esc(note)}</td></tr>')
    parts.append('</table>')

    parts.append('<h2>Figures</h2>')
    for path in figures:
        data = base64.b64encode(path.read_bytes()).decode('ascii')
        parts.append(f'<figure><img alt="{esc(path.stem)}" src="data:image/png;base64,{data}">'
                     f'<figcaption><code>{esc(path.name)}</code></figcaption></figure>')
    if not figures:
        parts.append('<p>No figure could be drawn.</p>')
    if skipped:
        parts.append('<h2>Panels left out</h2><table><tr><th>figure</th><th>why</th></tr>')
        for name, reason in skipped.items():
            why = esc(_skip_reason(reason, info))
            parts.append(f'<tr><td><code>{esc(name)}</code></td><td>{why}</td></tr>')
        parts.append('</table>')
    parts.append('</body></html>')
    return '\n'.join(parts) + '\n'


def _skip_reason(reason: str, info: Mapping[str, Any]) -> str:
    """``write_figures``' reason, with the topics (and ground truth) it comes down to."""
    columns = [c for c in COLUMNS if f"'{c}'" in reason]
    if not columns:
        return reason
    return f'{reason} ({_column_note(columns, info)})'


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Metrics, figures and a self-contained HTML report from a rosbag2 bag '
        '(MCAP or sqlite3; directory or bare file) or a run directory with timeseries.csv.',
    )
    parser.add_argument('input', type=Path, metavar='BAG|RUN_DIR')
    parser.add_argument('--out', required=True, type=Path, help='output directory (replaced)')
    parser.add_argument('--namespace', default='',
                        help='namespace of the twsbr topics in the bag (default: the root, '
                        'or the only match of each topic name)')
    parser.add_argument('--title', help='report title (default: from the input name)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-report``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        series, info = load_input(args.input, args.namespace)
        if len(series['t']) == 0:
            raise InputError(f'{args.input}: no samples')
        metrics = report_metrics(series, info)
    except InputError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return EXIT_INPUT
    title = args.title or f'twsbr report: {args.input.resolve().name}'
    try:
        with atomic_output_dir(args.out) as tmp:
            write_json_atomic(tmp / 'metrics.json', metrics)
            write_timeseries_csv(tmp / 'timeseries.csv', series)
            from twsbr_offline.figures import write_figures

            figs = write_figures(bagmod.available_columns(series), tmp / 'figures')
            page = render_html(series, info, metrics, figs.written, figs.skipped, title)
            (tmp / 'report.html').write_text(page, encoding='utf-8')
    except Exception as exc:
        print(f'{PROG}: error: cannot write {args.out}: {type(exc).__name__}: {exc}',
              file=sys.stderr)
        return EXIT_OUTPUT
    print(f'{PROG}: wrote {args.out} ({len(figs.written)} figures, {len(figs.skipped)} '
          f'left out, {len(series["t"])} samples)', file=sys.stderr)
    print(json.dumps(json.loads((args.out / 'metrics.json').read_text()), indent=2))
    return EXIT_OK


if __name__ == '__main__':
    raise SystemExit(main())
