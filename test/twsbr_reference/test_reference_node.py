"""In-process node tests: parameter validation and message handling of the four nodes."""

from __future__ import annotations

import time

import pytest
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from twsbr_common import topics
from twsbr_common.runtime import DATA_QOS
from twsbr_core.loop import build_reference
from twsbr_core.scenario import load_scenario
from twsbr_reference.reference_node import ReferenceNode
from twsbr_testing.nodes import joint_state, spin_until

pytestmark = pytest.mark.ros


def test_reference_node_publishes_core_reference(context: Context) -> None:
    node = ReferenceNode(context=context)
    probe = Node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    got: list[JointTrajectory] = []
    try:
        probe.create_subscription(JointTrajectory, topics.REFERENCE, got.append, DATA_QOS)
        pub = probe.create_publisher(JointState, topics.ESTIMATED_SLOPE, DATA_QOS)
        assert spin_until(executor, lambda: pub.get_subscription_count() >= 1
                           and probe.count_publishers(topics.REFERENCE) >= 1)
        time.sleep(0.3)
        ns = 7 * 10**9
        pub.publish(joint_state(ns, ['alpha'], (0.05,), effort=(0.9,)))
        assert spin_until(executor, lambda: len(got) >= 1)
        expected = build_reference(load_scenario('paper_scenario_1')).sample(7.0, 0.05)
        pt = got[0].points[0]
        assert list(got[0].joint_names) == list(topics.COORDINATES)
        assert (tuple(pt.positions), tuple(pt.velocities), tuple(pt.accelerations)) == (
            expected.as_rows())
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_alpha_limit_is_the_references_own(context: Context) -> None:
    """``reference.alpha_limit`` clamps psi_ref's alpha-hat and nothing else: the prolongation
    bounds of controller and observer keep the scenario's (issue 12's second defect)."""
    from rclpy.parameter import Parameter

    node = ReferenceNode(context=context,
                         parameter_overrides=[Parameter('reference.alpha_limit', value=0.05)])
    try:
        assert node.reference.alpha_limit == 0.05 == node.scenario.alpha_limit
        assert node.scenario.controller.bounds.alpha == 0.6
        assert node.scenario.observer.bounds.alpha == 0.6
        clamped = node.reference.psi_reference(0.2)
        assert clamped == node.reference.psi_reference(0.05) > node.reference.psi_reference(0.04)
    finally:
        node.destroy_node()
