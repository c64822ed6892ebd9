"""``twsbr-foxglove`` beside a lockstep graph: a WebSocket client and an RViz-like subscriber
receive the robot's scene and the signals, one message per sample, with the graph's values."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from visualization_msgs.msg import Marker, MarkerArray

from twsbr_common.qos import DATA_QOS
from twsbr_core.loop import COLUMNS
from twsbr_core.scenario import load_scenario
from twsbr_foxglove import channels
from twsbr_foxglove.scene import ENTITY_IDS, MAX_WAIT_NS, pitch_of
from twsbr_offline.io import read_timeseries_csv
from twsbr_offline.simulation import simulate
from twsbr_testing.foxglove_ws_client import SUBPROTOCOL, FoxgloveClient, protobuf_class
from twsbr_testing.paths import README

DURATION_S = 8.0
#: Columns that must equal the offline run, as in test_graph.py.
PARITY_COLUMNS = [c for c in COLUMNS if c not in ('s_2',)]
SCENE_RATE_HZ = 50.0
#: Latest sample stamp [ns] by which the bridge, started before the graph, receives every
#: signal (its subscriptions matched with the new processes' publishers): half the run. The
#: lockstep graph runs at about 1000 samples per second and does not wait for a viewer, so this
#: is DDS discovery's wall time under the start-up load of five new processes (0.16 s of
#: samples in one CI run, 2.78 s in another).
JOIN_WITHIN_NS = round(DURATION_S / 2 * 1e9)
#: (channel, field, timeseries column) of the signals checked value by value.
SIGNAL_COLUMNS = [
    (channels.PITCH, 'value', 'psi'),
    (channels.PITCH_ESTIMATE, 'value', 'psi_hat'),
    (channels.X, 'value', 'x'),
    (channels.X_REFERENCE, 'value', 'x_r'),
    (channels.SLOPE, 'value', 'alpha'),
    (channels.SLOPE_ESTIMATE, 'value', 'alpha_hat'),
    (channels.TORQUES, 'C_L', 'c_left'),
    (channels.TORQUES, 'C_R', 'c_right'),
]


def start_bridge(env: dict[str, str], *args: str) -> tuple[subprocess.Popen[str], str]:
    """Start the bridge; return it and the ws:// URL from its ready line."""
    proc = subprocess.Popen(
        [sys.executable, '-m', 'twsbr_foxglove.bridge', *args], env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    assert proc.stderr is not None
    line = proc.stderr.readline()  # blocks until the node is up (or the process ends)
    if 'serving ws://' not in line:
        proc.kill()
        pytest.fail(f'bridge did not start: {line}{proc.stderr.read()}')
    return proc, line.split('serving ', 1)[1].split(' ', 1)[0]


def stop(proc: subprocess.Popen[str], signum: int = signal.SIGINT) -> tuple[int, str]:
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=15)
    return proc.returncode, err


