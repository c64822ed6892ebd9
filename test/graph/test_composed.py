"""The four nodes composed in one process (``twsbr-launch --composed``, ``twsbr-container``).

Lockstep composed equals the four processes and the offline run bit for bit; the recorders
lose nothing; a composed real-time run balances, and serves a subscriber in another process;
the container's command line.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.context import Context
from rclpy.node import Node
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState

from twsbr_bringup.container import GRAPH, component_names, container_command
from twsbr_common.executors import make_executor
from twsbr_common.qos import DATA_QOS
from twsbr_common.runtime import stamp_ns
from twsbr_core.loop import COLUMNS
from twsbr_core.params import ConfigError
from twsbr_core.scenario import load_scenario
from twsbr_offline.io import read_timeseries_csv
from twsbr_offline.simulation import simulate

DURATION_S = 6.0
REALTIME_SCENARIO = Path(__file__).resolve().parents[2] / 'bench' / 'realtime_upright.yaml'


def _launch(env: dict[str, str], out: Path, *flags: str, timeout: float = 90) -> dict:
    cmd = [sys.executable, '-m', 'twsbr_bringup.launch', '--no-figures', '--timeout', '60',
           '--out', str(out), *flags]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return json.loads((out / 'metrics.json').read_text())


def _lockstep(env: dict[str, str], out: Path, *flags: str) -> dict[str, np.ndarray]:
    _launch(env, out, '--scenario', 'paper_scenario_1', '--mode', 'lockstep',
            '--duration', str(DURATION_S), *flags)
    return read_timeseries_csv(out / 'timeseries.csv')


def _assert_identical(a: dict[str, np.ndarray], b: dict[str, np.ndarray], what: str) -> None:
    for name in COLUMNS:
        np.testing.assert_array_equal(a[name], b[name], err_msg=f'{what}: {name}')


@pytest.mark.ros
def test_composed_lockstep_equals_four_processes_and_offline_bit_for_bit(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    composed = _lockstep(ros_env, tmp_path / 'composed', '--composed')
    processes = _lockstep(ros_env, tmp_path / 'processes')
    run = simulate(load_scenario('paper_scenario_1').with_overrides(duration=DURATION_S))
    offline = {name: run.column(name) for name in COLUMNS}
    assert len(composed['t']) == len(offline['t']) == int(DURATION_S * 200) + 1
    _assert_identical(composed, offline, 'composed vs offline')
    _assert_identical(composed, processes, 'composed vs four processes')


@pytest.mark.ros
def test_composed_recorders_lose_nothing(ros_env: dict[str, str], tmp_path: Path) -> None:
    """The in-process monitor has every topic of every sample; the bag every sample too."""
    out = tmp_path / 'rec'
    metrics = _launch(ros_env, out, '--composed', '--record', '--scenario', 'paper_scenario_1',
                      '--mode', 'lockstep', '--duration', str(DURATION_S))
    samples = int(DURATION_S * 200) + 1
    assert metrics['samples'] == samples
    series = read_timeseries_csv(out / 'timeseries.csv')
    np.testing.assert_array_equal(np.round(series['t'] * 200), np.arange(samples))
    filled = [c for c in COLUMNS if c != 's_2']  # the law has two sliding variables
    assert not any(np.isnan(series[c]).any() for c in filled)
    with Reader(out / 'bag') as reader:
        stamps: dict[str, set[bytes]] = {}
        for connection, _t, raw in reader.messages():
            stamps.setdefault(connection.topic, set()).add(raw[4:12])  # header.stamp
    for topic in ('/measured_positions', '/ground_truth/state', '/estimated_state',
                  '/estimated_slope', '/reference', '/control_effort', '/sliding_variables'):
        assert len(stamps.get(topic, ())) == samples, topic


@pytest.mark.ros
def test_composed_realtime_run_balances(ros_env: dict[str, str], tmp_path: Path) -> None:
    """1 kHz on wall time, the four nodes in one process: upright the whole run."""
    metrics = _launch(ros_env, tmp_path / 'rt', '--composed', '--scenario',
                      str(REALTIME_SCENARIO), '--mode', 'realtime', '--rate', '1000',
                      '--duration', '5')
    assert metrics['fell'] is False
    assert metrics['samples'] >= 0.9 * 5 * 1000  # the timer may skip a few periods


def test_container_command_targets_each_value_at_the_nodes_declaring_it() -> None:
    cmd = container_command(GRAPH, {'mode': 'lockstep', 'rate': 100.0, 'duration': 2.0})
    args = cmd[cmd.index('--ros-args') + 1:]
    assert cmd[cmd.index('--ros-args') - 4:cmd.index('--ros-args')] == list(GRAPH)
    rules = set(args[1::2])
    assert {'use_sim_time:=true', 'twsbr_sim:rate:=100.0', 'twsbr_observer:rate:=100.0',
            'twsbr_sim:duration:=2.0', 'twsbr_sim:mode:=lockstep'} <= rules
    assert not any(r.startswith(('twsbr_reference:rate', 'twsbr_controller:rate')) for r in rules)
    with pytest.raises(ConfigError, match='bogus'):
        container_command(['observer'], {'bogus': 1.0})


def test_component_names_refuse_unknown_and_repeated_names() -> None:
    assert component_names(['controller', 'sim']) == ['sim', 'controller']
    for words, message in ((['sim', 'planner'], "unknown node 'planner'"), ([], 'at least one'),
                           (['sim', 'sim'], 'twice')):
        with pytest.raises(ConfigError, match=message):
            component_names(words)


@pytest.mark.ros
def test_container_runs_the_graph_and_exits_with_the_simulator(
    ros_env: dict[str, str]
) -> None:
    cmd = container_command(GRAPH, {'scenario': 'paper_scenario_1', 'mode': 'lockstep',
                                    'duration': 1.0, 'exit_at_end': True,
                                    'wait_for_monitor': False})
    proc = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert 'end of scenario: 201 samples' in proc.stderr


@pytest.mark.ros
def test_a_subscriber_in_another_process_gets_every_command_of_a_realtime_container(
    ros_env: dict[str, str], context: Context
) -> None:
    """Real time: the simulator destroys its start-up subscription to control_effort, and a
    subscriber in this process then gets control_effort through the middleware (not handed
    over only to the observer in the container)."""
    probe = Node('composed_probe', context=context)
    stamps: dict[str, set[int]] = {'measured': set(), 'effort': set()}
    probe.create_subscription(JointState, 'measured_positions', lambda m: stamps['measured'].add(
        stamp_ns(m.header.stamp)), DATA_QOS)
    probe.create_subscription(JointState, 'control_effort', lambda m: stamps['effort'].add(
        stamp_ns(m.header.stamp)), DATA_QOS)
    executor = make_executor(context)
    executor.add_node(probe)
    cmd = container_command(GRAPH, {'scenario': str(REALTIME_SCENARIO), 'mode': 'realtime',
                                    'rate': 200.0, 'duration': 4.0, 'exit_at_end': True,
                                    'wait_for_monitor': False})
    proc = subprocess.Popen(cmd, env=ros_env, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(20):  # what is still on its way
            executor.spin_once(timeout_sec=0.05)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, stderr = proc.communicate(timeout=30)
        executor.shutdown(timeout_sec=1.0)
        probe.destroy_node()
    assert proc.returncode == 0, stderr[-3000:]
    # The simulator does not wait for the probe, which may be matched only a second or so in:
    # from the first command it sees on, every measurement it sees has its command too.
    measured, effort = stamps['measured'], stamps['effort']
    first = min(effort, default=None)
    assert first is not None, f'no control_effort here, {len(measured)} measurements'
    after = sorted(ns for ns in measured if ns >= first)
    missing = [ns for ns in after if ns not in effort]
    assert missing[:-1] == [], f'{len(missing)} of {len(after)} without control_effort here'
    assert len(after) >= 200, stderr[-3000:]  # at least 1 s of the 4 s


@pytest.mark.ros
def test_container_bad_input_is_one_line_and_exit_2(ros_env: dict[str, str]) -> None:
    run = [sys.executable, '-m', 'twsbr_bringup.container']
    proc = subprocess.run([*run, 'sim', 'planner'], env=ros_env, capture_output=True,
                          text=True, timeout=30)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "twsbr-container: error: unknown node 'planner'; choose from "
        "['sim', 'observer', 'reference', 'controller']"]
    # A parameter only the simulator declares, given to every node: refused by the others.
    proc = subprocess.run([*run, 'sim', 'reference', '--ros-args', '-p', 'duration:=1.0'],
                          env=ros_env, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2
    assert "unknown parameter for twsbr_reference: 'duration'" in proc.stderr
    assert 'Traceback' not in proc.stderr
