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
* ``DIR/robot.gif``: :func:`twsbr_tools.animation.render_animation`, the robot on the slope;
* ``DIR/report.html`` (:mod:`twsbr_tools.report_page`): the verdict first (balanced or fell
  at t, the three main errors with units, pass/fail against
  :data:`twsbr_offline.metrics.SCENARIO_1_BOUNDS`), interactive plots (plotly, plotly.js
  embedded: it works offline) beside the animation, the scenario table
  (:mod:`twsbr_tools.scenario_table`), the metrics with units and meaning, run info (source,
  topics and message counts, duration), the PNG figures, and each left-out panel with the
  reason (a real robot's bag has no ground truth).

The verdict line is also printed on stderr.

Exit status: 0 on success, 2 when the input cannot be read (truncated or corrupt bag, not a
bag or run directory, no samples), 1 when the output cannot be written.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from twsbr_common.series import ROW_TOPICS
from twsbr_core.loop import COLUMNS
from twsbr_core.params import TABLE_1
from twsbr_offline.io import (
    atomic_output_dir,
    read_timeseries_csv,
    write_json_atomic,
    write_timeseries_csv,
)
from twsbr_offline.metrics import Verdict, compute_metrics, run_verdict

from . import bag as bagmod
from .animation import render_animation
from .report_page import PageInputs, render_page
from .report_plots import build_plots
from .scenario_table import resolve_scenario, scenario_rows

if TYPE_CHECKING:
    from twsbr_offline.figures import FigureSet  # matplotlib: imported when figures are drawn

PROG = 'twsbr-report'
EXIT_OK = 0
EXIT_OUTPUT = 1
EXIT_INPUT = 2

class InputError(Exception):
    """The input is not a readable bag or run directory (one-line text)."""


# --------------------------------------------------------------------------------------
# Inputs.
def _is_bag_dir(path: Path) -> bool:
    return (path / 'metadata.yaml').is_file()


def _mcap_has_footer(path: Path) -> bool:
    """Whether the MCAP file ends with its magic (a killed recorder's file does not)."""
    magic = b'\x89MCAP0\r\n'
    try:
        with path.open('rb') as f:
            f.seek(0, 2)
            if f.tell() < 2 * len(magic):
                return False
            f.seek(-len(magic), 2)
            return f.read() == magic
    except OSError:
        return False


def _not_closed(path: Path, bag: Path) -> str:
    return (f'{path}: the recording was not closed (its recorder was killed?); '
            f'run `twsbr-record --reindex {bag}` first')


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
        if any(p.suffix in ('.mcap', '.db3') for p in path.iterdir()):
            raise InputError(_not_closed(path, path))
        raise InputError(
            f'{path}: neither a rosbag2 bag (no metadata.yaml) nor a run directory '
            f'(no timeseries.csv)'
        )
    if path.is_file() and path.suffix == '.mcap' and not _mcap_has_footer(path):
        raise InputError(_not_closed(path, path.parent))
    try:
        contents = bagmod.read_bag(path, namespace)
    except bagmod.BagError as exc:
        raise InputError(str(exc)) from None
    series = contents.builder.series()
    row_topic = contents.builder.row_topic()
    if row_topic is None:
        wanted = ', '.join(ROW_TOPICS)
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
    parser.add_argument('--scenario', metavar='NAME_OR_YAML',
                        help='the scenario the run used, for the scenario table and the '
                        'torque limit (default: the one metrics.json names; a bag names none)')
    parser.add_argument('--title', help='report title (default: from the input name)')
    return parser


def write_report(
    out: Path,
    series: Mapping[str, np.ndarray],
    info: Mapping[str, Any],
    metrics: Mapping[str, Any],
    *,
    title: str,
    scenario: str | None = None,
) -> tuple[Verdict, FigureSet]:
    """Write metrics.json, timeseries.csv, figures/, robot.gif and report.html into ``out``.

    ``out`` is a fresh directory (:func:`main` writes into a temporary one and renames it).
    """
    from plotly.offline import get_plotlyjs

    from twsbr_offline.figures import write_figures

    available = bagmod.available_columns(series)
    verdict = run_verdict(available, metrics)
    write_json_atomic(out / 'metrics.json', metrics)
    write_timeseries_csv(out / 'timeseries.csv', series)
    figs = write_figures(available, out / 'figures')
    sc, scenario_note = resolve_scenario(metrics.get('scenario'), scenario)
    robot = sc.true_robot if sc is not None else TABLE_1
    anim = render_animation(available, robot, fall_time_s=verdict.fall_time_s)
    if anim is not None:
        (out / 'robot.gif').write_bytes(anim.gif)
    plots = build_plots(
        available, verdict.bounds, fall_time_s=verdict.fall_time_s,
        torque_limit=sc.controller.torque_limit if sc is not None else None,
    )
    page = render_page(PageInputs(
        title=title, series=series, info=info, metrics=metrics, verdict=verdict,
        scenario_rows=scenario_rows(sc) if sc is not None else [],
        scenario_note=(f'From {scenario_note}.' if sc is not None else
                       f'Scenario settings not shown: {scenario_note}.'),
        plots=plots, plotly_js=get_plotlyjs() if plots is not None else '', animation=anim,
        figures=figs.written, skipped_figures=figs.skipped,
    ))
    (out / 'report.html').write_text(page, encoding='utf-8')
    return verdict, figs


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
            verdict, figs = write_report(tmp, series, info, metrics, title=title,
                                         scenario=args.scenario)
    except Exception as exc:
        print(f'{PROG}: error: cannot write {args.out}: {type(exc).__name__}: {exc}',
              file=sys.stderr)
        return EXIT_OUTPUT
    print(f'{PROG}: wrote {args.out} ({len(figs.written)} figures, {len(figs.skipped)} '
          f'left out, {len(series["t"])} samples)', file=sys.stderr)
    print(f'{PROG}: {verdict.summary()}', file=sys.stderr)
    print(json.dumps(json.loads((args.out / 'metrics.json').read_text()), indent=2))
    return EXIT_OK


if __name__ == '__main__':
    raise SystemExit(main())
