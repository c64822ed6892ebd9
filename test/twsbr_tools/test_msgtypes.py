"""twsbr_tools.msgtypes: definitions, hashes and QoS as rosbag2 (Jazzy) stores them."""

from __future__ import annotations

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
