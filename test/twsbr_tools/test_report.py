"""twsbr-report: metrics, the verdict, the scenario table, plots and animation; in a browser.

Bags are written directly from a synthetic series (rosbags writer, rclpy serialization: no
DDS); run directories come from short offline simulations of paper scenario 1 (balanced with
the default law, fallen with the paper's law). The browser tests open the reports in headless
Chromium (Debian's package) over the DevTools protocol (:mod:`twsbr_tools.browser`). A killed
recording is reported as one line until ``twsbr-record --reindex``; one ROS test records a
lockstep run of the four nodes with ``twsbr-record`` and checks its report against offline.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from rclpy.serialization import serialize_message

from twsbr_common import topics
from twsbr_common.series import SERIES_TOPICS
from twsbr_core.loop import COLUMNS
from twsbr_core.scenario import load_scenario
from twsbr_offline.cli import scenario_block
from twsbr_offline.io import read_timeseries_csv, write_json_atomic, write_timeseries_csv
from twsbr_offline.metrics import (
    FALL_PITCH,
    METRIC_INFO,
    SCENARIO_1_BOUNDS,
    compute_metrics,
    flatten_metrics,
    result_metrics,
    result_series,
    run_verdict,
)
from twsbr_offline.simulation import simulate
from twsbr_testing.tools import (
    START_TIMEOUT_S,
    assert_metrics_equal,
    series_messages,
    start_recorder,
    stop_recorder,
    synthetic_series,
    write_series_bag,
)
from twsbr_tools import bagwriter, browser, msgtypes, record, report
from twsbr_tools.report_plots import envelope
from twsbr_tools.scenario_table import resolve_scenario, scenario_rows

#: Scenario 1 up to just after its slope change (t = 20 s, 1 s ramp): the verdict has all
#: three errors and both bounds to check.
BALANCED_S = 25.0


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
    assert page.count('<figure class="png"><img alt=') == len(pngs)  # embedded PNGs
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
    for key, value in flatten_metrics(want).items():
        if key == 'wall_seconds':
            continue
        other = flatten_metrics(got)[key]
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


# --------------------------------------------------------------------------------------
# Runs of paper scenario 1 as run directories (as twsbr-simulate / twsbr-launch write them).
def write_run(path: Path, law: str | None = None, duration: float = BALANCED_S) -> Path:
    scenario = load_scenario('paper_scenario_1').with_overrides(law=law, duration=duration)
    result = simulate(scenario)
    write_timeseries_csv(path / 'timeseries.csv', result_series(result))
    metrics = result_metrics(result)
    metrics['scenario'] = scenario_block(scenario)
    metrics['mode'] = 'offline'
    write_json_atomic(path / 'metrics.json', metrics)
    return path


@pytest.fixture(scope='module')
def balanced(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Report directory of scenario 1 with the default law (it balances, within bounds)."""
    root = tmp_path_factory.mktemp('balanced')
    run = write_run(root / 'run')
    assert report.main([str(run), '--out', str(root / 'report')]) == 0
    return root / 'report'


@pytest.fixture(scope='module')
def fallen(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, float]:
    """(report dir, first t with |psi| > FALL_PITCH) of scenario 1 with the paper's law."""
    root = tmp_path_factory.mktemp('fallen')
    run = write_run(root / 'run', law='paper', duration=10.0)
    series = read_timeseries_csv(run / 'timeseries.csv')
    over = np.nonzero(np.abs(series['psi']) > FALL_PITCH)[0]
    assert len(over), 'the paper law is expected to topple the robot in scenario 1'
    assert report.main([str(run), '--out', str(root / 'report')]) == 0
    return root / 'report', float(series['t'][over[0]])


