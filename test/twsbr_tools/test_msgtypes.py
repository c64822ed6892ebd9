"""twsbr_tools.msgtypes: definitions, hashes and QoS as rosbag2 (Jazzy) stores them."""

from __future__ import annotations

from types import SimpleNamespace

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from twsbr_common.qos import LATCHED_QOS
from twsbr_tools import msgtypes


def test_type_outside_rosbags_store_gets_definition_and_hash() -> None:
    # nav_msgs/msg/Goals is installed but not in rosbags' Jazzy store: built from the .msg.
    assert 'nav_msgs/msg/Goals' not in msgtypes.typestore().fielddefs
    msgdef, rihs01 = msgtypes.message_definition('nav_msgs/msg/Goals')
    assert rihs01 == msgtypes.installed_type_hash('nav_msgs/msg/Goals')
    assert 'MSG: geometry_msgs/PoseStamped' in msgdef


def test_jazzy_qos_names_policies_as_rmw_does() -> None:
    assert msgtypes.jazzy_qos(LATCHED_QOS) == {
        'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
        'durability': 'transient_local', 'deadline': {'sec': 0, 'nsec': 0},
        'lifespan': {'sec': 0, 'nsec': 0}, 'liveliness': 'system_default',
        'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
        'avoid_ros_namespace_conventions': False,
    }
    profile = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=0,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE,
                         liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
                         deadline=Duration(seconds=1, nanoseconds=5),
                         lifespan=Duration(nanoseconds=2**63 - 1))
    got = msgtypes.jazzy_qos(profile)
    assert (got['history'], got['reliability'], got['liveliness']) == (
        'keep_all', 'best_effort', 'manual_by_topic')
    assert got['deadline'] == {'sec': 1, 'nsec': 5}
    assert got['lifespan'] == {'sec': 9223372036, 'nsec': 854775807}  # RMW_DURATION_INFINITE


def _publisher(type_name: str, node: str = msgtypes.UNKNOWN_NODE_NAME) -> SimpleNamespace:
    return SimpleNamespace(topic_type=type_name, node_name=node, node_namespace='/')


def test_other_type_publisher_is_named_once_its_node_name_arrived() -> None:
    """rmw can report an endpoint before its node's name: the type is collected at once, and
    named with its node as soon as that is known (or as 'unknown' after the wait)."""
    others = msgtypes.OtherTypePublishers()
    taken, impostor = 'sensor_msgs/msg/JointState', 'std_msgs/msg/String'
    assert others.to_name([_publisher(taken, 'sim'), _publisher(impostor)], taken, 10.0) == []
    assert others.types == {impostor}
    named = others.to_name([_publisher(impostor, 'tools_test')], taken, 11.0)
    assert named == [(impostor, '/tools_test')]
    assert others.to_name([_publisher(impostor, 'tools_test')], taken, 12.0) == []  # once

    nameless = msgtypes.OtherTypePublishers()
    assert nameless.to_name([_publisher(impostor)], taken, 0.0) == []
    late = msgtypes.NODE_NAME_WAIT_S
    assert nameless.to_name([_publisher(impostor)], taken, late * 0.9) == []
    assert nameless.to_name([_publisher(impostor)], taken, late) == [(impostor, 'unknown')]