class MarkerListener:
    """robot_markers subscriber in its own rclpy context (the test's domain)."""

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('marker_listener', context=self.context)
        self.arrays: list[MarkerArray] = []
        self.node.create_subscription(
            MarkerArray, channels.ROBOT_MARKERS, self.arrays.append, DATA_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for_publisher(self, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while self.node.count_publishers('/' + channels.ROBOT_MARKERS) < 1:
            assert time.monotonic() < deadline, 'robot_markers publisher not discovered'
            time.sleep(0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.mark.ros
def test_bridge_streams_scene_signals_and_markers(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    bridge, url = start_bridge(ros_env, '--port', '0', '--scene-rate', str(SCENE_RATE_HZ))
    client = listener = None
    try:
        client = FoxgloveClient(url)
        assert client.subprotocol == SUBPROTOCOL
        wanted = {channels.SCENE, channels.TRANSFORMS, *(s.topic for s in channels.SIGNALS)}
        client.wait_for_topics(wanted)
        listener = MarkerListener(int(ros_env['ROS_DOMAIN_ID']))
        listener.wait_for_publisher()

        out = tmp_path / 'run'
        launch = [
            sys.executable, '-m', 'twsbr_bringup.launch', '--scenario', 'paper_scenario_1',
            '--mode', 'lockstep', '--duration', str(DURATION_S), '--timeout', '60',
            '--no-figures', '--out', str(out),
        ]
        proc = subprocess.run(launch, env=ros_env, capture_output=True, text=True, timeout=90)
        assert proc.returncode == 0, proc.stderr[-4000:]
        time.sleep(1.0)  # the last messages in flight to the bridge and on to the client
        code, err = stop(bridge)
        assert code == 0, err
        assert 'Traceback' not in err, err
    finally:
        if bridge.poll() is None:
            bridge.kill()
        if client is not None:
            client.close()
        if listener is not None:
            listener.close()
    assert client.error is None, client.error

    series = read_timeseries_csv(out / 'timeseries.csv')
    metrics = json.loads((out / 'metrics.json').read_text())
    samples = metrics['samples']
    assert samples == int(DURATION_S * 200) + 1, (metrics, proc.stderr[-6000:])
    # The viewer does not change the run: the graph with it attached is the offline run.
    offline = simulate(load_scenario('paper_scenario_1').with_overrides(duration=DURATION_S))
    for name in PARITY_COLUMNS:
        a, b = offline.column(name), series[name]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        ok = ~np.isnan(a)
        assert np.max(np.abs(a[ok] - b[ok]), initial=0.0) <= 1e-6, (name, proc.stderr[-6000:])
    stamps = [round(t * 1e9) for t in series['t']]
    row_of = {ns: i for i, ns in enumerate(stamps)}

    # The bridge joins the graph when DDS has matched its subscriptions with the new
    # processes' publishers: the graph does not wait for a viewer, so on a loaded machine
    # seconds of samples can pass first (JOIN_WITHIN_NS). From then on: every signal
    # at the control rate, every sample stamp once (sample 0 may be repeated by the start-up
    # handshake), with the value the graph published.
    joined = max(min(t for t, _ in client.topics[s.topic].json()) for s, _, _ in SIGNAL_COLUMNS)
    assert joined <= JOIN_WITHIN_NS, joined
    since = [ns for ns in stamps if ns >= joined]
    counts = {}
    for signal_, field, column in SIGNAL_COLUMNS:
        received = client.topics[signal_.topic]
        assert received.channel['encoding'] == 'json'
        assert json.loads(received.channel['schema'])['properties'].keys() >= {field}
        messages = received.json()
        counts[signal_.topic] = sum(t >= joined for t, _ in messages)
        assert {t for t, _ in messages if t >= joined} == set(since), signal_.topic
        for log_time, msg in messages:
            assert msg['timestamp']['sec'] * 10**9 + msg['timestamp']['nsec'] == log_time
            want = series[column][row_of[log_time]]
            assert msg[field] == pytest.approx(want, rel=0, abs=1e-12), (signal_.topic, log_time)
    assert all(len(since) <= n <= len(since) + 20 for n in counts.values()), counts

    # The scene: once per 1/SCENE_RATE_HZ of sample time; its body drawn at the true pitch
    # of that sample and the ghost at the pitch estimate of the same sample.
    period_ns = round(1e9 / SCENE_RATE_HZ)
    first_in_period: dict[int, int] = {}
    for ns in stamps:
        first_in_period.setdefault(ns // period_ns, ns)
    scene_stamps = sorted(first_in_period.values())
    assert len(scene_stamps) == int(DURATION_S * SCENE_RATE_HZ) + 1

    def after_joining(log_times: list[int]) -> list[int]:  # the periods after the join's
        return [ns for ns in log_times if ns // period_ns > joined // period_ns]

    scene = client.topics[channels.SCENE]
    assert scene.channel['schemaName'] == 'foxglove.SceneUpdate'
    assert after_joining(scene.log_times()) == after_joining(scene_stamps)
    assert after_joining(client.topics[channels.TRANSFORMS].log_times()) == after_joining(
        scene_stamps)
    update_cls = protobuf_class(scene.channel)
    psi, psi_hat = series['psi'], series['psi_hat']
    for log_time, payload in scene.messages:
        update = update_cls.FromString(payload)
        entities = {e.id: e for e in update.entities}
        assert tuple(entities) == ENTITY_IDS
        row = row_of[log_time]
        o = entities['robot'].cubes[0].pose.orientation
        assert pitch_of((o.x, o.y, o.z, o.w)) == pytest.approx(psi[row], abs=1e-9)
        assert len(entities['robot'].cylinders) == 2  # the wheels
        if log_time // period_ns <= joined // period_ns:
            continue  # before the join an estimate the bridge never got fills in with its next
            # value (LiveScene): a clean-clone CI run drew sample 0 with a later one
        o = entities['estimate'].cubes[0].pose.orientation
        assert pitch_of((o.x, o.y, o.z, o.w)) == pytest.approx(psi_hat[row], abs=1e-9)

    # The same scene as a MarkerArray for RViz and bags.
    arrays = listener.arrays
    marker_stamps = [a.markers[0].header.stamp.sec * 10**9 + a.markers[0].header.stamp.nanosec
                     for a in arrays]
    assert after_joining(marker_stamps) == after_joining(scene_stamps)
    for array, log_time in zip(arrays, marker_stamps, strict=True):
        assert array.markers[0].action == Marker.DELETEALL
        assert {m.ns for m in array.markers[1:]} <= set(ENTITY_IDS)
        body = next(m for m in array.markers if m.ns == 'robot' and m.id == 0)
        assert body.type == Marker.CUBE and body.header.frame_id == 'world'
        o = body.pose.orientation
        assert pitch_of((o.x, o.y, o.z, o.w)) == pytest.approx(psi[row_of[log_time]], abs=1e-9)
    print(f'samples {samples}; messages per channel: {counts}; scenes {len(scene.messages)}; '
          f'marker arrays {len(arrays)}')
    assert f'{channels.SCENE} {len(scene.messages)}' in err


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.mark.ros
def test_port_in_use_is_one_line_exit_2(ros_env: dict[str, str]) -> None:
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = subprocess.run(
            [sys.executable, '-m', 'twsbr_foxglove.bridge', '--port', str(port)],
            env=ros_env, capture_output=True, text=True, timeout=60,
        )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f'twsbr-foxglove: error: cannot listen on 127.0.0.1:{port}: address already in use'
    ]


@pytest.mark.ros
@pytest.mark.parametrize('args, text', [
    (['--host', 'not a host'], "bad host 'not a host': not an IP address or host name"),
    (['--host', '300.1.2.3'], "bad host '300.1.2.3': not an IP address or host name"),
    (['--port', '70000'], '--port must be 0..65535, got 70000'),
    (['--scene-rate', '-1'], '--scene-rate must be >= 0 Hz, got -1.0'),
])
def test_bad_arguments_are_one_line_exit_2(
    ros_env: dict[str, str], args: list[str], text: str
) -> None:
    proc = subprocess.run([sys.executable, '-m', 'twsbr_foxglove.bridge', *args],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f'twsbr-foxglove: error: {text}']


@pytest.mark.ros
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly(ros_env: dict[str, str], signum: int) -> None:
    bridge, url = start_bridge(ros_env, '--port', str(free_port()))
    client = FoxgloveClient(url)  # a connected client must not hold the shutdown up
    try:
        client.wait_for_topics({channels.SCENE})
        start = time.monotonic()
        code, err = stop(bridge, signum)
        assert time.monotonic() - start < 10.0
    finally:
        client.close()
        if bridge.poll() is None:
            bridge.kill()
    assert code == 0, err
    assert 'Traceback' not in err
    assert err.strip().splitlines()[-1].startswith('twsbr-foxglove: stopped; messages sent:')


def test_readme_live_view_numbers_are_the_code_s() -> None:
    """The constants the README's live-view section quotes."""
    import importlib.metadata

    from twsbr_common.qos import DATA_QOS
    from twsbr_foxglove import bridge, foxglove_out

    text = README.read_text()
    section = text[text.index('## Live view (Foxglove, RViz)'):text.index('## Offline simulation')]
    flat = ' '.join(section.split())
    sdk = '.'.join(importlib.metadata.version('foxglove-sdk').split('.')[:2])
    for phrase in (
        f'ws://127.0.0.1:{bridge.DEFAULT_PORT}',
        f'(default {bridge.DEFAULT_SCENE_RATE_HZ:g};',
        f'keep-last** {DATA_QOS.depth}',
        f'at most {foxglove_out.BACKLOG:,} messages per'.replace(',', ' '),
        f'`robot_markers` is reliable, keep-last {bridge.MARKER_QOS.depth}.',
        f'runs an {DURATION_S:g} s lockstep graph',
        f'`foxglove.sdk.v1` of foxglove-sdk {sdk})',
        'half a second of sample time late' if MAX_WAIT_NS == 500_000_000 else '(MAX_WAIT_NS)',
    ):
        assert phrase in flat, phrase