@pytest.fixture(scope='module')
def bag_without_truth(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Report directory of a bag like a real robot's: no ground-truth topics."""
    root = tmp_path_factory.mktemp('nogt')
    bag = write_series_bag(root / 'bag', synthetic_series(), ground_truth=False)
    assert report.main([str(bag), '--out', str(root / 'report')]) == 0
    return root / 'report'


def _verdict_tag(page: str) -> str:
    start = page.index('<section id="verdict"')
    return page[start:page.index('>', start) + 1]


# --------------------------------------------------------------------------------------
# Content.
def test_metric_info_describes_every_metric_with_a_unit() -> None:
    series = synthetic_series()
    keys = list(flatten_metrics(compute_metrics(series)))
    assert [m.key for m in METRIC_INFO] == keys
    for m in METRIC_INFO:
        assert m.unit and m.label and m.meaning, m.key
        assert set(m.needs) <= set(COLUMNS), m.key
    units = {m.key: m.unit for m in METRIC_INFO}
    assert units['x_max_abs_error_m'] == 'm' and units['alpha_settle_s'] == 's'
    assert units['velocity_rmse.psi_dot'] == 'rad/s' and units['torque_max_abs_Nm.c_left'] == 'N m'


def test_balanced_run_verdict_and_page(balanced: Path) -> None:
    metrics = json.loads((balanced / 'metrics.json').read_text())
    assert metrics['fell'] is False
    assert metrics['x_max_abs_error_m'] < SCENARIO_1_BOUNDS.x_error_m
    assert metrics['alpha_settle_s'] <= SCENARIO_1_BOUNDS.alpha_settle_s
    series = read_timeseries_csv(balanced / 'timeseries.csv')
    verdict = run_verdict(series, metrics)
    assert verdict.fell is False and verdict.fall_time_s is None and verdict.passed is True
    assert [c.passed for c in verdict.checks] == [True, True]
    assert verdict.checks[1].value == pytest.approx(metrics['alpha_settle_s'])

    page = (balanced / 'report.html').read_text()
    tag = _verdict_tag(page)
    assert 'class="pass"' in tag and 'data-fell="no"' in tag and 'data-passed="yes"' in tag
    verdict_html = page[page.index('<section id="verdict"'):page.index('</section>')]
    assert 'Balanced' in verdict_html and 'PASS' in verdict_html
    # The three errors, with units, in the verdict, in the order of the brief.
    shown = [f"{metrics['x_max_abs_error_m']:.3g} m",
             f"{metrics['psi_ref_max_abs_error_rad']:.3g} rad",
             f"{metrics['alpha_final_abs_error_rad']:.3g} rad"]
    positions = [verdict_html.index(f'<div class="value">{v}</div>') for v in shown]
    assert positions == sorted(positions)
    assert 'max |x - x_r| after 5 s [m]' in verdict_html
    assert 'final |alpha-hat - alpha| [rad]' in verdict_html
    assert page.index('id="verdict"') < page.index('id="plots"') < page.index('id="scenario"')
    assert (balanced / 'robot.gif').read_bytes()[:6] == b'GIF89a'
    assert 'src="data:image/gif;base64,' in page
    assert len(list((balanced / 'figures').glob('*.png'))) == 10  # the PNGs stay


def test_balanced_run_scenario_and_metric_tables(balanced: Path) -> None:
    page = (balanced / 'report.html').read_text()
    table = page[page.index('<table id="scenario">'):]
    table = table[:table.index('</table>')]
    for text in ('paper_scenario_1', '<td>control law</td><td>robust</td>',
                 '<td>plant model</td><td>physical</td>', '200 Hz (period 5 ms)',
                 '<td>100 N m</td>', 'from t = 20 s ramp to 0.1 rad over 1 s',
                 'd1 (x) = -0.3 sin(9.425 t) m/s^2', 'd2 (psi) = -0.02 sin(6.283 t + 3.142) '
                 'rad/s^2', '<td>measurement noise on [x, psi, delta]</td><td>none</td>',
                 '<td>theta</td><td>10 1/s</td>', 'from t = 5 s move +4 m',
                 f'<td>duration</td><td>{BALANCED_S:g} s</td>'):
        assert text in table, text
    assert "{'name'" not in page  # no Python dict repr anywhere
    metrics = page[page.index('<table id="metrics">'):]
    metrics = metrics[:metrics.index('</table>')]
    for m in METRIC_INFO:
        row = metrics[metrics.index(f'<tr data-key="{m.key}">'):]
        row = row[:row.index('</tr>')]
        assert f'<td>{m.unit}</td>' in row, m.key


def test_fallen_run_verdict_and_page(fallen: tuple[Path, float]) -> None:
    out, fall_t = fallen
    metrics = json.loads((out / 'metrics.json').read_text())
    series = read_timeseries_csv(out / 'timeseries.csv')
    verdict = run_verdict(series, metrics)
    assert metrics['fell'] is True and verdict.fell is True and verdict.passed is False
    assert verdict.fall_time_s == fall_t
    assert verdict.summary().startswith(f'FELL at t = {fall_t:.3f} s;')
    page = (out / 'report.html').read_text()
    tag = _verdict_tag(page)
    assert 'class="fail"' in tag and 'data-fell="yes"' in tag and 'data-passed="no"' in tag
    assert f'Fell at t = {fall_t:.3f} s' in page
    assert '<td>control law</td><td>paper</td>' in page  # the override in metrics.json


def test_verdict_rules_on_synthetic_series() -> None:
    series = synthetic_series(12.0)
    verdict = run_verdict(series, compute_metrics(series))
    assert verdict.fell is False and verdict.passed is True

    far = dict(series, x=series['x_r'] + 0.06 * np.sin(series['t']))
    v = run_verdict(far, compute_metrics(far))
    assert v.checks[0].passed is False and v.passed is False  # x bound, balanced

    stuck = dict(series, alpha_hat=np.zeros_like(series['t']))
    v = run_verdict(stuck, compute_metrics(stuck))
    assert v.checks[1].passed is False and v.checks[1].measured == 'never settled'

    flat = dict(series, alpha=np.full_like(series['t'], 0.1),
                alpha_hat=np.full_like(series['t'], 0.1 + 0.004))
    v = run_verdict(flat, compute_metrics(flat))
    assert 'no slope change' in v.checks[1].text and v.checks[1].passed is True
    flat['alpha_hat'] = flat['alpha_hat'] + 0.002
    assert run_verdict(flat, compute_metrics(flat)).checks[1].passed is False

    down = dict(series, psi=np.where(series['t'] >= 7.5, 1.2, series['psi']))
    v = run_verdict(down, compute_metrics(down))
    assert v.fell is True and v.fall_time_s == series['t'][series['t'] >= 7.5][0]

    no_truth = {k: v for k, v in series.items() if k not in ('x', 'psi', 'alpha')}
    v = run_verdict(no_truth, compute_metrics(no_truth))
    assert v.pitch_column == 'y_psi' and v.fell is False  # decided on the measured pitch
    assert [c.passed for c in v.checks] == [None, None] and v.passed is None


def test_bag_without_ground_truth_says_what_is_left_out(bag_without_truth: Path) -> None:
    page = (bag_without_truth / 'report.html').read_text()
    tag = _verdict_tag(page)
    assert 'data-fell="no"' in tag and 'data-passed="unknown"' in tag
    assert '(from the measured pitch)' in page
    assert 'not checked' in page and 'needs ground truth (ground_truth/state)' in page
    assert 'Scenario settings not shown: the input does not record its scenario' in page
    assert 'measured y_x, y_psi (no ground truth)' in page  # the animation's stand-ins
    assert 'slope estimation error alpha-hat - alpha (no data for alpha / alpha_hat)' in page


def test_scenario_table_of_scenario_2_and_overrides() -> None:
    rows = {(g, k): v for g, k, v in scenario_rows(load_scenario('paper_scenario_2'))}
    assert rows[('noise', 'measurement noise on [x, psi, delta]')].startswith(
        'white, power 1e-09')
    assert 'from t = 45 s move +1 rad' in rows[('reference', 'delta_r')]
    assert rows[('observer', 'start_at_measurement')] == 'no'
    scenario, how = resolve_scenario(
        {'name': 'paper_scenario_1', 'law': 'lqr', 'plant_model': 'paper',
         'control_model': 'paper', 'control_rate': 1000.0, 'duration': 3.0}, None)
    assert scenario is not None and 'overrides recorded in metrics.json' in how
    assert (scenario.controller.law, scenario.plant_model, scenario.control_rate,
            scenario.duration) == ('lqr', 'paper', 1000.0, 3.0)
    rows = {(g, k): v for g, k, v in scenario_rows(scenario)}
    assert 'observer (7) settings are not used' in rows[('observer', 'observer')]
    missing, why = resolve_scenario({'name': 'no_such_scenario'}, None)
    assert missing is None and 'unknown scenario' in why and '--scenario' in why


def test_scenario_table_of_the_mpc_baseline() -> None:
    """mpc: its horizon instead of the sliding-mode gains, and the baseline's observer."""
    scenario = load_scenario('paper_scenario_1', {'control.mpc_horizon': 30}).with_overrides(
        law='mpc')
    rows = {(g, k): v for g, k, v in scenario_rows(scenario)}
    assert rows[('law', 'MPC horizon')] == '30 samples'
    assert ('law', 'k, epsilon, beta, lambda') not in rows
    assert 'observer (7) settings are not used' in rows[('observer', 'observer')]


def test_envelope_keeps_every_peak() -> None:
    t = np.linspace(0.0, 10.0, 100_001)
    y = np.sin(7 * t)
    y[31_337] = 5.0
    y[77_001] = -4.0
    y[50_000:50_100] = np.nan
    te, ye = envelope(t, y, 1000)
    assert len(te) <= 1000 and np.all(np.diff(te) >= 0)
    assert np.nanmax(ye) == 5.0 and np.nanmin(ye) == -4.0
    assert te[np.nanargmax(ye)] == t[31_337]


def test_report_cli_prints_the_verdict(tmp_path: Path) -> None:
    bag = write_series_bag(tmp_path / 'bag', synthetic_series(3.0))
    cmd = [str(Path(sys.executable).parent / 'twsbr-report'), str(bag), '--out',
           str(tmp_path / 'out')]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith('twsbr-report: balanced; max |x - x_r| after 5 s n/a')  # 3 s run
    assert last.endswith('scenario-1 bounds: NOT FULLY CHECKED')


# --------------------------------------------------------------------------------------
# In a real browser.
#: What the browser test reads from the page once plotly has drawn.
PAGE_PROBES = {
    'verdict': 'document.getElementById("verdict").innerText',
    'verdict_rect': 'JSON.stringify(document.getElementById("verdict").getBoundingClientRect())',
    'plots_top': 'document.getElementById("plots").getBoundingClientRect().top',
    'traces': 'document.getElementById("plots").data.length',
    'drawn_lines': 'Array.from(document.querySelectorAll("#plots .scatterlayer .trace '
                   'path.js-line")).filter(p => (p.getAttribute("d") || "").length > 50).length',
    'subplots': 'document.querySelectorAll("#plots .cartesianlayer .subplot").length',
    'gif': '(function () { var i = document.querySelector("#animation img"); '
           'return i ? [i.complete, i.naturalWidth, i.naturalHeight, '
           'i.getBoundingClientRect().top] : null; })()',
    # After a drag across the top panel from 30 % to 50 % of its width: every panel zoomed
    # alike (shared time axis). [top panel's range, third panel's range].
    'zoomed': '[document.getElementById("plots")._fullLayout.xaxis.range, '
              'document.getElementById("plots")._fullLayout.xaxis3.range]',
}


def _chromium() -> str:
    path = browser.find_chromium()
    if path is None:
        if os.environ.get('CI') == 'true':
            pytest.fail('chromium not found in CI (.ci/run installs the Debian package)')
        pytest.skip('chromium not found (apt-get install -y chromium; CI installs it)')
    return path


def _open(report_dir: Path) -> browser.PageResult:
    """The report's page seen by Chromium; values read after a drag-zoom of the top panel."""
    return browser.inspect_page(report_dir / 'report.html', ready=browser.REPORT_READY,
                                values=PAGE_PROBES, screenshot=True,
                                drag=('#plots .nsewdrag', 0.3, 0.5), executable=_chromium())


def _assert_rendered(result: browser.PageResult, verdict_word: str, span_s: float) -> None:
    """No errors, offline, verdict and plots and animation on the first screen, zoomable."""
    assert result.errors == [], result.errors
    assert result.external_requests == [], result.external_requests  # works offline
    v = result.values
    assert verdict_word in v['verdict'] and '[m]' in v['verdict'] and '[rad]' in v['verdict']
    rect = json.loads(v['verdict_rect'])
    assert rect['height'] > 50 and rect['bottom'] <= 800  # all of it on the first screen
    assert v['plots_top'] < 800
    assert v['traces'] >= 8 and v['drawn_lines'] >= v['traces'] - 6  # bound lines are short
    assert v['subplots'] >= 4
    complete, width, height, top = v['gif']
    assert complete and (width, height) == (360, 300) and top < 800
    top_range, third_range = v['zoomed']
    assert 0.1 * span_s < top_range[1] - top_range[0] < 0.3 * span_s  # the drag zoomed in
    assert third_range == pytest.approx(top_range)
    shot = Image.open(io.BytesIO(result.screenshot)).convert('RGB')
    assert shot.size == (1280, 800)
    colours = shot.getcolors(maxcolors=1 << 20)
    assert colours is not None and len(colours) > 100  # text, lines, the robot: not blank
    most = max(colours)[0]
    assert most < 0.9 * 1280 * 800  # no single colour fills the screen


def test_balanced_report_in_chromium(balanced: Path) -> None:
    result = _open(balanced)
    _assert_rendered(result, 'Balanced', BALANCED_S)
    assert 'PASS' in result.values['verdict']
    shot = Image.open(io.BytesIO(result.screenshot)).convert('RGB')
    rect = json.loads(result.values['verdict_rect'])
    inside = shot.getpixel((int(rect['left']) + 8, int(rect['top']) + 8))
    assert inside == (232, 245, 234)  # the verdict box is drawn, in its pass colour


def test_fallen_report_in_chromium(fallen: tuple[Path, float]) -> None:
    out, fall_t = fallen
    result = _open(out)
    _assert_rendered(result, f'Fell at t = {fall_t:.3f} s', fall_t)
    assert 'FAIL' in result.values['verdict']


def test_bag_report_without_ground_truth_in_chromium(bag_without_truth: Path) -> None:
    result = _open(bag_without_truth)
    _assert_rendered(result, 'Balanced', 8.0)  # synthetic_series()
    assert 'NOT FULLY CHECKED' in result.values['verdict']
