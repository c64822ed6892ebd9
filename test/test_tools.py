"""twsbr_tools: twsbr-record (rosbag2 MCAP / sqlite3), twsbr-echo, and a recorded run's report.

The recorder tests publish from this process (an rclpy context in the test's own domain) on
twsbr topics at 1 kHz into a ``twsbr-record`` subprocess, then read the bag back twice,
independently: with rosbags and with mcap + mcap-ros2-support. twsbr-report's own tests (bags
written directly from a synthetic series, no DDS) are in test/twsbr_tools/test_report.py.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from twsbr_common import topics
from twsbr_common.runtime import CLOCK_QOS, DATA_QOS
from twsbr_core.loop import COLUMNS
from twsbr_core.timebase import NS_PER_S
from twsbr_offline.io import read_timeseries_csv
from twsbr_offline.metrics import flatten_metrics
from twsbr_tools import fields, msgtypes, report

#: Discovery + start-up budget of a subprocess (see test_infra.PUBSUB_TIMEOUT_S).
START_TIMEOUT_S = 20.0
JOINT_STATE = 'sensor_msgs/msg/JointState'
ACK_TIMEOUT = Duration(seconds=10)
#: A reliable, volatile writer counts a reader as matched before that reader has matched the
#: writer; what is published in between never reaches it (measured: the first ~12 ms at
#: 1 kHz). So publishing starts this long after the match (the simulator's barrier has a
#: grace period for the same reason).
MATCH_GRACE_S = 1.0


# --------------------------------------------------------------------------------------
# Helpers.
def _stamp(msg: Any, ns: int) -> None:
    msg.sec, msg.nanosec = divmod(ns, NS_PER_S)


class Graph:
    """An rclpy context in the test's domain (``ros_env``), with publishers on it."""

    def __init__(self, env: dict[str, str], pubs: dict[str, type] | None = None) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(env['ROS_DOMAIN_ID']))
        self.node = Node('tools_test', context=self.context)
        self.pubs = {
            topic: self.node.create_publisher(
                cls, topic, CLOCK_QOS if topic == topics.CLOCK else DATA_QOS
            )
            for topic, cls in (pubs or {}).items()
        }

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out waiting for {what}')
            time.sleep(0.05)

    def wait_subscribed(self, timeout: float = START_TIMEOUT_S) -> None:
        """Until every publisher has matched a subscriber, plus :data:`MATCH_GRACE_S`."""
        self.wait_for(lambda: all(p.get_subscription_count() >= 1 for p in self.pubs.values()),
                      timeout, 'the subscriber to match')
        time.sleep(MATCH_GRACE_S)

    def close(self) -> None:
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def graph_factory(ros_env: dict[str, str]) -> Iterator[Callable[..., Graph]]:
    made: list[Graph] = []

    def make(pubs: dict[str, type] | None = None) -> Graph:
        made.append(Graph(ros_env, pubs))
        return made[-1]

    yield make
    for g in made:
        g.close()


def message_for(topic: str, k: int) -> Any:
    """Message number ``k`` on ``topic``: stamp k ms, values that encode k."""
    ns = k * 1_000_000
    if topic == topics.CLOCK:
        msg = Clock()
        _stamp(msg.clock, ns)
        return msg
    if topic == topics.WHEEL_EFFORT_COMMANDS:
        return Float64MultiArray(data=[float(k), -float(k)])
    msg = JointState()
    _stamp(msg.header.stamp, ns)
    msg.name = ['x', 'psi', 'delta']
    msg.position = [float(k), 0.5 * k, -1.0]
    msg.velocity = [0.25 * k, 0.0, 1.0]
    msg.effort = []  # empty last float64[]: the Fast CDR padding case
    return msg


def publish(graph: Graph, n: int, rate_hz: float = 1000.0, start: int = 0,
            stop: threading.Event | None = None) -> int:
    """Publish messages start.. on every publisher at ``rate_hz``; returns how many per topic."""
    t0 = time.perf_counter()
    k = start
    while (stop is None and k < start + n) or (stop is not None and not stop.is_set()):
        for topic, pub in graph.pubs.items():
            pub.publish(message_for(topic, k))
        k += 1
        target = t0 + (k - start) / rate_hz
        while time.perf_counter() < target:
            pass
    return k - start


def start_recorder(env: dict[str, str], *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, '-m', 'twsbr_tools.record', *args],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def stop_recorder(proc: subprocess.Popen[str], sig: int = signal.SIGINT) -> tuple[int, str]:
    proc.send_signal(sig)
    try:
        _out, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        _out, err = proc.communicate()
        raise AssertionError(f'recorder did not stop on signal {sig}: {err[-2000:]}') from None
    return proc.returncode, err


def rosbags_counts(bag: Path) -> tuple[dict[str, int], dict[str, list[bytes]], Any]:
    """Per-topic message counts and raw messages read with rosbags (and its connections)."""
    counts: dict[str, int] = {}
    raw: dict[str, list[bytes]] = {}
    with Reader(bag) as reader:
        for conn, _ts, data in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            raw.setdefault(conn.topic, []).append(bytes(data))
        conns = list(reader.connections)
    return counts, raw, conns


