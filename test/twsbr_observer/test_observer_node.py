"""In-process safety behaviour of the nodes: counted rejections, latched fault + reset,
bounded estimates, command clamp and hold timeout, diagnostics.

In-process node tests: parameter validation and message handling of the four nodes.
"""

from __future__ import annotations

import math
import time

import pytest
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from twsbr_common import topics
from twsbr_common.recovery import RUNNING_WITHIN_S
from twsbr_common.runtime import DATA_QOS
from twsbr_core.loop import build_observer
from twsbr_core.scenario import load_scenario
from twsbr_observer.observer_node import MAX_BUFFERED, ObserverNode
from twsbr_testing.nodes import NAMES, STEP_NS, Harness, joint_state, spin_until

pytestmark = pytest.mark.ros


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
            meas.publish(joint_state(k * STEP_NS, NAMES, (0.0, 0.05, 0.0)))
        assert h.spin_until(lambda: len(states) >= 3)
        # Bad measurements: counted, no estimate.
        meas.publish(joint_state(3 * STEP_NS, NAMES, (0.0, math.inf, 0.0)))
        meas.publish(joint_state(3 * STEP_NS, NAMES, (0.0, 50.0, 0.0)))  # |psi| > pi
        meas.publish(joint_state(1 * STEP_NS, NAMES, (0.0, 0.05, 0.0)))  # backwards
        check = node._measurement_check
        assert h.spin_until(lambda: check.rejected_total >= 3)
        assert dict(check.rejected) == {"non_finite": 1, "magnitude": 1, "stamp_order": 1}
        # A valid but violent jump (900 m in 5 ms): the high-gain estimate of x' would leave
        # its bounds, so the observer restarts from its initial estimate instead.
        meas.publish(joint_state(3 * STEP_NS, NAMES, (900.0, 0.05, 0.0)))
        assert h.spin_until(lambda: len(states) >= 4)
        assert node.estimate_resets == 1 and node.dropouts.degraded
        velocity = states[-1].velocity
        assert all(math.isfinite(v) and abs(v) < 100.0 for v in velocity), list(velocity)
        # ... and it goes on from there.
        meas.publish(joint_state(4 * STEP_NS, NAMES, (900.0, 0.05, 0.0)))
        assert h.spin_until(lambda: len(states) >= 5)
        # A dropout of 20 samples is counted.
        meas.publish(joint_state(25 * STEP_NS, NAMES, (900.0, 0.05, 0.0)))
        assert h.spin_until(lambda: len(states) >= 6)
        assert node.dropouts.missing == 20
        response = h.call_reset("twsbr_observer")
        assert response.success and node.resets == 1
        meas.publish(joint_state(0, NAMES, (0.0, 0.05, 0.0)))  # any stamp after a reset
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
            msg = joint_state(k * 1000 + 1, ["psi", "delta"], (), effort=(0.0,) * 4)
            control.publish(msg)
        for k in range(flood):  # measurements whose commands never come
            meas.publish(joint_state(k * STEP_NS, NAMES, (0.0, 0.05, 0.0)))
        check = node._measurement_check
        assert h.spin_until(lambda: check.accepted + check.rejected_total >= flood)
        assert h.spin_until(lambda: node._control_check.accepted >= flood)
        assert len(node._controls) <= MAX_BUFFERED
        assert len(node._pending) <= MAX_BUFFERED
        assert check.rejected.get("queue_full", 0) >= 1
    finally:
        h.close()


# ----------------------------------------------------------------------------------------
# Parameter validation.
def test_observer_rejects_nonpositive_theta(context: Context) -> None:
    with pytest.raises(Exception, match='theta'):
        ObserverNode(context=context, parameter_overrides=[Parameter('observer.theta', value=-1.0)])


# ----------------------------------------------------------------------------------------
# Message handling.
def test_observer_waits_for_command_and_matches_core(context: Context) -> None:
    node = ObserverNode(context=context,
                        parameter_overrides=[Parameter('use_sim_time', value=True)])
    probe = Node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    got: list[JointState] = []
    slopes: list[JointState] = []
    try:
        probe.create_subscription(JointState, topics.ESTIMATED_STATE, got.append, DATA_QOS)
        probe.create_subscription(JointState, topics.ESTIMATED_SLOPE, slopes.append, DATA_QOS)
        meas = probe.create_publisher(JointState, topics.MEASURED_POSITIONS, DATA_QOS)
        effort = probe.create_publisher(JointState, topics.CONTROL_EFFORT, DATA_QOS)
        assert spin_until(executor, lambda: meas.get_subscription_count() >= 1
                           and effort.get_subscription_count() >= 1
                           and probe.count_publishers(topics.ESTIMATED_SLOPE) >= 1)
        time.sleep(0.3)
        names = list(topics.COORDINATES)
        y0, y1 = (0.0, 0.5, 0.0), (0.001, 0.49, 0.0005)
        meas.publish(joint_state(0, names, y0))
        assert spin_until(executor, lambda: len(got) >= 1 and len(slopes) >= 1)
        meas.publish(joint_state(STEP_NS, names, y1))
        spin_until(executor, lambda: len(got) >= 2, timeout=0.5)
        assert len(got) == 1, 'measurement 1 must wait for the command stamped t_0'
        effort.publish(joint_state(0, ['psi', 'delta', *topics.DEFAULT_WHEEL_JOINTS],
                                    effort=(1.5, 0.2, 1.3, 1.7)))
        assert spin_until(executor, lambda: len(got) >= 2 and len(slopes) >= 2)

        ref = build_observer(load_scenario('paper_scenario_1'))
        ref.update(0.0, y0, (0.0, 0.0))
        expected = ref.update(STEP_NS / 1e9, y1, (1.5, 0.2))
        est = got[1]
        assert est.header.stamp.nanosec == STEP_NS
        assert list(est.name) == names
        assert tuple(est.position) + tuple(est.velocity) == expected.state
        assert slopes[1].position[0] == expected.alpha
        assert slopes[1].effort[0] == expected.adaptation_gain
        # A resend of measurement 1 republishes the same estimate.
        meas.publish(joint_state(STEP_NS, names, y1))
        assert spin_until(executor, lambda: len(got) >= 3)
        assert tuple(got[2].position) == tuple(est.position)
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()


