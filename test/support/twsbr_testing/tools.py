"""Helpers of the twsbr_tools tests: a publishing rclpy context, the recorder as a process,
two independent bag readers (rosbags; mcap + mcap-ros2-support) and synthetic series bags.

The recorder tests publish from the test process (an rclpy context in the test's own domain)
on twsbr topics at 1 kHz into a ``twsbr-record`` subprocess; the report tests write bags of a
synthetic series directly (rosbags writer, rclpy serialization), so they need no DDS.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from twsbr_common import topics
from twsbr_common.runtime import CLOCK_QOS, DATA_QOS
from twsbr_common.series import SERIES_TOPICS
from twsbr_core.loop import COLUMNS
from twsbr_core.timebase import NS_PER_S, time_from_ns
from twsbr_tools import msgtypes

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

    def __init__(self, env: dict[str, str], pubs: dict[str, type] | None = None,
                 qos: Any = None) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(env['ROS_DOMAIN_ID']))
        self.node = Node('tools_test', context=self.context)
        self.pubs = {
            topic: self.node.create_publisher(
                cls, topic, qos or (CLOCK_QOS if topic == topics.CLOCK else DATA_QOS)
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
            stop: threading.Event | None = None, progress: list[int] | None = None) -> int:
    """Publish messages start.. on every publisher at ``rate_hz``; returns how many per topic.

    ``progress[0]``, if given, is kept at the number published so far (per topic).
    """
    t0 = time.perf_counter()
    k = start
    while (stop is None and k < start + n) or (stop is not None and not stop.is_set()):
        for topic, pub in graph.pubs.items():
            pub.publish(message_for(topic, k))
        k += 1
        if progress is not None:
            progress[0] = k - start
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


def summary_columns(stderr: str) -> dict[str, tuple[int, int, int]]:
    """topic -> (received, lost, written), parsed from the recorder's exit summary."""
    out = {}
    for line in stderr.splitlines():
        parts = line.split()
        if len(parts) >= 5 and parts[0].startswith('/') and all(p.isdigit() for p in parts[2:5]):
            out[parts[0]] = (int(parts[2]), int(parts[3]), int(parts[4]))
    return out


def summary_written(stderr: str) -> dict[str, int]:
    """topic -> written, parsed from the recorder's exit summary."""
    return {topic: cols[2] for topic, cols in summary_columns(stderr).items()}


# Synthetic series and bags ------------------------------------------------------------
def synthetic_series(seconds: float = 8.0, rate_hz: float = 200.0) -> dict[str, np.ndarray]:
    """A smooth run with every column filled (s_2 NaN as with the coupled law)."""
    step = round(NS_PER_S / rate_hz)
    ns = np.arange(int(round(seconds * rate_hz)) + 1, dtype=np.int64) * step
    t = np.array([time_from_ns(int(v)) for v in ns])
    s: dict[str, np.ndarray] = {'t': t}
    for i, name in enumerate(COLUMNS[1:], start=1):
        s[name] = 0.01 * i * np.sin(0.3 * i * t) + 0.001 * i
    s['alpha'] = np.where(t >= 6.0, 0.1, 0.0)
    s['alpha_hat'] = s['alpha'] + 0.01 * np.exp(-4 * np.maximum(t - 6.0, 0)) * (t >= 6.0)
    s['x_r'] = 0.1 * t
    s['x'] = s['x_r'] + 0.02 * np.sin(t)
    s['s_2'] = np.full_like(t, np.nan)
    return s


def series_messages(series: dict[str, np.ndarray], k: int) -> dict[str, Any]:
    """The twsbr topic messages of row ``k`` (the inverse of the launcher's monitor)."""
    v = {name: float(series[name][k]) for name in COLUMNS}
    ns = round(v['t'] * NS_PER_S)

    def js(position: list[float], velocity: list[float] = (), effort: list[float] = ()) -> Any:
        msg = JointState(position=list(position), velocity=list(velocity), effort=list(effort))
        _stamp(msg.header.stamp, ns)
        return msg

    ref = JointTrajectory(points=[JointTrajectoryPoint(
        positions=[v['x_r'], v['psi_ref'], v['delta_r']],
        velocities=[v['x_r_dot'], 0.0, v['delta_r_dot']],
        accelerations=[v['x_r_ddot'], 0.0, v['delta_r_ddot']],
    )])
    _stamp(ref.header.stamp, ns)
    return {
        topics.GROUND_TRUTH_STATE: js([v['x'], v['psi'], v['delta']],
                                      [v['x_dot'], v['psi_dot'], v['delta_dot']]),
        topics.GROUND_TRUTH_SLOPE: js([v['alpha']]),
        topics.MEASURED_POSITIONS: js([v['y_x'], v['y_psi'], v['y_delta']]),
        topics.ESTIMATED_STATE: js([v['x_hat'], v['psi_hat'], v['delta_hat']],
                                   [v['x_dot_hat'], v['psi_dot_hat'], v['delta_dot_hat']]),
        topics.ESTIMATED_SLOPE: js([v['alpha_hat']], effort=[v['P']]),
        topics.REFERENCE: ref,
        topics.CONTROL_EFFORT: js([], effort=[v['c_psi'], v['c_delta'], v['c_left'],
                                              v['c_right']]),
        topics.SLIDING_VARIABLES: js([v['s_0'], v['s_1'], v['s_2']]),
    }


def write_series_bag(path: Path, series: dict[str, np.ndarray], *, ground_truth: bool = True,
                     storage: str = 'mcap') -> Path:
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    writer.open()
    conns = {}
    for rel, (type_name, _first, _extract) in SERIES_TOPICS.items():
        if not ground_truth and rel in (topics.GROUND_TRUTH_STATE, topics.GROUND_TRUTH_SLOPE):
            continue
        msgdef, rihs01 = msgtypes.message_definition(type_name)
        conns[rel] = writer.add_connection('/' + rel, type_name, msgdef=msgdef, rihs01=rihs01)
    for k in range(len(series['t'])):
        ts = round(series['t'][k] * NS_PER_S) + 1_700_000_000 * NS_PER_S
        for rel, msg in series_messages(series, k).items():
            if rel in conns:
                writer.write(conns[rel], ts, serialize_message(msg))
    writer.close()
    return path


def assert_metrics_equal(got: dict[str, Any], want: dict[str, Any]) -> None:
    keys = [k for k in want if k != 'wall_seconds']
    for key in keys:
        a, b = got[key], want[key]
        if isinstance(b, dict):
            assert a.keys() == b.keys(), key
            for sub in b:
                assert (a[sub] is None) == (b[sub] is None), (key, sub)
                if b[sub] is not None:
                    assert math.isclose(a[sub], b[sub], rel_tol=1e-12, abs_tol=1e-15), (key, sub)
        elif isinstance(b, float):
            assert a is not None and math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15), key
        else:
            assert a == b, key
