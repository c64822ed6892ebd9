"""Helpers of the in-process node tests: message builders, a spin helper, a probe harness."""

from __future__ import annotations

import time
from collections.abc import Callable

from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from twsbr_common import topics
from twsbr_common.runtime import DATA_QOS, set_stamp

STEP_NS = 5_000_000  # 200 Hz
NAMES = list(topics.COORDINATES)


def spin_until(executor: SingleThreadedExecutor, cond: Callable[[], bool], timeout: float = 10.0
                ) -> bool:
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return cond()


def joint_state(ns: int, names: list[str], position=(), velocity=(), effort=()) -> JointState:
    msg = JointState(name=names, position=list(position), velocity=list(velocity),
                     effort=list(effort))
    set_stamp(msg.header.stamp, ns)
    return msg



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
        return spin_until(self.executor, cond, timeout)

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


class FakeLoop(Node):
    """The endpoints of observer, reference and controller (and, with ``adapter``, of the
    ros2_control adapter) that a plant driver's start-up barrier counts, and a stand-in for
    the loop: while ``answering``, each measurement (``measured_positions``, or with
    ``adapter`` the ``/joint_states``) is answered with ``control_effort`` stamped like it
    (unless ``answer_effort`` is false) and then ``command`` on the plant's command topic.
    """

    def __init__(self, context: Context, *, command=(4.0, -1.0), adapter: bool = False,
                 commands_topic: str = "/effort_controller/commands") -> None:
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import JointTrajectory

        super().__init__("fake_loop", context=context)
        self.command = list(command)
        self.answering = False
        self.answer_effort = True
        self.measurements: list[int] = []  # stamps [ns] seen
        q = DATA_QOS
        sub = self.create_subscription
        cmd_type = Float64MultiArray
        measured = "/joint_states" if adapter else topics.MEASURED_POSITIONS
        sub(JointState, measured, self._on_measurement, q)
        if adapter:
            from sensor_msgs.msg import Imu

            sub(Imu, "imu", lambda m: None, q)
            sub(cmd_type, topics.WHEEL_EFFORT_COMMANDS, lambda m: None, q)  # the adapter's
            sub(JointState, topics.CONTROL_EFFORT, lambda m: None, q)  # the adapter's gate
            sub(JointState, topics.MEASURED_POSITIONS, lambda m: None, q)
            self.create_publisher(JointState, topics.MEASURED_POSITIONS, q)
            self._command_pub = self.create_publisher(cmd_type, commands_topic, q)
        sub(JointState, topics.CONTROL_EFFORT, lambda m: None, q)  # the observer's
        sub(JointState, topics.ESTIMATED_STATE, lambda m: None, q)  # the controller's
        sub(JointState, topics.ESTIMATED_SLOPE, lambda m: None, q)  # the reference's
        sub(JointState, topics.ESTIMATED_SLOPE, lambda m: None, q)  # the controller's
        sub(JointTrajectory, topics.REFERENCE, lambda m: None, q)
        self.create_publisher(JointState, topics.ESTIMATED_STATE, q)
        self.create_publisher(JointTrajectory, topics.REFERENCE, q)
        self._effort_pub = self.create_publisher(JointState, topics.CONTROL_EFFORT, q)
        wheel_pub = self.create_publisher(cmd_type, topics.WHEEL_EFFORT_COMMANDS, q)
        if not adapter:
            self._command_pub = wheel_pub
        self._cmd_type = cmd_type

    def _on_measurement(self, msg: JointState) -> None:
        from twsbr_common.runtime import stamp_ns

        ns = stamp_ns(msg.header.stamp)
        self.measurements.append(ns)
        if not self.answering:
            return
        if self.answer_effort:
            self._effort_pub.publish(joint_state(
                ns, ["psi", "delta", "left_wheel_joint", "right_wheel_joint"],
                effort=[0.0, 0.0, *self.command]))
        self._command_pub.publish(self._cmd_type(data=list(self.command)))


def held_until_the_loop_answers(h: Harness, loop: FakeLoop, psi0: float) -> list[JointState]:
    """Real-time plant node ``h.node`` with ``loop`` in its executor: check that it primes
    (sample 0 again and again), holds the plant at pitch ``psi0`` and applies nothing while
    the loop only sends commands, then starts once ``control_effort`` comes back too.
    Returns the ``ground_truth/effort`` messages (at least 3)."""
    import math

    from twsbr_common.runtime import stamp_ns

    node = h.node
    truth = h.sub(JointState, topics.GROUND_TRUTH_STATE)
    applied = h.sub(JointState, topics.GROUND_TRUTH_EFFORT)
    assert h.spin_until(lambda: len(loop.measurements) >= 3)  # barrier passed, priming
    loop.answering, loop.answer_effort = True, False  # commands, but no control_effort
    h.spin_until(lambda: False, timeout=0.6)
    assert node.k == 0 and not applied and set(loop.measurements) == {0}
    assert {stamp_ns(m.header.stamp) for m in truth} == {0}
    assert all(math.isclose(m.position[1], psi0, abs_tol=1e-12) for m in truth)  # held
    assert "control_effort stamped for sample 0" in node.driver_values()["waiting_for"]
    loop.answer_effort = True
    assert h.spin_until(lambda: len(applied) >= 3)
    assert stamp_ns(applied[0].header.stamp) == 0
    assert node.logic.phase.value == "running"
    return applied
