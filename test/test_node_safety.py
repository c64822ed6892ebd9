"""In-process safety behaviour of the nodes: counted rejections, latched fault + reset,
bounded estimates, command clamp and hold timeout, diagnostics."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import pytest
import test_nodes
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from test_nodes import STEP_NS, _joint_state, _spin_until
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from twsbr_bringup import topics
from twsbr_bringup.health import DIAGNOSTICS, DIAGNOSTICS_QOS, statuses_named, values_of
from twsbr_bringup.runtime import DATA_QOS, set_stamp
from twsbr_controller.controller_node import ControllerNode
from twsbr_observer.observer_node import MAX_BUFFERED, ObserverNode
from twsbr_sim.sim_node import SimNode

pytestmark = pytest.mark.ros
NAMES = list(topics.COORDINATES)
context = test_nodes.context  # the fixture: an rclpy context in the test's own domain


class Harness:
    """A node under test plus a probe node, spun by one executor."""

    def __init__(self, context: Context, node: Node) -> None:
        self.node = node
        self.probe = Node("probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self.executor.add_node(self.probe)

    def pub(self, msg_type: type, topic: str):  # noqa: ANN201
        return self.probe.create_publisher(msg_type, topic, DATA_QOS)

    def sub(self, msg_type: type, topic: str, qos=DATA_QOS) -> list:  # noqa: ANN001
        got: list = []
        self.probe.create_subscription(msg_type, topic, got.append, qos)
        return got

    def spin_until(self, cond: Callable[[], bool], timeout: float = 10.0) -> bool:
        return _spin_until(self.executor, cond, timeout)

    def call_reset(self, node_name: str) -> Trigger.Response:
        client = self.probe.create_client(Trigger, f"/{node_name}/reset")
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        assert self.spin_until(future.done)
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


def reference(ns: int) -> JointTrajectory:
    msg = JointTrajectory(joint_names=NAMES, points=[JointTrajectoryPoint(
        positions=[0.0] * 3, velocities=[0.0] * 3, accelerations=[0.0] * 3)])  # fmt: skip
    set_stamp(msg.header.stamp, ns)
    return msg


def test_controller_counts_garbage_latches_on_invalid_and_fallen_estimates_and_resets(
    context: Context,
) -> None:
    node = ControllerNode(
        context=context,
        parameter_overrides=[
            Parameter("use_sim_time", value=True),
            Parameter("diagnostics_period", value=0.2),
        ],
    )
    h = Harness(context, node)
    try:
        efforts = h.sub(JointState, topics.CONTROL_EFFORT)
        diagnostics = h.sub(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        est, slope, ref = (
            h.pub(JointState, topics.ESTIMATED_STATE),
            h.pub(JointState, topics.ESTIMATED_SLOPE),
            h.pub(JointTrajectory, topics.REFERENCE),
        )
        assert h.spin_until(
            lambda: (
                min(p.get_subscription_count() for p in (est, slope, ref)) >= 1
                and h.probe.count_publishers(topics.CONTROL_EFFORT) >= 1
            )
        )
        time.sleep(0.3)

        def sample(k: int, psi: float = 0.1, alpha: float = 0.0) -> None:
            ns = k * STEP_NS
            est.publish(_joint_state(ns, NAMES, (0.0, psi, 0.0), (0.0, 0.0, 0.0)))
            slope.publish(_joint_state(ns, ["alpha"], (alpha,), effort=(1.0,)))
            ref.publish(reference(ns))

        sample(0)
        assert h.spin_until(lambda: len(efforts) >= 1)
        assert any(efforts[-1].effort)  # psi = 0.1 rad off the reference: a real torque
        # Garbage of every kind: rejected, counted, nothing computed, no fault.
        est.publish(_joint_state(STEP_NS, NAMES, (0.0, 0.0), (0.0,) * 4))  # 2 + 4: split
        est.publish(_joint_state(STEP_NS, ["a", "b", "c"], (0.0,) * 3, (0.0,) * 3))
        est.publish(_joint_state(0, NAMES, (0.0,) * 3, (0.0,) * 3))  # repeat: allowed
        est.publish(_joint_state(10**15, NAMES, (0.0,) * 3, (0.0,) * 3))  # far future
        slope.publish(_joint_state(STEP_NS, ["alpha"], ()))
        ref.publish(JointTrajectory(joint_names=NAMES))  # no point
        check = node._state_check
        assert h.spin_until(lambda: node._reference_check.rejected_total >= 1)
        assert h.spin_until(lambda: check.rejected_total >= 3)
        assert dict(check.rejected) == {"length": 1, "names": 1, "stamp_jump": 1}
        assert node._slope_check.rejected == {"length": 1}
        assert not node.supervisor.latch.active

        # A NaN estimate: latched; the next (valid) sample is answered with zero torque.
        est.publish(_joint_state(STEP_NS, NAMES, (0.0, math.nan, 0.0), (0.0,) * 3))
        assert h.spin_until(lambda: node.supervisor.latch.active)
        assert node.supervisor.latch.reason == "invalid_estimate"
        n = len(efforts)
        sample(1)
        assert h.spin_until(lambda: len(efforts) > n)
        assert list(efforts[-1].effort) == [0.0, 0.0, 0.0, 0.0]
        assert h.spin_until(
            lambda: any(
                s.level == DiagnosticStatus.ERROR and values_of(s)["fault"] == "invalid_estimate"
                for s in statuses_named(diagnostics, "twsbr_controller")
            )
        )
        status = statuses_named(diagnostics, "twsbr_controller")[-1]
        assert values_of(status)["estimated_state.rejected.non_finite"] == "1"

        response = h.call_reset("twsbr_controller")
        assert response.success and "invalid_estimate" in response.message
        n = len(efforts)
        sample(2)
        assert h.spin_until(lambda: len(efforts) > n)
        assert any(efforts[-1].effort)

        # Fallen: zero torque, and a reset is refused while the estimate says so.
        n = len(efforts)
        sample(3, psi=1.3)
        assert h.spin_until(lambda: len(efforts) > n)
        assert list(efforts[-1].effort) == [0.0] * 4 and node.supervisor.latch.reason == "fallen"
        response = h.call_reset("twsbr_controller")
        assert not response.success and "refused" in response.message
        # The robot is stood up and the simulator restarted: its stamps begin again at 0.
        # The refused reset forgot the stamp order, so the upright estimates get through,
        # still answered with zero torque, and the next reset succeeds.
        n = len(efforts)
        sample(0, psi=0.05)
        assert h.spin_until(lambda: len(efforts) > n)
        assert list(efforts[-1].effort) == [0.0] * 4 and node.supervisor.latch.active
        response = h.call_reset("twsbr_controller")
        assert response.success, response.message
        n = len(efforts)
        sample(1, psi=0.05)
        assert h.spin_until(lambda: len(efforts) > n)
        assert any(efforts[-1].effort)
    finally:
        h.close()


def test_observer_keeps_estimates_bounded_and_counts_bad_measurements(context: Context) -> None:
    node = ObserverNode(context=context)  # wall time: the latest command is used
    h = Harness(context, node)
    try:
        states = h.sub(JointState, topics.ESTIMATED_STATE)
        meas = h.pub(JointState, topics.MEASURED_POSITIONS)
        assert h.spin_until(
            lambda: (
                meas.get_subscription_count() >= 1
                and h.probe.count_publishers(topics.ESTIMATED_STATE) >= 1
            )
        )
        time.sleep(0.3)
        for k in range(3):
            meas.publish(_joint_state(k * STEP_NS, NAMES, (0.0, 0.05, 0.0)))
        assert h.spin_until(lambda: len(states) >= 3)
        # Bad measurements: counted, no estimate.
        meas.publish(_joint_state(3 * STEP_NS, NAMES, (0.0, math.inf, 0.0)))
        meas.publish(_joint_state(3 * STEP_NS, NAMES, (0.0, 50.0, 0.0)))  # |psi| > pi
        meas.publish(_joint_state(1 * STEP_NS, NAMES, (0.0, 0.05, 0.0)))  # backwards
        check = node._measurement_check
        assert h.spin_until(lambda: check.rejected_total >= 3)
        assert dict(check.rejected) == {"non_finite": 1, "magnitude": 1, "stamp_order": 1}
        # A valid but violent jump (900 m in 5 ms): the high-gain estimate of x' would leave
        # its bounds, so the observer restarts from its initial estimate instead.
        meas.publish(_joint_state(3 * STEP_NS, NAMES, (900.0, 0.05, 0.0)))
        assert h.spin_until(lambda: len(states) >= 4)
        assert node.estimate_resets == 1 and node.dropouts.degraded
        velocity = states[-1].velocity
        assert all(math.isfinite(v) and abs(v) < 100.0 for v in velocity), list(velocity)
        # ... and it goes on from there.
        meas.publish(_joint_state(4 * STEP_NS, NAMES, (900.0, 0.05, 0.0)))
        assert h.spin_until(lambda: len(states) >= 5)
        # A dropout of 20 samples is counted.
        meas.publish(_joint_state(25 * STEP_NS, NAMES, (900.0, 0.05, 0.0)))
        assert h.spin_until(lambda: len(states) >= 6)
        assert node.dropouts.missing == 20
        response = h.call_reset("twsbr_observer")
        assert response.success and node.resets == 1
        meas.publish(_joint_state(0, NAMES, (0.0, 0.05, 0.0)))  # any stamp after a reset
        assert h.spin_until(lambda: len(states) >= 7)
    finally:
        h.close()


def test_observer_buffers_stay_bounded_under_a_flood_of_plausible_messages(
    context: Context,
) -> None:
    """Lockstep: measurements wait for their commands; neither queue grows without bound."""
    node = ObserverNode(context=context, parameter_overrides=[
        Parameter("use_sim_time", value=True)])  # fmt: skip
    h = Harness(context, node)
    try:
        meas = h.pub(JointState, topics.MEASURED_POSITIONS)
        control = h.pub(JointState, topics.CONTROL_EFFORT)
        assert h.spin_until(
            lambda: min(p.get_subscription_count() for p in (meas, control)) >= 1
        )
        time.sleep(0.3)
        flood = 3 * MAX_BUFFERED
        for k in range(flood):  # commands 1 us apart, for samples never measured
            msg = _joint_state(k * 1000 + 1, ["psi", "delta"], (), effort=(0.0,) * 4)
            control.publish(msg)
        for k in range(flood):  # measurements whose commands never come
            meas.publish(_joint_state(k * STEP_NS, NAMES, (0.0, 0.05, 0.0)))
        check = node._measurement_check
        assert h.spin_until(lambda: check.accepted + check.rejected_total >= flood)
        assert h.spin_until(lambda: node._control_check.accepted >= flood)
        assert len(node._controls) <= MAX_BUFFERED
        assert len(node._pending) <= MAX_BUFFERED
        assert check.rejected.get("queue_full", 0) >= 1
    finally:
        h.close()


def test_sim_clamps_over_limit_commands_rejects_garbage_and_zeroes_after_hold_timeout(
    context: Context,
) -> None:
    node = SimNode(
        context=context,
        parameter_overrides=[
            Parameter("mode", value="realtime"),
            Parameter("wait_for_graph", value=False),
            Parameter("exit_at_end", value=False),
            Parameter("torque_limit", value=20.0),
            Parameter("hold_timeout", value=0.3),
        ],
    )
    h = Harness(context, node)
    try:
        cmd = h.pub(Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS)
        assert h.spin_until(lambda: cmd.get_subscription_count() >= 1 and node.k > 0)
        cmd.publish(Float64MultiArray(data=[35.0, -3.0]))
        assert h.spin_until(lambda: node._held != (0.0, 0.0))
        assert node._held == (20.0, -3.0) and node._limited.count == 1
        for bad in ([math.nan, 0.0], [1.0, 2.0, 3.0], [1e9, 0.0]):
            cmd.publish(Float64MultiArray(data=bad))
        assert h.spin_until(lambda: node._command_check.rejected_total >= 3)
        assert dict(node._command_check.rejected) == {
            "non_finite": 1, "length": 1, "magnitude": 1
        }  # fmt: skip
        assert node._held == (20.0, -3.0)
        assert h.spin_until(lambda: node._held == (0.0, 0.0), timeout=2.0)  # hold timeout
        assert node.hold_timeouts == 1 and node.max_applied == 20.0
    finally:
        h.close()


def test_adapter_clamps_and_counts_commands_one_to_one(context: Context) -> None:
    from twsbr_ros2_control.adapter_node import AdapterNode

    node = AdapterNode(
        context=context,
        parameter_overrides=[
            Parameter("effort_controller", value="wheels"),
            Parameter("torque_limit", value=20.0),
        ],
    )
    h = Harness(context, node)
    try:
        out = h.sub(Float64MultiArray, "/wheels/commands")
        cmd = h.pub(Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS)
        assert h.spin_until(
            lambda: (
                cmd.get_subscription_count() >= 1
                and h.probe.count_publishers("/wheels/commands") >= 1
            )
        )
        time.sleep(0.3)
        for data in ([35.0, -3.0], [math.inf, 0.0], [1.0], [5.0, 6.0]):
            cmd.publish(Float64MultiArray(data=data))
        assert h.spin_until(lambda: len(out) >= 4)
        # one output per command (lockstep pairs them by count); invalid ones as zeros
        assert [list(m.data) for m in out] == [[20.0, -3.0], [0.0, 0.0], [0.0, 0.0], [5.0, 6.0]]
        assert node._limited.count == 1
        assert dict(node._command_check.rejected) == {"non_finite": 1, "length": 1}
    finally:
        h.close()
