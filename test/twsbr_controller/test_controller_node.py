"""In-process safety behaviour of the nodes: counted rejections, latched fault + reset,
bounded estimates, command clamp and hold timeout, diagnostics.

In-process node tests: parameter validation and message handling of the four nodes.
"""

from __future__ import annotations

import dataclasses
import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from twsbr_common import topics
from twsbr_common.health import DIAGNOSTICS, DIAGNOSTICS_QOS, statuses_named, values_of
from twsbr_common.runtime import DATA_QOS, set_stamp
from twsbr_controller.controller_node import ControllerNode
from twsbr_core.loop import build_controller
from twsbr_core.params import ConfigError
from twsbr_core.reference import ReferenceSample
from twsbr_core.scenario import load_scenario
from twsbr_testing.nodes import NAMES, STEP_NS, Harness, joint_state, spin_until

pytestmark = pytest.mark.ros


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
            est.publish(joint_state(ns, NAMES, (0.0, psi, 0.0), (0.0, 0.0, 0.0)))
            slope.publish(joint_state(ns, ["alpha"], (alpha,), effort=(1.0,)))
            ref.publish(reference(ns))

        sample(0)
        assert h.spin_until(lambda: len(efforts) >= 1)
        assert any(efforts[-1].effort)  # psi = 0.1 rad off the reference: a real torque
        # Garbage of every kind: rejected, counted, nothing computed, no fault.
        est.publish(joint_state(STEP_NS, NAMES, (0.0, 0.0), (0.0,) * 4))  # 2 + 4: split
        est.publish(joint_state(STEP_NS, ["a", "b", "c"], (0.0,) * 3, (0.0,) * 3))
        est.publish(joint_state(0, NAMES, (0.0,) * 3, (0.0,) * 3))  # repeat: allowed
        est.publish(joint_state(10**15, NAMES, (0.0,) * 3, (0.0,) * 3))  # far future
        slope.publish(joint_state(STEP_NS, ["alpha"], ()))
        ref.publish(JointTrajectory(joint_names=NAMES))  # no point
        check = node._state_check
        assert h.spin_until(lambda: node._reference_check.rejected_total >= 1)
        assert h.spin_until(lambda: check.rejected_total >= 3)
        assert dict(check.rejected) == {"length": 1, "names": 1, "stamp_jump": 1}
        assert node._slope_check.rejected == {"length": 1}
        assert not node.supervisor.latch.active

        # A NaN estimate: latched; the next (valid) sample is answered with zero torque.
        est.publish(joint_state(STEP_NS, NAMES, (0.0, math.nan, 0.0), (0.0,) * 3))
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


def test_controller_rejects_unknown_law(context: Context) -> None:
    with pytest.raises(ConfigError, match='law'):
        ControllerNode(context=context, parameter_overrides=[Parameter('control.law', value='pid')])


