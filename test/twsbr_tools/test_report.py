"""twsbr-report: metrics, figures and HTML from a bag (MCAP / sqlite3) or a run directory."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from tools_helpers import (
    START_TIMEOUT_S,
    assert_metrics_equal,
    series_messages,
    start_recorder,
    stop_recorder,
    synthetic_series,
    write_series_bag,
)

from twsbr_bringup import topics
from twsbr_core.io import read_timeseries_csv, write_timeseries_csv
from twsbr_core.metrics import compute_metrics
from twsbr_core.simulation import COLUMNS
from twsbr_tools import bagwriter, msgtypes, record, report
from twsbr_tools.bag import SERIES_TOPICS


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_report_from_bag_matches_compute_metrics(tmp_path, storage) -> None:
    series = synthetic_series()
    bag = write_series_bag(tmp_path / 'bag', series, storage=storage)
    out = tmp_path / 'report'
    assert report.main([str(bag), '--out', str(out)]) == 0
    want = compute_metrics(series)
    assert want['x_max_abs_error_m'] is not None and want['alpha_settle_s'] is not None
    got = json.loads((out / 'metrics.json').read_text())
    assert_metrics_equal(got, want)
    assert got['samples'] == len(series['t'])
    back = read_timeseries_csv(out / 'timeseries.csv')
    assert list(back) == list(COLUMNS)
    for name in COLUMNS:
        np.testing.assert_array_equal(back[name], series[name], err_msg=name)
    pngs = sorted(p.name for p in (out / 'figures').glob('*.png'))
    assert 'fig_x.png' in pngs and 'fig_alpha.png' in pngs and len(pngs) == 10
    page = (out / 'report.html').read_text()
    assert page.count('src="data:image/png;base64,') == len(pngs)
    assert '/ground_truth/state' in page and 'x_max_abs_error_m' in page
    assert 'Panels left out' not in page


def test_report_without_ground_truth_skips_panels(tmp_path) -> None:
    series = synthetic_series()
    bag = write_series_bag(tmp_path / 'bag', series, ground_truth=False)
    out = tmp_path / 'report'
    assert report.main([str(bag), '--out', str(out)]) == 0
    got = json.loads((out / 'metrics.json').read_text())
    assert got['x_max_abs_error_m'] is None and got['velocity_rmse']['x_dot'] is None
    assert got['alpha_final_abs_error_rad'] is None
    assert got['torque_max_abs_Nm']['c_psi'] == compute_metrics(series)['torque_max_abs_Nm'][
        'c_psi']
    assert got['samples'] == len(series['t'])  # rows from the measurements
    pngs = {p.stem for p in (out / 'figures').glob('*.png')}
    assert {'fig_x', 'fig_psi', 'fig_torques'} <= pngs  # measured x / psi instead of truth
    assert not {'fig_x_dot', 'fig_alpha'} & pngs
    page = (out / 'report.html').read_text()
    assert 'Panels left out' in page and 'fig_x_dot' in page
    assert 'needs ground truth (ground_truth/state)' in page
    assert 'ground_truth/slope' in page


def test_report_from_run_dir(tmp_path) -> None:
    series = synthetic_series()
    run = tmp_path / 'run'
    write_timeseries_csv(run / 'timeseries.csv', series)
    (run / 'metrics.json').write_text(json.dumps({'scenario': 'synthetic', 'mode': 'offline'}))
    out = tmp_path / 'report'
    assert report.main([str(run), '--out', str(out)]) == 0
    got = json.loads((out / 'metrics.json').read_text())
    assert_metrics_equal(got, compute_metrics(series))
    assert got['scenario'] == 'synthetic'
    assert 'run directory' in (out / 'report.html').read_text()


def test_report_truncated_bag_exit_2_nothing_written(tmp_path) -> None:
    bag = write_series_bag(tmp_path / 'bag', synthetic_series(3.0))
    mcap_file = bag / 'bag.mcap'
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[: len(data) // 2])
    out = tmp_path / 'report'
    cmd = [str(Path(sys.executable).parent / 'twsbr-report'), str(bag), '--out', str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('twsbr-report: error: cannot read bag')
    assert 'truncated or corrupt' in lines[0]
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith('.')] == []

    out.mkdir()
    (out / 'keep.txt').write_text('old')
    assert report.main([str(mcap_file), '--out', str(out)]) == 2  # a bare, truncated .mcap
    assert [p.name for p in out.iterdir()] == ['keep.txt']

    (bag / 'metadata.yaml').unlink()  # a recording that was never closed
    assert report.main([str(bag), '--out', str(out)]) == 2


def test_report_of_a_killed_bag_says_reindex_then_reads_it(tmp_path) -> None:
    """A bag whose writer died (no footer, no metadata.yaml): one line saying what to do, for
    the directory and for the bare .mcap; after ``twsbr-record --reindex`` the report is the
    series' (everything had been flushed)."""
    series = synthetic_series(4.0)
    bag = tmp_path / 'bag'
    writer = bagwriter.BagWriter(bag, 'mcap')
    writer.open()
    handles = {}
    for rel, (type_name, _first, _extract) in SERIES_TOPICS.items():
        msgdef, rihs01 = msgtypes.message_definition(type_name)
        handles[rel] = writer.add_topic(bagwriter.TopicMetadata(
            '/' + rel, type_name, rihs01, [], message_definition=msgdef))
    for k in range(len(series['t'])):
        for rel, msg in series_messages(series, k).items():
            writer.write(handles[rel], 1_700_000_000_000_000_000 + k, serialize_message(msg))
    writer.flush()
    writer.abort()  # as a SIGKILL leaves it
    out = tmp_path / 'report'
    for given in (bag, bag / 'bag.mcap'):
        cmd = [str(Path(sys.executable).parent / 'twsbr-report'), str(given), '--out', str(out)]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        assert proc.returncode == report.EXIT_INPUT
        assert proc.stderr.strip().splitlines() == [
            f'twsbr-report: error: {given}: the recording was not closed (its recorder was '
            f'killed?); run `twsbr-record --reindex {bag}` first']
        assert not out.exists()
    assert record.main(['--reindex', str(bag)]) == record.EXIT_OK
    assert report.main([str(bag), '--out', str(out)]) == report.EXIT_OK
    assert_metrics_equal(json.loads((out / 'metrics.json').read_text()), compute_metrics(series))


