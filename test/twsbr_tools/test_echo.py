"""twsbr-echo: YAML and CSV of a topic; the contract's type, never an impostor's."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

import pytest
import yaml
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from twsbr_common import topics
from twsbr_testing.tools import JOINT_STATE, START_TIMEOUT_S, message_for, publish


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


def _keep_publishing(pub, make, stop: threading.Event) -> None:
    k = 0
    while not stop.is_set():
        pub.publish(make(k))
        k += 1
        time.sleep(0.01)


def _echo(env, *args: str, seconds: float = 0.0) -> subprocess.CompletedProcess[str]:
    """twsbr-echo with ``args``; with ``seconds``, stopped with SIGINT after that long."""
    cmd = [sys.executable, '-m', 'twsbr_tools.echo', *args]
    if not seconds:
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        out, err = proc.communicate(timeout=seconds)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


#: Long enough for a new process to discover every publisher of the graph (a loaded machine).
LISTEN_S = 6.0


@pytest.mark.ros
def test_echo_never_prints_a_wrong_type_publisher(ros_env, graph_factory) -> None:
    """std_msgs/String on measured_positions: alone, nothing is echoed (the contract's type
    is JointState); beside a genuine publisher, only the JointState messages are echoed, the
    impostor is named and the exit status is 3. Outside the contract, two types: refused,
    or (if one was seen first) the second named, exit 3."""
    impostor = graph_factory({topics.MEASURED_POSITIONS: String, 'odd_topic': String})
    stop = threading.Event()
    threads = [threading.Thread(target=_keep_publishing, args=(
        impostor.pubs[t], lambda k: String(data=f'impostor {k}'), stop))
        for t in (topics.MEASURED_POSITIONS, 'odd_topic')]
    for t in threads:
        t.start()
    named = ('twsbr-echo: warning: /measured_positions has a publisher of std_msgs/msg/String '
             '(node /tools_test) besides sensor_msgs/msg/JointState: its messages are NOT '
             'echoed')
    try:
        time.sleep(1.0)
        alone = _echo(ros_env, 'measured_positions', '--once', '--timeout', str(LISTEN_S))
        assert alone.returncode == 1, alone.stderr  # no JointState came within the timeout
        assert alone.stdout == '' and named in alone.stderr

        genuine = graph_factory({topics.MEASURED_POSITIONS: JointState,
                                 'odd_topic': JointState})
        for topic in (topics.MEASURED_POSITIONS, 'odd_topic'):
            threads.append(threading.Thread(target=_keep_publishing, args=(
                genuine.pubs[topic], lambda k, topic=topic: message_for(topic, k), stop)))
            threads[-1].start()
        both = _echo(ros_env, 'measured_positions', seconds=LISTEN_S)
        assert both.returncode == 3, both.stderr
        docs = [yaml.safe_load(d) for d in both.stdout.split('---\n') if d.strip()]
        assert len(docs) > 10 and all(d['name'] == ['x', 'psi', 'delta'] for d in docs)
        assert 'impostor' not in both.stdout and named in both.stderr
        assert both.stderr.strip().splitlines()[-1] == (
            'twsbr-echo: error: /measured_positions had publishers of std_msgs/msg/String, '
            'not echoed')

        odd = _echo(ros_env, 'odd_topic', seconds=LISTEN_S)
        if odd.returncode == 2:  # both types known when it looked
            assert odd.stdout == ''
            assert odd.stderr.strip().splitlines()[-1] == (
                'twsbr-echo: error: /odd_topic has publishers of several types '
                '(sensor_msgs/msg/JointState, std_msgs/msg/String); use --type')
        else:  # one type first: echoed, the other named
            assert odd.returncode == 3, odd.stderr
            assert 'twsbr-echo: error: /odd_topic had publishers of' in odd.stderr
        chosen = _echo(ros_env, 'odd_topic', '--type', 'std_msgs/msg/String', seconds=LISTEN_S)
        assert chosen.returncode == 3 and 'impostor' in chosen.stdout  # as asked, but said
        assert chosen.stderr.strip().splitlines()[-1] == (
            'twsbr-echo: error: /odd_topic had publishers of sensor_msgs/msg/JointState, '
            'not echoed')
    finally:
        stop.set()
        for t in threads:
            t.join()
