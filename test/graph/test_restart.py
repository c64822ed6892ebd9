"""Real time survives a node restart: kill the observer, zero torque; restart + reset, resume.

The observer, reference and controller run as processes on wall time; the test process plays
the robot (measurements at 200 Hz of a robot held at psi = 0.05 rad, stamped with the time
since the start) and watches ``wheel_effort_commands``. The observer is killed with SIGKILL (a
crash), so nothing is said goodbye to: the controller must notice on its own.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from twsbr_bringup.launch import node_commands
from twsbr_common import topics
from twsbr_common.health import DIAGNOSTICS, DIAGNOSTICS_QOS, statuses_named, values_of
from twsbr_common.runtime import DATA_QOS, set_stamp

pytestmark = pytest.mark.ros


ESTIMATE_TIMEOUT_S = 0.5  # the controller's default


#: Fast DDS 2.14's wait in the health check of a shared-memory port that received nothing
#: for a while (``port_wait_timeout_ms``, SharedMemGlobal.hpp): the controller's first send
#: after the silence that follows the kill (its zero command, to this test's port) can sleep
#: that long, holding its participant's send mutex (a clean-clone CI run: the first zero
#: 0.865 s after the last torque, the controller's log saying it latched 0.544 s after its
#: last sample).
SHM_PORT_WAIT_S = 0.333
#: Wall-clock slack on top of the timeout, from the controller's last sample: one watchdog
#: period (50 ms), delivery, and scheduling on a shared, loaded 2-core machine, plus one
#: :data:`SHM_PORT_WAIT_S`.
SLACK_S = 0.3 + SHM_PORT_WAIT_S


#: From the kill: the samples already queued in the graph (it lags by up to about 0.5 s when
#: the machine is loaded) are still processed first.
BACKLOG_S = 0.7


RATE_HZ = 200.0


class Robot(Node):
    """Publishes measurements at RATE_HZ; records commands (wall time) and diagnostics."""

    def __init__(self, context: Context) -> None:
        super().__init__("fake_robot", context=context)
        self.pub = self.create_publisher(JointState, topics.MEASURED_POSITIONS, DATA_QOS)
        self.commands: list[tuple[float, tuple[float, ...]]] = []
        self.estimates: list[float] = []  # wall arrival times
        self.diagnostics: list[DiagnosticArray] = []
        self.create_subscription(
            Float64MultiArray,
            topics.WHEEL_EFFORT_COMMANDS,
            lambda m: self.commands.append((time.monotonic(), tuple(m.data))),
            DATA_QOS,
        )
        self.create_subscription(
            JointState,
            topics.ESTIMATED_STATE,
            lambda m: self.estimates.append(time.monotonic()),
            DATA_QOS,
        )
        self.create_subscription(
            DiagnosticArray, DIAGNOSTICS, self.diagnostics.append, DIAGNOSTICS_QOS
        )

    def run(self, stop: threading.Event) -> None:
        """Measurement loop (its own thread): a robot held still at psi = 0.05 rad."""
        msg = JointState(name=list(topics.COORDINATES), position=[0.0, 0.05, 0.0])
        start = time.monotonic()
        k = 0
        while not stop.is_set():
            set_stamp(msg.header.stamp, round(k * 1e9 / RATE_HZ))
            self.pub.publish(msg)
            k += 1
            time.sleep(max(0.0, start + k / RATE_HZ - time.monotonic()))

    def commands_since(self, t: float) -> list[tuple[float, tuple[float, ...]]]:
        return [c for c in self.commands if c[0] >= t]

    def controller_fault(self) -> str:
        statuses = statuses_named(self.diagnostics, "twsbr_controller")
        return values_of(statuses[-1])["fault"] if statuses else "?"


def wait_for(cond, timeout: float) -> bool:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.02)
    return cond()


def test_observer_crash_zero_torque_then_restart_and_reset_resume(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    args = argparse.Namespace(
        scenario="paper_scenario_1", mode="realtime", duration=None, rate=None, plant=None,
        law=None,
    )  # fmt: skip
    cmds = node_commands(args)
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    robot = Robot(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(robot)
    stop = threading.Event()
    spinner = threading.Thread(
        target=lambda: [executor.spin_once(0.05) for _ in iter(stop.is_set, True)], daemon=True
    )
    spinner.start()
    procs: dict[str, subprocess.Popen[bytes]] = {}
    logs = {}

    def start(name: str) -> None:
        logs[name] = (tmp_path / f"{name}.log").open("ab")
        procs[name] = subprocess.Popen(cmds[name], env=ros_env, stdout=logs[name],
                                       stderr=subprocess.STDOUT)  # fmt: skip

    feeder = threading.Thread(target=robot.run, args=(stop,), daemon=True)
    try:
        for name in ("observer", "reference", "controller"):
            start(name)
        feeder.start()
        # Running: non-zero torque for the tilted robot.
        assert wait_for(lambda: any(any(c[1]) for c in robot.commands), 60.0), "no command"
        time.sleep(1.0)
        assert robot.commands[-1][1] != (0.0, 0.0)

        procs["observer"].send_signal(signal.SIGKILL)
        killed = time.monotonic()
        procs["observer"].wait(timeout=10)
        assert wait_for(lambda: any(c[1] == (0.0, 0.0) for c in robot.commands_since(killed)),
                        ESTIMATE_TIMEOUT_S + SLACK_S + BACKLOG_S + 1.0)  # fmt: skip
        first_zero = next(t for t, c in robot.commands_since(killed) if c == (0.0, 0.0))
        last_torque = max(t for t, c in robot.commands if any(c))
        assert first_zero - last_torque <= ESTIMATE_TIMEOUT_S + SLACK_S
        assert first_zero - killed <= ESTIMATE_TIMEOUT_S + SLACK_S + BACKLOG_S, (
            f"first zero {first_zero - killed:.3f} s after the kill; the last non-zero command "
            f"came {last_torque - killed:.3f} s after it"
        )
        # ... and zero it stays (re-sent every 50 ms while the estimate is missing).
        time.sleep(0.6)
        after = robot.commands_since(first_zero)
        assert len(after) >= 3 and all(c == (0.0, 0.0) for _, c in after)
        assert wait_for(lambda: robot.controller_fault() == "stale_estimate", 3.0)

        # Restart: estimates flow again, but the fault stays latched (zero) until the reset.
        start("observer")
        restarted = time.monotonic()
        assert wait_for(lambda: len([t for t in robot.estimates if t > restarted]) > 100, 60.0)
        time.sleep(0.3)
        latched = robot.commands_since(restarted)
        assert len(latched) >= 3 and all(c == (0.0, 0.0) for _, c in latched)

        # All three nodes: an outage of more than 5 s of sample time (the restart can take
        # that long here) also makes them refuse the jump in stamps until reset.
        reset = subprocess.run(
            [sys.executable, "-m", "twsbr_bringup.reset"],
            env=ros_env, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        # The restarted observer runs healthily: it refuses its reset (exit status 1), the
        # reference and the controller are reset.
        assert reset.returncode == 1, reset.stdout + reset.stderr
        assert "twsbr_observer/reset: REFUSED: refused: the loop is running" in reset.stdout
        assert "twsbr_reference/reset: ok" in reset.stdout
        assert "twsbr_controller/reset: ok: cleared fault: stale_estimate" in reset.stdout
        done = time.monotonic()
        resumed = wait_for(
            lambda: sum(1 for _, c in robot.commands_since(done) if any(c)) > 50, 5.0
        )
        statuses = statuses_named(robot.diagnostics, "twsbr_controller")
        assert resumed, (reset.stdout, values_of(statuses[-1]) if statuses else None)
        assert wait_for(lambda: robot.controller_fault() == "none", 3.0)
        for name, p in procs.items():
            assert p.poll() is None, f"{name} died"
    finally:
        stop.set()
        feeder.join(timeout=2.0) if feeder.is_alive() else None
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {}
        for name, p in procs.items():
            try:
                codes[name] = p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = p.wait()
        spinner.join(timeout=2.0)
        executor.shutdown()
        robot.destroy_node()
        context.try_shutdown()
        for handle in logs.values():
            handle.close()
    assert codes == {"observer": 0, "reference": 0, "controller": 0}, codes
    for name in procs:
        assert b"Traceback" not in (tmp_path / f"{name}.log").read_bytes(), name
