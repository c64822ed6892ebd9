"""twsbr_common.cdr: the header stamp read off a serialized message."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from twsbr_common.cdr import cdr_stamp_ns
from twsbr_core.timebase import NS_PER_S

SEC = st.integers(min_value=-(2**31), max_value=2**31 - 1)
NANOSEC = st.integers(min_value=0, max_value=NS_PER_S - 1)
NAMES = st.lists(st.text(max_size=12), max_size=4)
FLOATS = st.lists(st.floats(allow_nan=False), max_size=4)


@given(SEC, NANOSEC, NAMES, FLOATS)
def test_stamp_of_a_serialized_joint_state_and_clock(sec: int, nanosec: int, names: list[str],
                                                     values: list[float]) -> None:
    msg = JointState(name=names, position=values, effort=values)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = 'base_link' * (len(names) % 3)
    assert cdr_stamp_ns(serialize_message(msg)) == sec * NS_PER_S + nanosec
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = sec, nanosec
    assert cdr_stamp_ns(memoryview(serialize_message(clock))) == sec * NS_PER_S + nanosec


@given(SEC, NANOSEC, NAMES)
def test_stamp_of_a_serialized_joint_trajectory(sec: int, nanosec: int, names: list[str]) -> None:
    msg = JointTrajectory(joint_names=names, points=[JointTrajectoryPoint(positions=[1.0])])
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    assert cdr_stamp_ns(serialize_message(msg)) == sec * NS_PER_S + nanosec


def test_big_endian_cdr_is_read_in_its_byte_order() -> None:
    # Encapsulation CDR_BE (00 00), then sec = 2, nanosec = 5 big-endian.
    data = bytes((0, 0, 0, 0)) + (2).to_bytes(4, 'big') + (5).to_bytes(4, 'big')
    assert cdr_stamp_ns(data) == 2 * NS_PER_S + 5


def test_cdr_stamp_of_something_else() -> None:
    assert cdr_stamp_ns(b'\x00\x01\x00') is None  # too short
    assert cdr_stamp_ns(b'\x07\x07' + bytes(10)) is None  # not plain CDR
    # No header: the leading bytes are read as they are (callers only use stamped types).
    assert cdr_stamp_ns(serialize_message(Float64MultiArray(data=[1.0]))) is not None
