"""The header stamp of a serialized (CDR) message, read without deserializing it.

A subscriber that takes serialized messages (``raw``: the launcher's monitor, the recorder's
stamp audit) files them by this stamp and decodes them later, if at all, with the ROS type
support (``rclpy.serialization.deserialize_message``). Nothing heavy is imported, so the
tools that use it (``twsbr-record``) start fast.
"""

from __future__ import annotations

import struct

from twsbr_core.timebase import NS_PER_S

#: CDR encapsulation identifiers (first two bytes of a serialized ROS 2 message).
_CDR_BE = b'\x00\x00'
_CDR_LE = b'\x00\x01'


def cdr_stamp_ns(data: bytes | memoryview) -> int | None:
    """The leading ``builtin_interfaces/Time`` of a CDR message, in ns (None: not there).

    ``std_msgs/Header`` begins with its stamp and ``rosgraph_msgs/Clock`` is one, so for
    those types (``JointState``, ``JointTrajectory``, ...) this is ``header.stamp`` /
    ``clock`` without deserializing the message: the stamp follows the 4-byte encapsulation
    header at a fixed offset (4: sec, 8: nanosec), in the byte order the header names;
    nothing of variable length is parsed.
    """
    if len(data) < 12:
        return None
    kind = bytes(data[:2])
    if kind == _CDR_LE:
        sec, nanosec = struct.unpack_from('<iI', data, 4)
    elif kind == _CDR_BE:
        sec, nanosec = struct.unpack_from('>iI', data, 4)
    else:
        return None
    return sec * NS_PER_S + nanosec
