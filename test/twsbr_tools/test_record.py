"""twsbr-record: bags as Jazzy writes them, no silent loss, durable under SIGKILL, no impostors.

The recorder runs as a subprocess; this process publishes into it (see twsbr_testing.tools) and
reads the bag back twice, independently: with rosbags and with mcap + mcap-ros2-support.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from twsbr_common import topics
from twsbr_testing.tools import (
    ACK_TIMEOUT,
    JOINT_STATE,
    START_TIMEOUT_S,
    mcap_decoded,
    message_for,
    publish,
    rosbags_counts,
    start_recorder,
    stop_recorder,
    summary_columns,
    summary_written,
)
from twsbr_tools import bagwriter, msgtypes, record, report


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
    assert {t: c[1] for t, c in summary_columns(err).items()} == dict.fromkeys(
        summary_columns(err), 0)  # nothing lost

    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['ros_distro'] == bagwriter.ros_distro(ros_env)  # jazzy unless ROS_DISTRO
    assert meta['message_count'] == n * len(names)
    for entry in meta['topics_with_message_count']:
        tm = entry['topic_metadata']
        assert entry['message_count'] == n
        assert tm['type_description_hash'] == msgtypes.installed_type_hash(tm['type'])
        (offered,) = tm['offered_qos_profiles']  # the publisher's, as discovery reports it
        assert offered['reliability'] == 'reliable' and offered['durability'] == 'volatile'
        assert offered['deadline'] == {'sec': 9223372036, 'nsec': 854775807}  # infinite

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
    assert sorted(p.name for p in bag.iterdir()) == ['bag.db3', 'metadata.yaml']
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'sqlite3' and meta['version'] == 9
    counts, raw, conns = rosbags_counts(bag)
    assert counts.pop('/control_effort') == 200
    assert set(counts) <= {'/rosout', '/parameter_events'}  # --all: whatever else had data
    for c in conns:
        assert c.digest == msgtypes.installed_type_hash(c.msgtype)
    assert deserialize_message(raw['/control_effort'][199], JointState).position[0] == 199.0


def test_record_refuses_existing_output(tmp_path) -> None:
    assert record.main(['-o', str(tmp_path)]) == record.EXIT_USAGE


# --------------------------------------------------------------------------------------
# Loss is counted and reported.
#: A writer that keeps only 10 samples: a reader that stalls for longer than 10 samples
#: loses the ones that were not delivered before they were dropped from the writer.
SHALLOW_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE,
                         history=HistoryPolicy.KEEP_LAST, depth=10)


@pytest.mark.ros
def test_record_counts_and_reports_what_it_lost(ros_env, graph_factory, tmp_path) -> None:
    """The recorder stalls (SIGSTOP, as when it is descheduled) while 2000 messages go out
    from a shallow keep-last writer: what it never got is counted per topic, the exit
    status is 1, and the bag still holds every message that did arrive."""
    n = 2000
    bag = tmp_path / 'bag'
    proc = start_recorder(ros_env, '-o', str(bag), '--topics', topics.MEASURED_POSITIONS)
    graph = graph_factory({topics.MEASURED_POSITIONS: JointState}, qos=SHALLOW_QOS)
    try:
        graph.wait_subscribed()
        publish(graph, 100)
        os.kill(proc.pid, signal.SIGSTOP)
        try:
            publish(graph, n, start=100)
        finally:
            os.kill(proc.pid, signal.SIGCONT)
        publish(graph, 100, start=100 + n)  # a tail that arrives: the gap is in the middle
        assert graph.pubs[topics.MEASURED_POSITIONS].wait_for_all_acked(ACK_TIMEOUT)
    finally:
        code, err = stop_recorder(proc)
    received, lost, written = summary_columns(err)['/measured_positions']
    assert received == written and lost > 0, err[-3000:]
    assert received + lost == n + 200  # exactly what the publisher sent
    assert code == record.EXIT_LOST
    assert f'twsbr-record: LOST {lost} messages on /measured_positions' in err
    assert rosbags_counts(bag)[0] == {'/measured_positions': received}


# --------------------------------------------------------------------------------------
# SIGKILL, then --reindex.
@pytest.mark.ros
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_record_sigkill_then_reindex(ros_env, graph_factory, tmp_path, storage) -> None:
    """Killed while recording at 1 kHz: the bag has everything up to the last flush (at most
    the last 0.5 s plus what was still queued), ``--reindex`` completes it, twsbr-report
    reads it, and before that twsbr-report says in one line what to do."""
    bag = tmp_path / 'bag'
    proc = start_recorder(ros_env, '-o', str(bag), '--storage', storage, '--topics',
                          topics.GROUND_TRUTH_STATE, topics.MEASURED_POSITIONS)
    graph = graph_factory({topics.GROUND_TRUTH_STATE: JointState,
                           topics.MEASURED_POSITIONS: JointState})
    stop = threading.Event()
    progress = [0]
    try:
        graph.wait_subscribed()
        publisher = threading.Thread(target=publish, args=(graph, 0),
                                     kwargs={'stop': stop, 'progress': progress})
        publisher.start()
        time.sleep(2.5)
        sent_at_kill = progress[0]
        proc.kill()  # SIGKILL, mid-stream
        proc.communicate(timeout=10)
    finally:
        stop.set()
        if 'publisher' in locals():
            publisher.join()
    assert proc.returncode == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    proc_report = subprocess.run(
        [sys.executable, '-m', 'twsbr_tools.report', str(bag), '--out', str(tmp_path / 'r')],
        env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc_report.returncode == report.EXIT_INPUT
    assert proc_report.stderr.strip().splitlines() == [
        f'twsbr-report: error: {bag}: the recording was not closed (its recorder was killed?); '
        f'run `twsbr-record --reindex {bag}` first']

    proc_reindex = subprocess.run(
        [sys.executable, '-m', 'twsbr_tools.record', '--reindex', str(bag)],
        env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc_reindex.returncode == 0, proc_reindex.stderr
    counts, raw, _conns = rosbags_counts(bag)
    assert sorted(counts) == ['/ground_truth/state', '/measured_positions']
    for topic, msgs in raw.items():
        ks = [round(deserialize_message(m, JointState).position[0]) for m in msgs]
        assert ks == list(range(len(ks))), f'{topic}: not a gap-free prefix'
    lost = sent_at_kill - min(counts.values())  # published before the kill, not in the bag
    assert sent_at_kill > 1500 and lost < 1000, f'{lost} of {sent_at_kill} lost at 1 kHz'
    assert report.main([str(bag), '--out', str(tmp_path / 'report')]) == report.EXIT_OK


# --------------------------------------------------------------------------------------
# A publisher of the wrong type.
def _impostor_loop(graph, stop: threading.Event) -> None:
    k = 0
    while not stop.is_set():
        for pub in graph.pubs.values():
            pub.publish(String(data=f'impostor {k}'))
        k += 1
        time.sleep(0.005)


@pytest.mark.ros
@pytest.mark.parametrize('mode', [['--all', '--scan-period', '0.2'], []])
def test_record_leaves_out_a_wrong_type_publisher(ros_env, graph_factory, tmp_path,
                                                  mode) -> None:
    """std_msgs/String on measured_positions (and both types on a topic outside the contract),
    publishing before the recorder starts: measured_positions is recorded as the contract's
    JointState with exactly the genuine messages, the impostors are named, exit status 3."""
    n = 300
    impostor = graph_factory({topics.MEASURED_POSITIONS: String, 'odd_topic': String})
    stop = threading.Event()
    noise = threading.Thread(target=_impostor_loop, args=(impostor, stop))
    noise.start()
    bag = tmp_path / 'bag'
    try:
        time.sleep(1.0)  # the impostor is in the graph first
        proc = start_recorder(ros_env, '-o', str(bag), *mode)
        genuine = graph_factory({topics.MEASURED_POSITIONS: JointState,
                                 'odd_topic': JointState})
        measured = genuine.pubs[topics.MEASURED_POSITIONS]
        genuine.wait_for(lambda: measured.get_subscription_count() >= 1, START_TIMEOUT_S,
                         'the recorder')
        time.sleep(1.5)  # match grace, and a few graph scans with both types
        for k in range(n):
            measured.publish(message_for(topics.MEASURED_POSITIONS, k))
            genuine.pubs['odd_topic'].publish(message_for('odd_topic', k))
            time.sleep(0.001)
        assert measured.wait_for_all_acked(ACK_TIMEOUT)
        code, err = stop_recorder(proc)
    finally:
        stop.set()
        noise.join()
    assert code == record.EXIT_TYPES, err[-3000:]
    assert ('twsbr-record: /measured_positions: publishers of std_msgs/msg/String were NOT '
            'recorded (only sensor_msgs/msg/JointState)') in err
    counts, raw, conns = rosbags_counts(bag)
    types = {c.topic: c.msgtype for c in conns}
    if mode:
        # Outside the contract no type is right: both seen at once, the topic is left out;
        # one seen first (whichever discovery reports first), it is recorded, and the other
        # is left out and named.
        both = (JOINT_STATE, 'std_msgs/msg/String')
        odd = {'twsbr-record: /odd_topic: NOT RECORDED, publishers of several types '
               f'({both[0]}, {both[1]})': None}
        for first, second in (both, both[::-1]):
            odd[f'twsbr-record: /odd_topic: publishers of {second} were NOT recorded '
                f'(only {first})'] = first
        (said,) = [line for line in odd if line in err]
        assert types.get('/odd_topic') == odd[said]
    assert types['/measured_positions'] == JOINT_STATE
    assert counts['/measured_positions'] == n
    ks = [deserialize_message(m, JointState).position[0] for m in raw['/measured_positions']]
    assert ks == [float(k) for k in range(n)]


# --------------------------------------------------------------------------------------
# A recorder that cannot start.
@pytest.mark.parametrize('case', ['domain', 'ros_args', 'output'])
def test_record_that_cannot_start_leaves_nothing(ros_env, tmp_path, case) -> None:
    env = dict(ros_env)
    bag = tmp_path / 'bag'
    extra: list[str] = []
    if case == 'domain':
        env['ROS_DOMAIN_ID'] = '300'  # beyond the DDS port mapping: Fast DDS would exit(1)
    elif case == 'ros_args':
        extra = ['--ros-args', '-r', '__ns:=bad//ns']
    else:
        (tmp_path / 'a_file').write_text('')
        bag = tmp_path / 'a_file' / 'bag'
    proc = subprocess.run(
        [sys.executable, '-m', 'twsbr_tools.record', '-o', str(bag), '--storage', 'sqlite3',
         *extra], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == record.EXIT_USAGE, proc.stderr
    assert 'Traceback' not in proc.stderr
    ours = [line for line in proc.stderr.splitlines() if line.startswith('twsbr-record')]
    assert len(ours) == 1 and ours[0].startswith('twsbr-record: error: '), proc.stderr
    assert not bag.exists()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != 'ros_log') == (
        ['a_file'] if case == 'output' else [])
