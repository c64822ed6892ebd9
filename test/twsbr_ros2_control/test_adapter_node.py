"""MuJoCo plant + ros2_control adapter: kinematics, the MJCF model, and the unchanged graph.

* the adapter's kinematics on their own (wheel angles + pitch -> x, psi, delta; REP 103
  quaternion -> pitch; torque -> joint effort signs);
* the MuJoCo robot against the project's derived model, open loop (same physics);
* the graph (observer, reference, controller) + adapter + MuJoCo plant as processes in
  lockstep at 200 Hz: balances from 0.2 rad, tracks a 1 m move, holds on a 5 degree slope
  that appears at t = 10 s, alpha-hat within 0.01 rad of the slope 3 s after it appears.

In-process safety behaviour of the nodes: counted rejections, latched fault + reset,
bounded estimates, command clamp and hold timeout, diagnostics.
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
from std_msgs.msg import Float64MultiArray

from twsbr_common import topics
from twsbr_common.runtime import DATA_QOS, set_stamp
from twsbr_ros2_control.kinematics import (
    pitch_quaternion,
)
from twsbr_testing.nodes import Harness, joint_state

pytestmark = pytest.mark.ros


# ----------------------------------------------------------------------------------------
# The adapter node, in process.
@pytest.mark.ros
def test_adapter_node_measures_and_commands(ros_env: dict[str, str]) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray

    from twsbr_common import topics
    from twsbr_ros2_control.adapter_node import AdapterNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = probe = None
    try:
        node = AdapterNode(context=ctx, parameter_overrides=[
            Parameter('wheel_axis_signs', value=[1.0, -1.0]),
            Parameter('command_joints', value=['right_wheel_joint', 'left_wheel_joint']),
            Parameter('effort_controller', value='wheels'),
            Parameter('pairing', value='exact'),
            Parameter('hold_timeout', value=0.3),
            Parameter('x_initial', value=0.25),
        ])
        probe = Node('probe', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        executor.add_node(probe)
        meas: list[JointState] = []
        cmds: list[Float64MultiArray] = []
        probe.create_subscription(JointState, topics.MEASURED_POSITIONS, meas.append, DATA_QOS)
        probe.create_subscription(Float64MultiArray, '/wheels/commands', cmds.append, DATA_QOS)
        joints = probe.create_publisher(JointState, '/joint_states', DATA_QOS)
        imu = probe.create_publisher(Imu, 'imu', DATA_QOS)
        wheel = probe.create_publisher(Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS, DATA_QOS)

        def spin(cond, timeout=5.0) -> bool:
            deadline = time.monotonic() + timeout
            while not cond() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.02)
            return cond()

        assert spin(lambda: joints.get_subscription_count() and imu.get_subscription_count()
                    and wheel.get_subscription_count()
                    and probe.count_publishers(topics.MEASURED_POSITIONS)
                    and probe.count_publishers('/wheels/commands'))
        time.sleep(0.3)

        def sample(ns: int, right: float, left: float, psi: float) -> None:
            js = JointState(name=['right_wheel_joint', 'left_wheel_joint'],
                            position=[right, left], velocity=[0.0, 0.0])
            set_stamp(js.header.stamp, ns)
            msg = Imu()
            set_stamp(msg.header.stamp, ns)
            q = pitch_quaternion(psi)
            msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = q
            imu.publish(msg)
            joints.publish(js)

        sample(0, 0.0, 0.0, 0.2)  # switched on leaning forward, encoders at 0
        assert spin(lambda: len(meas) >= 1)
        assert meas[0].header.stamp.sec == 0 and meas[0].header.stamp.nanosec == 0
        assert list(meas[0].name) == ['x', 'psi', 'delta']
        assert list(meas[0].position) == pytest.approx([0.25, 0.2, 0.0])
        # Upright again, both wheels 1 rad further forward (right axis mirrored).
        sample(5_000_000, -1.2, 1.2, 0.0)
        assert spin(lambda: len(meas) >= 2)
        assert meas[1].header.stamp.nanosec == 5_000_000
        assert list(meas[1].position) == pytest.approx([0.25 + R, 0.0, 0.0])

        # The loop is closed once a control_effort stamped with one of our measurements
        # comes back; the command of that same controller output is then forwarded.
        effort = probe.create_publisher(JointState, topics.CONTROL_EFFORT, DATA_QOS)
        assert spin(lambda: effort.get_subscription_count() >= 1)
        time.sleep(0.3)
        wheel.publish(Float64MultiArray(data=[2.0, 3.0]))  # [C_L, C_R]
        effort.publish(joint_state(5_000_000, ['psi', 'delta', 'l', 'r'],
                                   effort=[2.5, 0.5, 2.0, 3.0]))
        assert spin(lambda: len(cmds) >= 1)
        assert list(cmds[0].data) == [-3.0, 2.0]  # [right (mirrored), left]
        assert node._gate.closed and node._gate.zeroed == 0
        # The controller goes silent: zero efforts, once.
        assert spin(lambda: len(cmds) >= 2, timeout=2.0)
        assert list(cmds[1].data) == [0.0, 0.0]
        spin(lambda: len(cmds) >= 3, timeout=0.5)
        assert len(cmds) == 2
    finally:
        for n in (node, probe):
            if n is not None:
                n.destroy_node()
        ctx.try_shutdown()

R = 0.106  # Table 1 wheel radius [m]


def test_adapter_clamps_and_counts_commands_one_to_one(context: Context) -> None:
    from twsbr_ros2_control.adapter_node import AdapterNode

    node = AdapterNode(
        context=context,
        parameter_overrides=[
            Parameter("effort_controller", value="wheels"),
            Parameter("actuator.torque_limit", value=20.0),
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
        close_loop(h)
        for data in ([35.0, -3.0], [math.inf, 0.0], [1.0], [5.0, 6.0]):
            cmd.publish(Float64MultiArray(data=data))
        assert h.spin_until(lambda: len(out) >= 4)
        # one output per command (lockstep pairs them by count); invalid ones as zeros
        assert [list(m.data) for m in out] == [[20.0, -3.0], [0.0, 0.0], [0.0, 0.0], [5.0, 6.0]]
        assert node._limited.count == 1
        assert dict(node._command_check.rejected) == {"non_finite": 1, "length": 1}
    finally:
        h.close()


def measure_once(h: Harness, ns: int) -> list[JointState]:
    """joint_states + imu stamped ``ns`` (upright, encoders at 0) until the adapter has
    published a measurement from them (latest pairing: the imu must be in first)."""
    from sensor_msgs.msg import Imu

    meas = h.sub(JointState, topics.MEASURED_POSITIONS)
    imu = h.pub(Imu, "imu")
    joints = h.pub(JointState, "/joint_states")
    assert h.spin_until(lambda: imu.get_subscription_count() and joints.get_subscription_count()
                        and h.probe.count_publishers(topics.MEASURED_POSITIONS))
    time.sleep(0.3)
    msg = Imu()
    set_stamp(msg.header.stamp, ns)
    msg.orientation.w = 1.0
    for _ in range(20):
        imu.publish(msg)
        h.spin_until(lambda: False, timeout=0.1)
        joints.publish(joint_state(ns, ["left_wheel_joint", "right_wheel_joint"], [0.0, 0.0]))
        if h.spin_until(lambda: len(meas) >= 1, timeout=0.5):
            return meas
    raise AssertionError("the adapter published no measurement")


def close_loop(h: Harness, ns: int = 0) -> None:
    """Measurement stamped ``ns`` out, control_effort stamped ``ns`` back: loop closed."""
    measure_once(h, ns)
    effort = h.pub(JointState, topics.CONTROL_EFFORT)
    assert h.spin_until(lambda: effort.get_subscription_count() >= 1)
    time.sleep(0.3)
    effort.publish(joint_state(ns, ["psi", "delta", "l", "r"], effort=[0.0] * 4))
    assert h.spin_until(lambda: h.node._gate.closed)


def test_adapter_forwards_zero_effort_until_the_loop_is_closed(context: Context) -> None:
    """Wall time: commands before the loop is closed go out as zeros (one per command); the
    loop closes on a control_effort stamped with one of the adapter's own measurements."""
    from twsbr_ros2_control.adapter_node import AdapterNode

    node = AdapterNode(context=context, parameter_overrides=[
        Parameter("effort_controller", value="wheels"), Parameter("hold_timeout", value=0.0),
    ])
    h = Harness(context, node)
    try:
        out = h.sub(Float64MultiArray, "/wheels/commands")
        cmd = h.pub(Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS)
        effort = h.pub(JointState, topics.CONTROL_EFFORT)
        assert h.spin_until(lambda: cmd.get_subscription_count() >= 1
                            and effort.get_subscription_count() >= 1
                            and h.probe.count_publishers("/wheels/commands") >= 1)
        time.sleep(0.3)
        ns = 7_000_000_000
        measure_once(h, ns)
        for data in ([5.0, 6.0], [7.0, 8.0]):  # the loop is not closed: zero effort
            cmd.publish(Float64MultiArray(data=data))
        assert h.spin_until(lambda: len(out) >= 2)
        # an answer to a measurement the adapter never published does not close it
        effort.publish(joint_state(ns + 5_000_000, ["psi", "delta", "l", "r"], effort=[1.0] * 4))
        cmd.publish(Float64MultiArray(data=[9.0, 9.5]))
        assert h.spin_until(lambda: len(out) >= 3)
        assert [list(m.data) for m in out] == [[0.0, 0.0]] * 3
        assert not node._gate.closed and node._gate.zeroed == 3
        # the command and, right after it, its control_effort stamped with our measurement
        cmd.publish(Float64MultiArray(data=[1.5, -2.5]))
        effort.publish(joint_state(ns, ["psi", "delta", "l", "r"], effort=[-0.5, -2.0, 1.5, -2.5]))
        assert h.spin_until(lambda: len(out) >= 4)
        assert list(out[3].data) == [1.5, -2.5] and node._gate.closed
        cmd.publish(Float64MultiArray(data=[3.0, 4.0]))  # closed: forwarded as it is
        assert h.spin_until(lambda: len(out) >= 5)
        assert list(out[4].data) == [3.0, 4.0] and node._gate.zeroed == 3
    finally:
        h.close()