def test_controller_split_order_and_limit_on_the_wire(context: Context) -> None:
    joints = ['right_wheel_joint', 'left_wheel_joint']  # reversed: data = [C_R, C_L]
    limit = 20.0  # clips C_L only: C_L = 40 N m requested, C_R = -4.3 N m
    node = ControllerNode(context=context, parameter_overrides=[
        Parameter('wheel_joints', value=joints), Parameter('control.torque_limit', value=limit)])
    probe = Node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    wheels: list[Float64MultiArray] = []
    efforts: list[JointState] = []
    sliding: list[JointState] = []
    try:
        probe.create_subscription(Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS,
                                  wheels.append, DATA_QOS)
        probe.create_subscription(JointState, topics.CONTROL_EFFORT, efforts.append, DATA_QOS)
        probe.create_subscription(JointState, topics.SLIDING_VARIABLES, sliding.append,
                                  DATA_QOS)
        est_pub = probe.create_publisher(JointState, topics.ESTIMATED_STATE, DATA_QOS)
        slope_pub = probe.create_publisher(JointState, topics.ESTIMATED_SLOPE, DATA_QOS)
        ref_pub = probe.create_publisher(JointTrajectory, topics.REFERENCE, DATA_QOS)
        assert spin_until(executor, lambda: min(p.get_subscription_count()
                                                 for p in (est_pub, slope_pub, ref_pub)) >= 1
                           and probe.count_publishers(topics.CONTROL_EFFORT) >= 1)
        time.sleep(0.3)
        ns = 3 * STEP_NS
        state = (0.01, 0.0, 0.3, 0.0, 0.0, 0.0)
        est_pub.publish(joint_state(ns, list(topics.COORDINATES), state[:3], state[3:]))
        ref = ReferenceSample(ns / 1e9, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        traj = JointTrajectory(joint_names=list(topics.COORDINATES), points=[
            JointTrajectoryPoint(positions=list(ref.as_rows()[0]),
                                 velocities=list(ref.as_rows()[1]),
                                 accelerations=list(ref.as_rows()[2]))])
        set_stamp(traj.header.stamp, ns)
        ref_pub.publish(traj)
        spin_until(executor, lambda: bool(efforts), timeout=0.5)
        assert not efforts, 'must wait for the slope estimate of the same stamp'
        slope_pub.publish(joint_state(ns, ['alpha'], (0.0,), effort=(1.0,)))
        assert spin_until(executor, lambda: wheels and efforts and sliding)

        scenario = load_scenario('paper_scenario_1')
        # The node's limit was overridden; compare against the core with the same limit.
        core = build_controller(dataclasses.replace(
            scenario, controller=dataclasses.replace(scenario.controller, torque_limit=limit)))
        expected = core.compute(state, 0.0, ref)
        assert expected.saturated and expected.c_left != expected.c_right
        c_psi, c_delta, c_left, c_right = efforts[0].effort
        assert list(efforts[0].name) == ['psi', 'delta', 'left_wheel_joint', 'right_wheel_joint']
        assert (c_psi, c_delta, c_left, c_right) == (
            expected.c_psi, expected.c_delta, expected.c_left, expected.c_right)
        assert math.isclose(c_left, c_psi - c_delta, abs_tol=1e-12)
        assert math.isclose(c_right, c_psi + c_delta, abs_tol=1e-12)
        assert max(abs(c_left), abs(c_right)) <= limit
        assert list(wheels[-1].data) == [c_right, c_left]  # wheel_joints order
        assert tuple(sliding[0].position) == expected.sliding
        assert list(sliding[0].name) == [f's_{i}' for i in range(len(expected.sliding))]
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_controller_follows_a_restarted_driver_and_clears_only_the_stale_fault(
    context: Context,
) -> None:
    """Wall time: the driver dies (no sample for estimate_timeout: stale_estimate, zero torque)
    and comes back stamping from 0: the controller starts over on the new time base and
    commands again without a reset. Any other fault stays latched across a restart."""
    node = ControllerNode(context=context)
    h = Harness(context, node)
    try:
        efforts = h.sub(JointState, topics.CONTROL_EFFORT)
        est, slope, ref = (
            h.pub(JointState, topics.ESTIMATED_STATE),
            h.pub(JointState, topics.ESTIMATED_SLOPE),
            h.pub(JointTrajectory, topics.REFERENCE),
        )
        assert h.spin_until(lambda: min(p.get_subscription_count() for p in (est, slope, ref))
                            >= 1 and h.probe.count_publishers(topics.CONTROL_EFFORT) >= 1)
        time.sleep(0.3)

        def sample(ns: int, psi: float = 0.1) -> None:
            n = len(efforts)
            est.publish(joint_state(ns, NAMES, (0.0, psi, 0.0), (0.0, 0.0, 0.0)))
            slope.publish(joint_state(ns, ["alpha"], (0.0,), effort=(1.0,)))
            ref.publish(reference(ns))
            assert h.spin_until(lambda: len(efforts) > n)

        base = 4_000_000_000
        for k in range(3):
            sample(base + k * STEP_NS)
        assert any(efforts[-1].effort)
        assert h.spin_until(lambda: node.supervisor.latch.reason == "stale_estimate", 3.0)
        sample(base + 3 * STEP_NS)  # the latched fault: zero torque
        assert list(efforts[-1].effort) == [0.0] * 4
        # The driver's sample 0 after the silence: a new time base, the fault cleared.
        time.sleep(0.4)
        sample(0)
        assert any(efforts[-1].effort) and efforts[-1].header.stamp.sec == 0
        assert node.time_base_restarts == 1 and not node.supervisor.latch.active
        sample(STEP_NS)
        assert any(efforts[-1].effort)
        assert all(c.rejected_total == 0 for c in (node._state_check, node._slope_check,
                                                   node._reference_check))
        # An invalid estimate latches; a later restart does not clear that.
        est.publish(joint_state(2 * STEP_NS, NAMES, (0.0, math.nan, 0.0), (0.0,) * 3))
        assert h.spin_until(lambda: node.supervisor.latch.reason == "invalid_estimate")
        time.sleep(0.4)
        sample(base)  # forward again: not a restart
        time.sleep(0.4)
        sample(0)
        assert node.time_base_restarts == 2
        assert node.supervisor.latch.reason == "invalid_estimate"
        assert list(efforts[-1].effort) == [0.0] * 4
    finally:
        h.close()
