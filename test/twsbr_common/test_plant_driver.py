"""The plant-driver base on ROS (twsbr_common.plant_driver), with a fake plant."""

from __future__ import annotations

import time

import pytest
from rclpy.context import Context
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from twsbr_common import topics
from twsbr_common.driver_logic import Phase
from twsbr_common.plant_driver import DriverSettings, PlantDriver
from twsbr_common.qos import CLOCK_QOS
from twsbr_common.runtime import set_stamp, stamp_ns
from twsbr_testing.nodes import STEP_NS, Harness, joint_state

pytestmark = pytest.mark.ros

PERIOD = STEP_NS * 1e-9


class FakePlant(PlantDriver):
    """Integrates nothing: records each step; measures x = t."""

    def __init__(self, context: Context, **settings: object) -> None:
        super().__init__('fake_plant', context=context)
        self.steps: list[tuple[float, float, tuple[float, float]]] = []  # (t, dt, command)
        self.links_ok = True
        self._msg = JointState(name=list(topics.COORDINATES))
        self._pub = self.create_publisher(JointState, topics.MEASURED_POSITIONS, 10)
        base = dict(mode='lockstep', step_ns=STEP_NS, n_samples=4, exit_at_end=True,
                    command_timeout=0.3, wait_for_graph=True, wait_for_monitor=False,
                    stamped_commands=True, wheel_joints=('left_wheel_joint', 'right_wheel_joint'),
                    grace=0.0)
        base.update(settings)
        self.init_driver(DriverSettings(**base))  # type: ignore[arg-type]

    def measure(self) -> None:
        set_stamp(self._msg.header.stamp, self.k_ns)
        self._msg.position = [self.t, 0.0, 0.0]

    def publish_measurement(self) -> None:
        self._pub.publish(self._msg)

    def integrate(self, t: float, dt: float, command: tuple[float, float]) -> None:
        self.steps.append((t, dt, command))

    def fallen(self) -> bool:
        return False

    def pitch(self) -> float:
        return 0.0

    def graph_links(self) -> list[tuple[str, bool]]:
        return [('the fake loop (ready)', self.links_ok)]


def effort_msg(ns: int, c_left: float, c_right: float) -> JointState:
    return joint_state(ns, ['psi', 'delta', 'l', 'r'], effort=[0.0, 0.0, c_left, c_right])


def wait_for_subscribers(h: Harness, *pubs) -> None:  # noqa: ANN002
    assert h.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs))
    time.sleep(0.2)


def test_lockstep_steps_once_per_stamped_command_with_clock_and_effort_truth(context: Context):
    node = FakePlant(context)
    h = Harness(context, node)
    try:
        effort = h.pub(JointState, topics.CONTROL_EFFORT)
        clocks = h.sub(ClockMsg, topics.CLOCK, CLOCK_QOS)
        truth = h.sub(JointState, topics.GROUND_TRUTH_EFFORT)
        measured: list[int] = []

        def answer(msg: JointState) -> None:  # the loop: one command per sample, stamped
            ns = stamp_ns(msg.header.stamp)
            measured.append(ns)
            effort.publish(effort_msg(ns + STEP_NS, 9.0, 9.0))  # another sample's: ignored
            effort.publish(effort_msg(ns, ns / STEP_NS, -1.0))

        h.probe.create_subscription(JointState, topics.MEASURED_POSITIONS, answer, 10)
        wait_for_subscribers(h, effort)
        assert h.spin_until(node.done.done)
        assert node.done.result() == 0 and node.finished and not node.fell
        assert [c for _, _, c in node.steps] == [(0.0, -1.0), (1.0, -1.0), (2.0, -1.0)]
        assert [t for t, _, _ in node.steps] == [0.0, PERIOD, 2 * PERIOD]
        assert h.spin_until(lambda: len(truth) >= 3 and len(clocks) >= 4)
        assert [stamp_ns(m.header.stamp) for m in truth] == [0, STEP_NS, 2 * STEP_NS]
        assert [list(m.effort) for m in truth] == [[0.0, -1.0], [1.0, -1.0], [2.0, -1.0]]
        assert [stamp_ns(c.clock) for c in clocks[-4:]] == [k * STEP_NS for k in range(4)]
        assert sorted(set(measured)) == [k * STEP_NS for k in range(4)]
    finally:
        h.close()


