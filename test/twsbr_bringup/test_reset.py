"""twsbr-reset against a running observer: refused on a healthy loop unless ``--observer``."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest
from rclpy.context import Context
from sensor_msgs.msg import JointState

from twsbr_common import topics
from twsbr_common.recovery import RUNNING_WITHIN_S
from twsbr_observer.observer_node import ObserverNode
from twsbr_reference.reference_node import ReferenceNode
from twsbr_testing.nodes import NAMES, STEP_NS, Harness, joint_state

pytestmark = pytest.mark.ros


def twsbr_reset(env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "twsbr_bringup.reset", "--timeout", "10", *args],
                          env=env, capture_output=True, text=True, timeout=60)  # fmt: skip


def test_reset_keeps_a_healthy_observer_unless_asked(
    ros_env: dict[str, str], context: Context
) -> None:
    observer = ObserverNode(context=context)
    reference = ReferenceNode(context=context)
    h = Harness(context, observer)
    h.executor.add_node(reference)
    meas = h.pub(JointState, topics.MEASURED_POSITIONS)
    stop, feeding = threading.Event(), threading.Event()
    feeding.set()
    sent = [0]
    spinner = None

    def spin() -> None:  # a running loop: a measurement every 5 ms, the robot held still
        while not stop.is_set():
            if feeding.is_set():
                meas.publish(joint_state(sent[0] * STEP_NS, NAMES, (0.0, 0.05, 0.0)))
                sent[0] += 1
            h.executor.spin_once(timeout_sec=0.005)

    try:
        assert h.spin_until(lambda: meas.get_subscription_count() >= 1)
        time.sleep(0.3)
        spinner = threading.Thread(target=spin, daemon=True)
        spinner.start()
        assert_eventually(lambda: observer._have_estimate)

        # The observer refuses, says why and how; the reference is still reset; exit status 1.
        done = twsbr_reset(ros_env, "twsbr_observer", "twsbr_reference")
        assert done.returncode == 1, done.stdout + done.stderr
        assert "/twsbr_observer/reset: REFUSED: refused: the loop is running" in done.stdout
        assert "twsbr-reset --observer resets it anyway" in done.stdout
        assert "/twsbr_reference/reset: ok" in done.stdout
        assert observer.resets == 0

        # Asked: reset, mid-run.
        done = twsbr_reset(ros_env, "--observer", "twsbr_reference")
        assert done.returncode == 0, done.stdout + done.stderr
        assert "/twsbr_observer/force_reset: ok: observer reset to its initial estimate" in (
            done.stdout)
        assert observer.resets == 1

        # The loop stops: a silent observer may be reset without being asked.
        feeding.clear()
        assert_eventually(lambda: time.monotonic() - observer._last_measurement_wall
                          > RUNNING_WITHIN_S + 0.1)
        done = twsbr_reset(ros_env, "twsbr_observer")
        assert done.returncode == 0, done.stdout + done.stderr
        assert observer.resets == 2
    finally:
        stop.set()
        if spinner is not None:
            spinner.join(timeout=5.0)
        reference.destroy_node()
        h.close()


def assert_eventually(cond, timeout: float = 10.0) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.02)
