"""Fault-injection suite, the recording tools' rows: the real-time graph (four node processes,
as in test/graph/test_fault_injection.py) with a recorder killed mid-run, and with a publisher
of the wrong type on ``measured_positions``.

Each run checks what test_fault_injection checks (no node crashed, torque within the limit,
the robot kept balancing; after the recorder's SIGKILL a safe stop is accepted only where the
loop stalled after the kill: :func:`stall_after_kill`) and what the tools did: a
SIGKILLed twsbr-record left a bag that ``twsbr-record --reindex`` completes, gap-free up to at
most 1 s before the kill; beside a ``std_msgs/String`` impostor, twsbr-record and twsbr-echo
record / print only the contract's ``JointState`` messages, name the impostor and exit 3, and
nothing is lost. ``pytest -s`` prints the numbers the README's fault table quotes.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from twsbr_common import topics
from twsbr_common.runtime import DATA_QOS
from twsbr_testing.fault_harness import (
    DURATION_S,
    Fault,
    Probe,
    RunResult,
    assert_balanced,
    assert_no_crash_and_torque_limited,
    run_graph,
)
from twsbr_testing.stalls import rerun_after_machine_stall
from twsbr_tools.loss import bag_stamps

pytestmark = pytest.mark.ros
STEP_NS = 5_000_000  # 200 Hz
#: One wait [s] of Fast DDS's shared-memory port health check: a third of its 1 s timeout.
HEALTH_CHECK_STEP_S = 0.333
#: Recorded topics whose stamps are checked (published by the graph's nodes and the probe).
CHECKED = ('/ground_truth/state', '/measured_positions', '/estimated_state', '/control_effort')


def _wait_for(predicate: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out waiting for {what}')
        time.sleep(0.05)


def stall_after_kill(result: RunResult, t_kill: float) -> str | None:
    """If the run was stopped safely because the loop stalled after the kill: how.

    Fast DDS's shared-memory transport checks a port before sending to it again after the
    port's owner died, in the sending thread: up to ``healthy_check_timeout_ms`` (1 s) per port,
    in steps of a third of it (README, fault table). Every node sends to the recorder's ports,
    so after the recorder's SIGKILL a node's loop can stop for a third of a second up to whole
    seconds (the simulator 2.0 and 3.0 s from the kill; the controller 0.55 s, 1.2 s after
    it), and the controller then sees no control sample for longer than its
    ``estimate_timeout``. It must then have done what it does at any silence: latched
    ``stale_estimate`` and sent zero torque. None if the run does not show exactly that: a
    stream at the probe silent for longer than :data:`HEALTH_CHECK_STEP_S` that ended after
    the kill, the fault ``stale_estimate`` and a last command of zero.
    """
    name, (gap, ended_at) = max(result.gaps.items(), key=lambda item: item[1][0])
    controller = result.diagnostics['twsbr_controller']
    if not (gap > HEALTH_CHECK_STEP_S and ended_at >= t_kill - 0.01
            and controller['fault'] == 'stale_estimate' and result.last_command == (0.0, 0.0)):
        return None
    return (f'{name} silent {gap:.3f} s (until t = {ended_at:.3f} s, kill at '
            f'{t_kill:.3f} s); controller latched stale_estimate, '
            f'{controller["zero_torque_samples"]} zero-torque samples: stopped safely')


def _result(fault: str, gap: tuple[float, float], last: tuple[float, ...]) -> RunResult:
    return RunResult(fell=True, finished=True, sample=600, max_applied_torque=0.0,
                     max_commanded_torque=0.0, psi_final_max=1.4, last_command=last,
                     diagnostics={'twsbr_controller': {'fault': fault,
                                                       'zero_torque_samples': '146'}},
                     levels={}, returncodes={}, stderr={}, gaps={'raw measurements': gap})


def test_a_fall_counts_as_stopped_safely_only_after_a_stall_after_the_kill() -> None:
    # The two runs that fell: the simulator silent 2.003 s from the kill at t = 2.01 s (CI),
    # the controller's commands 0.552 s until t = 3.785 s (here); then zero torque.
    for gap in [(2.003, 2.020), (0.552, 3.785)]:
        assert 'stopped safely' in stall_after_kill(_result('stale_estimate', gap, (0.0, 0.0)),
                                                    2.01)
    for fault, gap, last in [('stale_estimate', (0.2, 2.020), (0.0, 0.0)),  # no stall
                             ('stale_estimate', (2.003, 1.5), (0.0, 0.0)),  # before the kill
                             ('fallen', (2.003, 2.020), (0.0, 0.0)),
                             ('stale_estimate', (2.003, 2.020), (1.0, 1.0))]:
        assert stall_after_kill(_result(fault, gap, last), 2.01) is None


@rerun_after_machine_stall
def test_recorder_killed_mid_run_then_reindexed(ros_env: dict[str, str], tmp_path: Path) -> None:
    """Run once more after a failure only when the machine stalled meanwhile (as the fault
    suite's real-time rows), each attempt with its own recorder, bag and logs."""
    tmp_path = Path(tempfile.mkdtemp(prefix='attempt', dir=tmp_path))
    bag = tmp_path / 'bag'
    # Started before the graph: a process starting up takes a core of the two for a second or
    # two, which a real-time run mid-way cannot spare on this machine.
    rec = subprocess.Popen([sys.executable, '-m', 'twsbr_tools.record', '-o', str(bag)],
                           env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for((bag / 'bag.mcap').exists, 30.0, 'the recorder to start')
    except AssertionError:
        rec.kill()
        raise

    def kill_recorder(probe: Probe, procs: dict[str, subprocess.Popen[str]]) -> dict[str, Any]:
        time.sleep(2.0)
        t_kill = probe.psi[-1][0]  # sample time [s] the graph had reached
        rec.send_signal(signal.SIGKILL)
        rec.wait()
        return {'t_kill': t_kill}

    try:
        result = run_graph(ros_env, Fault(), duration=DURATION_S, log_dir=tmp_path,
                           during=kill_recorder)
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.wait()
    assert_no_crash_and_torque_limited(result)
    t_kill = result.extra['t_kill']
    stall = stall_after_kill(result, t_kill)
    if stall is None:
        assert_balanced(result)  # the graph never noticed
    assert rec.returncode == -signal.SIGKILL and not (bag / 'metadata.yaml').exists()
    reindex = subprocess.run([sys.executable, '-m', 'twsbr_tools.record', '--reindex', str(bag)],
                             env=ros_env, capture_output=True, text=True, timeout=60)
    assert reindex.returncode == 0, reindex.stderr
    stamps = bag_stamps(bag, CHECKED)
    lost_s = {}
    for topic, found in stamps.items():
        first, last = min(found), max(found)
        assert len(found) == (last - first) // STEP_NS + 1, f'{topic}: a gap inside the bag'
        lost_s[topic] = t_kill - last / 1e9
    outcome = stall or 'kept balancing'
    print(f'\n[recorder SIGKILL] {outcome}; psi_final={result.psi_final_max:.3f} '
          f'max_torque={result.max_applied_torque:.1f}; '
          f'{reindex.stderr.strip()}; kill at t = {t_kill:.3f} s; lost '
          'at the kill: ' + ', '.join(f'{t} {s:.3f} s ({round(s * 200)} samples)'
                                      for t, s in lost_s.items()))
    assert max(lost_s.values()) <= 1.0, lost_s  # at most the last second
    proc = subprocess.run([sys.executable, '-m', 'twsbr_tools.report', str(bag), '--out',
                           str(tmp_path / 'report')], env=ros_env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_wrong_type_publisher_on_measured_positions(ros_env: dict[str, str],
                                                    tmp_path: Path) -> None:
    """The impostor publishes from before the graph starts until after it stopped; the tools
    run as long (started before the graph, as in the test above)."""
    bag = tmp_path / 'bag'
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = Node('impostor', context=context)
    pub = node.create_publisher(String, topics.MEASURED_POSITIONS, DATA_QOS)
    stop = threading.Event()
    sent = [0]

    def spam() -> None:
        while not stop.is_set():
            pub.publish(String(data=f'impostor {sent[0]}'))
            sent[0] += 1
            time.sleep(0.005)

    spammer = threading.Thread(target=spam)
    spammer.start()
    tools = {
        'record': subprocess.Popen(
            [sys.executable, '-m', 'twsbr_tools.record', '-o', str(bag)], env=ros_env,
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True),
        'echo': subprocess.Popen(
            [sys.executable, '-m', 'twsbr_tools.echo', 'measured_positions'], env=ros_env,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
    }
    out: dict[str, tuple[int, str, str]] = {}
    try:
        _wait_for((bag / 'bag.mcap').exists, 30.0, 'the recorder to start')
        time.sleep(2.0)  # and echo
        result = run_graph(ros_env, Fault(), duration=DURATION_S, log_dir=tmp_path)
    finally:
        for name, proc in tools.items():
            proc.send_signal(signal.SIGINT)
            stdout, stderr = proc.communicate(timeout=60)
            out[name] = (proc.returncode, stdout or '', stderr)
        stop.set()
        spammer.join()
        node.destroy_node()
        context.try_shutdown()
    assert_no_crash_and_torque_limited(result)
    assert_balanced(result)
    # DDS never matches a String writer with the observer's JointState reader.
    rejected = {k: v for k, v in result.rejected('twsbr_observer').items()
                if k.startswith('measured_positions')}
    assert rejected == {}, rejected
    code, _out, err = out['record']
    assert code == 3, err[-3000:]
    assert ('twsbr-record: /measured_positions: publishers of std_msgs/msg/String were NOT '
            'recorded (only sensor_msgs/msg/JointState)') in err
    summary = [ln for ln in err.splitlines() if 'received messages written' in ln][0]
    assert ', 0 lost,' in summary, summary
    with Reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        msgs = [deserialize_message(bytes(raw), JointState)
                for c, _t, raw in reader.messages() if c.topic == '/measured_positions']
    assert types['/measured_positions'] == 'sensor_msgs/msg/JointState'
    assert len(msgs) > 500 and all(list(m.name) == ['x', 'psi', 'delta'] for m in msgs)
    code, stdout, err = out['echo']
    docs = [yaml.safe_load(d) for d in stdout.split('---\n') if d.strip()]
    assert code == 3, err[-3000:]
    assert 'impostor' not in stdout and all(d['name'] == ['x', 'psi', 'delta'] for d in docs)
    assert len(docs) > 100  # YAML printing lags 200 Hz; what it had not printed at SIGINT goes
    print(f'\n[wrong type] psi_final={result.psi_final_max:.3f} '
          f'max_torque={result.max_applied_torque:.1f}; impostor sent {sent[0]}; '
          f'recorder: {summary}; echo printed '
          f'{len(docs)} JointState, exit {code}; observer rejected {rejected}')