def test_lockstep_republishes_a_sample_without_command(context: Context):
    node = FakePlant(context, command_timeout=0.2)
    h = Harness(context, node)
    try:
        measured = h.sub(JointState, topics.MEASURED_POSITIONS)
        assert h.spin_until(lambda: len(measured) >= 3, timeout=5.0)
        assert {stamp_ns(m.header.stamp) for m in measured} == {0}
        assert node.k == 0 and not node.steps and node.logic.phase is Phase.PRIMING
    finally:
        h.close()


def test_unstamped_lockstep_commands_step_by_count(context: Context):
    node = FakePlant(context, stamped_commands=False)
    h = Harness(context, node)
    try:
        assert h.spin_until(lambda: node.logic.phase is Phase.PRIMING)
        for k in range(3):
            node.command_received((float(k), 0.5))
        assert not node.done.done() and node.k == 3
        node.command_received((3.0, 0.5))  # the last sample's command ends the run
        assert node.done.done() and [c for _, _, c in node.steps] == [
            (0.0, 0.5), (1.0, 0.5), (2.0, 0.5)]
    finally:
        h.close()


def test_barrier_waits_for_the_graph(context: Context):
    node = FakePlant(context, grace=0.3)
    node.links_ok = False
    h = Harness(context, node)
    try:
        measured = h.sub(JointState, topics.MEASURED_POSITIONS)
        h.spin_until(lambda: False, timeout=1.0)
        assert not measured and node.logic.phase is Phase.WAITING
        node.links_ok = True
        started = time.monotonic()
        assert h.spin_until(lambda: len(measured) >= 1)
        assert time.monotonic() - started >= 0.3  # the grace
    finally:
        h.close()


def test_realtime_holds_until_the_answer_then_a_command_then_zero_after_hold_timeout(
    context: Context,
):
    node = FakePlant(context, mode='realtime', n_samples=10_000, hold_timeout=0.3,
                     exit_at_end=False)
    h = Harness(context, node)
    try:
        measured = h.sub(JointState, topics.MEASURED_POSITIONS)
        effort = h.pub(JointState, topics.CONTROL_EFFORT)
        truth = h.sub(JointState, topics.GROUND_TRUTH_EFFORT)
        wait_for_subscribers(h, effort)
        assert h.spin_until(lambda: len(measured) >= 3)  # sample 0, republished
        node.command_received((5.0, 5.0))  # a command alone is not the loop
        effort.publish(effort_msg(STEP_NS, 1.0, 1.0))  # an answer, but not for sample 0
        h.spin_until(lambda: False, timeout=0.5)
        assert not node.steps and not truth and node.logic.phase is Phase.PRIMING
        assert {stamp_ns(m.header.stamp) for m in measured} == {0}
        assert 'control_effort stamped for sample 0' in node.driver_values()['waiting_for']
        effort.publish(effort_msg(0, 2.0, 3.0))
        assert h.spin_until(lambda: node.logic.answered)
        h.spin_until(lambda: False, timeout=0.3)
        assert not node.steps  # still waiting for a command after the answer
        node.command_received((2.0, 3.0))
        assert h.spin_until(lambda: len(node.steps) >= 5)
        assert node.steps[0] == (0.0, PERIOD, (2.0, 3.0))
        assert h.spin_until(lambda: len(truth) >= 1)
        assert stamp_ns(truth[0].header.stamp) == 0 and list(truth[0].effort) == [2.0, 3.0]
        assert node._answer_sub is None  # no control_effort callbacks while running
        # No command for hold_timeout: zero torque (once per outage).
        assert h.spin_until(lambda: node.steps[-1][2] == (0.0, 0.0), timeout=2.0)
        assert node.hold_timeouts == 1 and node.max_applied == 3.0
        assert all(c == (2.0, 3.0) for _, _, c in node.steps if c != (0.0, 0.0))
    finally:
        h.close()