def mcap_decoded(mcap_file: Path) -> dict[str, list[Any]]:
    """Per-topic decoded messages read with mcap + mcap-ros2-support (schemas from the file)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[Any]] = {}
    with mcap_file.open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append(decoded)
    return out


def summary_written(stderr: str) -> dict[str, int]:
    """topic -> written, parsed from the recorder's exit summary (topic type received
    written lost)."""
    out = {}
    for line in stderr.splitlines():
        parts = line.split()
        if len(parts) >= 4 and parts[0].startswith('/') and parts[3].isdigit():
            out[parts[0]] = int(parts[3])
    return out


# --------------------------------------------------------------------------------------
# twsbr-record.
@pytest.mark.ros
def test_record_mcap_counts_hashes_and_two_readers(ros_env, graph_factory, tmp_path) -> None:
    n = 1000
    rec_topics = {topics.MEASURED_POSITIONS: JointState, topics.GROUND_TRUTH_STATE: JointState,
                  topics.WHEEL_EFFORT_COMMANDS: Float64MultiArray, topics.CLOCK: Clock}
    bag = tmp_path / 'bag'
    assert (Path(sys.executable).parent / 'twsbr-record').exists()
    proc = start_recorder(ros_env, '-o', str(bag))  # default: the twsbr topics, MCAP
    graph = graph_factory(rec_topics)
    try:
        graph.wait_subscribed()
        t0 = time.perf_counter()
        assert publish(graph, n) == n
        rate = n / (time.perf_counter() - t0)
        for pub in graph.pubs.values():
            assert pub.wait_for_all_acked(ACK_TIMEOUT)
    finally:
        code, err = stop_recorder(proc)
    assert rate > 800, f'publisher too slow for a 1 kHz test: {rate:.0f} Hz'
    assert code == 0, err[-3000:]
    names = {'/' + t.lstrip('/') for t in rec_topics}
    written = {t: c for t, c in summary_written(err).items() if c}
    assert written == dict.fromkeys(names, n), err

    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['message_count'] == n * len(names)
    for entry in meta['topics_with_message_count']:
        tm = entry['topic_metadata']
        assert entry['message_count'] == n
        assert tm['type_description_hash'] == msgtypes.installed_type_hash(tm['type'])
        assert tm['offered_qos_profiles'][0]['reliability'] == 'reliable'

    counts, raw, conns = rosbags_counts(bag)
    assert counts == dict.fromkeys(names, n)
    types = {c.topic: c.msgtype for c in conns}
    assert types['/measured_positions'] == JOINT_STATE
    assert types['/clock'] == 'rosgraph_msgs/msg/Clock'
    assert types['/wheel_effort_commands'] == 'std_msgs/msg/Float64MultiArray'
    for c in conns:
        # What Jazzy writes: the hash rosidl generated, = what rosbags computes.
        assert c.digest == msgtypes.installed_type_hash(c.msgtype)
        assert c.digest == msgtypes.typestore().hash_rihs01(c.msgtype)
    first = deserialize_message(raw['/measured_positions'][0], JointState)
    assert list(first.position) == [0.0, 0.0, -1.0] and list(first.effort) == []
    last = deserialize_message(raw['/ground_truth/state'][-1], JointState)
    assert last.header.stamp.sec == 0 and last.header.stamp.nanosec == (n - 1) * 1_000_000

    decoded = mcap_decoded(bag / 'bag.mcap')  # decoded from the schemas in the file alone
    assert {t: len(m) for t, m in decoded.items()} == dict.fromkeys(names, n)
    ks = [round(m.position[0]) for m in decoded['/measured_positions']]
    assert ks == list(range(n))
    assert list(decoded['/wheel_effort_commands'][7].data) == [7.0, -7.0]
    assert decoded['/clock'][-1].clock.nanosec == (n - 1) * 1_000_000


@pytest.mark.ros
def test_record_sigterm_mid_run_leaves_readable_bag(ros_env, graph_factory, tmp_path) -> None:
    bag = tmp_path / 'bag'
    proc = start_recorder(ros_env, '-o', str(bag), '--topics', topics.MEASURED_POSITIONS,
                          topics.ESTIMATED_STATE)
    graph = graph_factory({topics.MEASURED_POSITIONS: JointState,
                           topics.ESTIMATED_STATE: JointState})
    stop = threading.Event()
    sent: list[int] = []
    try:
        graph.wait_subscribed()
        publisher = threading.Thread(target=lambda: sent.append(publish(graph, 0, stop=stop)))
        publisher.start()
        time.sleep(0.8)
        code, err = stop_recorder(proc, signal.SIGTERM)  # while messages are still flowing
    finally:
        stop.set()
        if 'publisher' in locals():
            publisher.join()
    assert code == 0, err[-3000:]
    written = {t: c for t, c in summary_written(err).items() if c}
    counts, raw, _conns = rosbags_counts(bag)
    assert counts == written and min(counts.values()) > 300
    decoded = mcap_decoded(bag / 'bag.mcap')
    assert {t: len(m) for t, m in decoded.items()} == counts
    for topic in counts:
        ks = [round(m.position[0]) for m in decoded[topic]]
        assert ks == list(range(ks[0], ks[0] + len(ks))), f'{topic}: a gap (lost messages)'
    assert sent and sent[0] >= max(counts.values())


@pytest.mark.ros
def test_record_all_topics_sqlite3_storage(ros_env, graph_factory, tmp_path) -> None:
    bag = tmp_path / 'bag'
    proc = start_recorder(ros_env, '-o', str(bag), '--storage', 'sqlite3', '--all',
                          '--scan-period', '0.2')
    graph = graph_factory({topics.CONTROL_EFFORT: JointState})
    try:
        graph.wait_subscribed()
        publish(graph, 200)
        assert graph.pubs[topics.CONTROL_EFFORT].wait_for_all_acked(ACK_TIMEOUT)
    finally:
        code, err = stop_recorder(proc)
    assert code == 0, err[-3000:]
    assert (bag / 'bag.db3').is_file()
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'sqlite3' and meta['version'] == 9
    counts, raw, conns = rosbags_counts(bag)
    assert counts.pop('/control_effort') == 200
    assert set(counts) <= {'/rosout', '/parameter_events'}  # --all: whatever else had data
    for c in conns:
        assert c.digest == msgtypes.installed_type_hash(c.msgtype)
    assert deserialize_message(raw['/control_effort'][199], JointState).position[0] == 199.0


def test_type_outside_rosbags_store_gets_definition_and_hash() -> None:
    # nav_msgs/msg/Goals is installed but not in rosbags' Jazzy store: built from the .msg.
    assert 'nav_msgs/msg/Goals' not in msgtypes.typestore().fielddefs
    msgdef, rihs01 = msgtypes.message_definition('nav_msgs/msg/Goals')
    assert rihs01 == msgtypes.installed_type_hash('nav_msgs/msg/Goals')
    assert 'MSG: geometry_msgs/PoseStamped' in msgdef


def test_record_refuses_existing_output(tmp_path) -> None:
    from twsbr_tools import record

    assert record.main(['-o', str(tmp_path)]) == record.EXIT_USAGE


# --------------------------------------------------------------------------------------
# twsbr-echo.
@pytest.mark.ros
def test_echo_once_yaml_and_csv(ros_env, graph_factory) -> None:
    graph = graph_factory({topics.MEASURED_POSITIONS: JointState})
    stop = threading.Event()
    publisher = threading.Thread(target=publish, args=(graph, 0, 100.0), kwargs={'stop': stop})
    publisher.start()
    try:
        cmd = [sys.executable, '-m', 'twsbr_tools.echo', 'measured_positions', '--once',
               '--timeout', str(START_TIMEOUT_S)]
        proc = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=40)
        assert proc.returncode == 0, proc.stderr
        doc = yaml.safe_load(proc.stdout.split('\n---')[0])
        assert doc['name'] == ['x', 'psi', 'delta'] and doc['effort'] == []
        assert doc['position'][1] == 0.5 * doc['position'][0]
        assert proc.stdout.rstrip().endswith('---')

        cmd = [sys.executable, '-m', 'twsbr_tools.echo', '/measured_positions', '--once',
               '--type', JOINT_STATE, '--csv', 'header.stamp.nanosec,position[1],velocity',
               '--csv-header', '--timeout', str(START_TIMEOUT_S)]
        proc = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=40)
        assert proc.returncode == 0, proc.stderr
        header, line = proc.stdout.strip().splitlines()
        assert header == 'header.stamp.nanosec,position[1],velocity[0],velocity[1],velocity[2]'
        nanosec, pos1, v0, v1, v2 = line.split(',')
        k = int(nanosec) // 1_000_000
        assert float(pos1) == 0.5 * k and float(v0) == 0.25 * k and (v1, v2) == ('0.0', '1.0')
    finally:
        stop.set()
        publisher.join()


def test_field_paths() -> None:
    msg = message_for(topics.ESTIMATED_STATE, 3)
    sel = fields.parse_fields('header.stamp.nanosec, position[-1],effort[0],name')
    assert fields.csv_line(msg, sel) == '3000000,-1.0,,x,psi,delta'
    assert fields.csv_header(msg, sel) == 'header.stamp.nanosec,position[-1],effort[0],' \
        'name[0],name[1],name[2]'
    with pytest.raises(fields.FieldError, match="no field 'bogus'"):
        fields.csv_line(msg, fields.parse_fields('header.bogus'))
    with pytest.raises(fields.FieldError, match='bad field path'):
        fields.parse_fields('position[x]')
    assert yaml.safe_load(fields.to_yaml(msg))['header']['stamp'] == {'sec': 0,
                                                                     'nanosec': 3000000}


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
    from twsbr_core.scenario import load_scenario
    from twsbr_offline.metrics import result_metrics
    from twsbr_offline.simulation import simulate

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