# --------------------------------------------------------------------------------------
# A lockstep run of the four nodes, recorded by twsbr-record.
LOCKSTEP_S = 6.0


@pytest.mark.ros
def test_report_of_recorded_lockstep_run_matches_offline(ros_env, graph_factory,
                                                         tmp_path) -> None:
    """The graph's nodes as twsbr-launch starts them, with twsbr-record as the recorder the
    simulator waits for (``wait_for_monitor``: it holds sample 0 until the recorder's
    ``--ready-topic`` message); the report of the bag matches the offline metrics of the
    same scenario (as test_graph does for the launcher's own monitor)."""
    from twsbr_bringup import launch
    from twsbr_core.metrics import result_metrics
    from twsbr_core.scenario import load_scenario
    from twsbr_core.simulation import simulate

    bag = tmp_path / 'bag'
    rec = start_recorder(ros_env, '-o', str(bag), '--ready-topic', topics.RECORDER_READY)
    watcher = graph_factory()
    nodes: dict[str, subprocess.Popen[bytes]] = {}
    logs: dict[str, Any] = {}
    try:
        watcher.wait_for(lambda: watcher.node.count_subscribers('/ground_truth/state') >= 1,
                         START_TIMEOUT_S, 'the recorder')
        args = launch.build_parser().parse_args(
            ['--scenario', 'paper_scenario_1', '--duration', str(LOCKSTEP_S), '--out', 'unused'])
        logs.update({name: (tmp_path / f'{name}.log').open('wb') for name, _ in launch.NODES})
        for name, cmd in launch.node_commands(args).items():
            nodes[name] = subprocess.Popen(cmd, env=ros_env, stdout=logs[name],
                                           stderr=subprocess.STDOUT)
        try:
            nodes['sim'].wait(timeout=60)
        except subprocess.TimeoutExpired:
            raise AssertionError('the lockstep run did not finish in 60 s: '
                                 + (tmp_path / 'sim.log').read_text()[-2000:]) from None
        assert nodes['sim'].returncode == 0, (tmp_path / 'sim.log').read_text()[-3000:]
    finally:
        for proc in nodes.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in nodes.values():
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        code, err = stop_recorder(rec)
        for log in logs.values():
            log.close()
    assert code == 0, err[-3000:]

    out = tmp_path / 'report'
    assert report.main([str(bag), '--out', str(out)]) == 0
    offline = simulate(load_scenario('paper_scenario_1').with_overrides(duration=LOCKSTEP_S))
    want = result_metrics(offline)
    got = json.loads((out / 'metrics.json').read_text())
    assert got['samples'] == len(offline.data)  # every sample recorded
    assert got['fell'] is want['fell'] is False
    for key, value in _flat(want).items():
        if key == 'wall_seconds':
            continue
        other = _flat(got)[key]
        assert (other is None) == (value is None), key
        if isinstance(value, float):
            assert abs(other - value) <= 1e-6, (key, other, value)
    series = read_timeseries_csv(out / 'timeseries.csv')
    for name in COLUMNS:
        if name == 's_2':
            continue
        a, b = offline.column(name), series[name]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        assert np.nanmax(np.abs(a - b), initial=0.0) <= 1e-6, name


def _flat(metrics: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if isinstance(value, dict):
            out.update(_flat(value, f'{prefix}{key}.'))
        else:
            out[prefix + key] = value
    return out
