"""``twsbr-launch --record``: the bag holds every sample, as Jazzy writes it, and says when not.

Recorded lockstep runs lose nothing: every stamped sample topic has one message per sample
stamp in the bag, ``/clock`` one per step, the report of the bag equals the run's metrics. A
bag that lost messages makes the launcher fail with one line naming topics and counts (the
recorder is stalled with SIGSTOP for most of a run). ``bench/record_loss.py`` does 20 runs.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml
from mcap.reader import make_reader
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty

from twsbr_bringup import launch
from twsbr_common import topics
from twsbr_common.runtime import LATCHED_QOS
from twsbr_tools import bagwriter, contract, msgtypes
from twsbr_tools.loss import lockstep_losses

DURATION_S = 6.0
RUNS = 3
STEP_NS = 5_000_000  # paper_scenario_1: 200 Hz


def launch_cmd(out: Path, duration: float = DURATION_S) -> list[str]:
    return [sys.executable, '-m', 'twsbr_bringup.launch', '--scenario', 'paper_scenario_1',
            '--mode', 'lockstep', '--duration', str(duration), '--timeout', '90',
            '--no-figures', '--record', '--out', str(out)]


@pytest.mark.ros
def test_recorded_lockstep_runs_lose_nothing(ros_env: dict[str, str], tmp_path: Path) -> None:
    samples = int(DURATION_S * 200) + 1
    for run in range(RUNS):
        out = tmp_path / f'run{run}'
        proc = subprocess.run(launch_cmd(out), env=ros_env, capture_output=True, text=True,
                              timeout=150)
        assert proc.returncode == 0, proc.stderr[-4000:]
        assert 'LOST' not in proc.stderr and 'twsbr-launch: warning' not in proc.stderr
        assert 'received messages written, 0 lost' in proc.stderr
        assert json.loads((out / 'metrics.json').read_text())['samples'] == samples
        assert lockstep_losses(out / 'bag', samples, STEP_NS) == {}, f'run {run}'

    # The last bag as Jazzy writes it, read by the mcap package's own reader.
    bag = out / 'bag'
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['ros_distro'] == bagwriter.ros_distro(ros_env) == 'jazzy'
    with (bag / 'bag.mcap').open('rb') as f:
        summary = make_reader(f).get_summary()
    assert {c.topic for c in summary.channels.values()} >= {
        '/' + t.lstrip('/') for t in contract.TOPIC_TYPES if t != '/diagnostics'}
    for channel in summary.channels.values():
        type_name = summary.schemas[channel.schema_id].name
        assert channel.metadata['topic_type_hash'] == msgtypes.installed_type_hash(type_name)
        qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert qos and all(p['reliability'] == 'reliable' for p in qos)

    # Its report equals the run's metrics.
    run_metrics = json.loads((out / 'metrics.json').read_text())
    report = tmp_path / 'report'
    proc = subprocess.run(
        [sys.executable, '-m', 'twsbr_tools.report', str(bag), '--out', str(report)],
        env=ros_env, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    bag_metrics = json.loads((report / 'metrics.json').read_text())
    for key in ('fell', 'alpha_final_abs_error_rad', 'torque_max_abs_Nm', 'velocity_rmse',
                'psi_ref_max_abs_error_rad', 'sim_seconds'):
        assert bag_metrics[key] == pytest.approx(run_metrics[key], rel=1e-9, abs=1e-12), key
    assert bag_metrics['samples'] == samples
    assert (report / 'report.html').is_file()


@pytest.mark.ros
def test_launch_fails_loudly_when_the_bag_lost_messages(
    ros_env: dict[str, str], context: Context, tmp_path: Path
) -> None:
    """The recorder is stopped (SIGSTOP) as soon as the run starts until its end: only what
    its publishers still held (keep-last 1000) reaches it. The recorder and the launcher both
    say so, and both exit non-zero. The run starts on the monitor's ``recorder_ready``, which
    the monitor sends only once it has the recorder's own handshake: stopping the recorder
    any earlier (on its log line) could keep that latched message from reaching the monitor,
    and the run would never start."""
    out = tmp_path / 'run'
    started, ended = threading.Event(), threading.Event()
    probe = Node('bag_loss_probe', context=context)
    probe.create_subscription(Empty, topics.RECORDER_READY, lambda _msg: started.set(),
                              LATCHED_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    proc = subprocess.Popen(launch_cmd(out, 10.0), env=ros_env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    recorder: list[int] = []

    def follow() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line)
            if 'end of scenario' in line:
                ended.set()

    reader = threading.Thread(target=follow)
    reader.start()
    try:
        deadline = time.monotonic() + 60.0
        while not started.is_set() and proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        recorder.extend(_children(proc.pid, 'twsbr_tools.record'))
        for pid in recorder:
            os.kill(pid, signal.SIGSTOP)
        deadline = time.monotonic() + 60.0
        while not ended.wait(0.05) and proc.poll() is None and time.monotonic() < deadline:
            pass
        for pid in recorder:
            os.kill(pid, signal.SIGCONT)
        proc.wait(timeout=150)
    finally:
        for pid in recorder:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGCONT)
        if proc.poll() is None:
            proc.kill()
        reader.join()
        executor.shutdown()
        probe.destroy_node()
    err = ''.join(lines)
    assert started.is_set(), err[-3000:]
    assert len(recorder) == 1, err[-3000:]
    assert proc.returncode == launch.EXIT_NODE_FAILED, err[-3000:]
    (error,) = [ln for ln in lines if ln.startswith('twsbr-launch: error: the bag')]
    assert f'the bag {out / "bag"} lost messages the run\'s time series has: ' in error
    assert '/measured_positions ' in error and ' of 2001 (' in error
    assert 'twsbr-launch: record exited with status 1' in err, err[-3000:]
    # Nothing else failed: the recorder's loss is the run's only problem.
    others = [ln for ln in lines if ln.startswith('twsbr-launch: ')
              and (' exited ' in ln or 'timeout after' in ln or ' did not exit ' in ln)
              and not ln.startswith('twsbr-launch: record ')]
    assert others == [], err[-3000:]
    assert 'twsbr-record: LOST ' in err, err[-3000:]


def _children(pid: int, needle: str) -> list[int]:
    """Child processes of ``pid`` whose command line contains ``needle``."""
    found = subprocess.run(['pgrep', '-P', str(pid), '-f', needle], capture_output=True,
                           text=True, check=False)
    return [int(p) for p in found.stdout.split()]


# --------------------------------------------------------------------------------------
# The launcher's checks, without DDS.
def _fake_monitor(masks: dict[int, int]) -> SimpleNamespace:
    fake = SimpleNamespace(masks=masks)
    fake.stamps = lambda: launch.Monitor.stamps(fake)
    return fake


def test_missing_samples_warns_with_counts() -> None:
    full = {k * STEP_NS: launch.ALL_TOPICS for k in range(2001)}
    assert launch.missing_samples(_fake_monitor(full), STEP_NS, 10 * 10**9) is None
    # 168 samples never arrived, 5 lack their estimate: as the real-time run of the issue.
    gappy = {ns: m for ns, m in full.items() if not 1000 <= ns // STEP_NS < 1168}
    for k in range(5):
        gappy[k * STEP_NS] = launch.ALL_TOPICS & ~dict(launch.TOPIC_BITS)[topics.ESTIMATED_STATE]
    text = launch.missing_samples(_fake_monitor(gappy), STEP_NS, 10 * 10**9)
    assert text.startswith('metrics from 1833 of 2001 samples (168 without ground truth, '
                           '5 more incomplete; received: ')
    assert 'estimated_state 1828' in text
    # A lost tail counts too when the run went to the end of the scenario.
    tail = {ns: m for ns, m in full.items() if ns // STEP_NS < 1900}
    assert launch.missing_samples(_fake_monitor(tail), STEP_NS, 10 * 10**9).startswith(
        'metrics from 1900 of 2001 samples')
    assert launch.missing_samples(_fake_monitor(tail), STEP_NS, None) is None  # ended early


def test_bag_disagreement_names_topics_and_counts(tmp_path: Path) -> None:
    monitor = _fake_monitor({k * STEP_NS: launch.ALL_TOPICS for k in range(2001)})
    writer = bagwriter.BagWriter(tmp_path / 'bag', 'mcap')
    writer.open()
    msgdef, rihs01 = msgtypes.message_definition('sensor_msgs/msg/JointState')
    for name, _bit in launch.TOPIC_BITS:
        if name == topics.REFERENCE:
            continue  # a whole topic missing
        handle = writer.add_topic(bagwriter.TopicMetadata(
            '/' + name, 'sensor_msgs/msg/JointState', rihs01, [], message_definition=msgdef))
        last = 1414 if name == topics.MEASURED_POSITIONS else 2001  # stopped mid-run
        for k in range(last):
            msg = JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * STEP_NS, 10**9)
            writer.write(handle, k + 1, serialize_message(msg))
    writer.close()
    assert launch.bag_disagreement(tmp_path / 'bag', monitor) == (
        f"the bag {tmp_path / 'bag'} lost messages the run's time series has: "
        '/measured_positions 1414 of 2001 (587 missing), /reference 0 of 2001 (2001 missing)')
    assert launch.bag_disagreement(tmp_path / 'nothing', monitor).startswith(
        f'cannot read the bag {tmp_path / "nothing"}: ')
