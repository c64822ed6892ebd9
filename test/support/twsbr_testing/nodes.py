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