@pytest.mark.parametrize(("rate", "gaps"), [(100.0, 0), (None, 9)])
def test_dropouts_are_counted_at_the_overridden_rate(
    context: Context, rate: float | None, gaps: int
) -> None:
    """Issue 12's defect: the dropout monitor used the scenario's 200 Hz whatever ``rate``
    said, so at 100 Hz every sample looked like a gap. With ``rate`` set it is sized from it."""
    overrides = [] if rate is None else [Parameter("rate", value=rate)]
    node = ObserverNode(context=context, parameter_overrides=overrides)
    h = Harness(context, node)
    try:
        states = h.sub(JointState, topics.ESTIMATED_STATE)
        meas = h.pub(JointState, topics.MEASURED_POSITIONS)
        assert h.spin_until(lambda: meas.get_subscription_count() >= 1)
        time.sleep(0.3)
        for k in range(10):  # 100 Hz: 10 ms apart
            meas.publish(joint_state(k * 2 * STEP_NS, NAMES, (0.0, 0.05, 0.0)))
        assert h.spin_until(lambda: len(states) >= 10)
        assert node.dropouts.gaps == gaps
        assert node.dropouts.missing == gaps  # one 5 ms sample "missing" per 10 ms gap
    finally:
        h.close()


def test_observer_follows_a_restarted_driver_and_refuses_a_reset_mid_run(
    context: Context,
) -> None:
    """A measurement stamped far back after a silence re-initialises the observer (counted,
    nothing rejected); the same stamp while the stream is alive is rejected. ``~/reset`` is
    refused while measurements flow, ``~/force_reset`` is not; once silent, reset works."""
    node = ObserverNode(context=context)  # wall time
    h = Harness(context, node)
    try:
        states = h.sub(JointState, topics.ESTIMATED_STATE)
        meas = h.pub(JointState, topics.MEASURED_POSITIONS)
        assert h.spin_until(lambda: meas.get_subscription_count() >= 1
                            and h.probe.count_publishers(topics.ESTIMATED_STATE) >= 1)
        time.sleep(0.3)
        base = 3_000_000_000  # the old run at t = 3 s
        for k in range(3):
            meas.publish(joint_state(base + k * STEP_NS, NAMES, (0.0, 0.05, 0.0)))
        assert h.spin_until(lambda: len(states) >= 3)
        # Alive: a stray stamped t = 0 is rejected (stamp_order), no restart.
        meas.publish(joint_state(0, NAMES, (0.0, 0.05, 0.0)))
        check = node._measurement_check
        assert h.spin_until(lambda: check.rejected_total >= 1)
        assert dict(check.rejected) == {"stamp_order": 1} and len(states) == 3
        # Running and healthy: the reset is refused, and says how to force it.
        response = h.call_reset("twsbr_observer")
        assert not response.success and "--observer" in response.message
        assert node.resets == 0
        # The driver dies and comes back: 0.5 s of silence, then its sample 0 and 1, with a
        # garbage message stamped years ahead between them: the new time base starts at the
        # restart's stamp, so that is a jump (had the restart forgotten its stamp, the garbage
        # would pass as a first sample and the observer would try to integrate the years).
        time.sleep(0.5)
        meas.publish(joint_state(0, NAMES, (0.0, 0.02, 0.0)))
        assert h.spin_until(lambda: len(states) >= 4)
        meas.publish(joint_state(10**18, NAMES, (0.0, 0.02, 0.0)))
        meas.publish(joint_state(STEP_NS, NAMES, (0.0, 0.02, 0.0)))
        assert h.spin_until(lambda: len(states) >= 5)
        assert [s.header.stamp.nanosec for s in states[3:]] == [0, STEP_NS]
        assert node._measurement_base.restarts == 1
        # The restart is not a rejection; the garbage is.
        assert dict(check.rejected) == {"stamp_order": 1, "stamp_jump": 1}
        # Re-initialised at the new sample 0 from its measurement, as at a first start.
        fresh = build_observer(load_scenario("paper_scenario_1"))
        expected = fresh.update(0.0, (0.0, 0.02, 0.0), (0.0, 0.0))
        assert list(states[3].position) == pytest.approx(list(expected.state[:3]), abs=1e-12)
        # Forced: reset even mid-run.
        client = h.probe.create_client(Trigger, "/twsbr_observer/force_reset")
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        assert h.spin_until(future.done)
        assert future.result().success and node.resets == 1
        # Silent for longer than RUNNING_WITHIN_S: the plain reset is allowed.
        meas.publish(joint_state(2 * STEP_NS, NAMES, (0.0, 0.02, 0.0)))
        assert h.spin_until(lambda: len(states) >= 6)
        time.sleep(RUNNING_WITHIN_S + 0.1)
        assert h.call_reset("twsbr_observer").success and node.resets == 2
    finally:
        h.close()

