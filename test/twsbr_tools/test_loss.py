"""twsbr_tools.loss: sequence gaps, stamp audit, comparison of two recordings."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from twsbr_tools.loss import SequenceGaps, Shortfall, StampAudit, compare_stamps


@given(st.lists(st.booleans(), min_size=1, max_size=300))
def test_sequence_gaps_count_exactly_the_skipped_numbers(kept: list[bool]) -> None:
    gaps = SequenceGaps()
    received = [seq for seq, keep in enumerate(kept, start=1) if keep]
    for seq in received:
        gaps.observe(seq)
    # A lost tail is invisible; everything between the first and last received is counted.
    expected = (received[-1] - received[0] + 1 - len(received)) if received else 0
    assert gaps.missing == expected


def test_sequence_gaps_restart_and_unknown() -> None:
    gaps = SequenceGaps()
    assert [gaps.observe(s) for s in (5, 6, 9)] == [0, 0, 2]
    assert gaps.observe(1) == 0 and gaps.restarts == 1  # a restarted publisher
    assert gaps.observe(None) == 0 and gaps.observe(0) == 0  # rmw without numbers
    assert gaps.observe(3) == 1 and gaps.missing == 3
    gaps.enabled = False
    assert gaps.observe(100) == 0 and gaps.missing == 3


def test_stamp_audit_counts_what_other_sample_topics_have() -> None:
    audit = StampAudit(['/a', '/b', '/c', '/never'])
    for ns in range(10):
        audit.add('/a', ns)
        if ns < 7:
            audit.add('/b', ns)  # lost its tail
        if ns != 4:
            audit.add('/c', ns)  # lost one in the middle
    assert audit.missing() == {'/b': 3, '/c': 1}  # '/never' had no message: not judged
    assert len(audit.union()) == 10


def test_compare_stamps() -> None:
    expected = {'/a': {0, 1, 2, 3}, '/b': {0, 1}}
    got = {'/a': {0, 1, 2, 3, 4}, '/b': {1}}
    assert compare_stamps(expected, got) == [Shortfall('/b', 1, 2)]
    assert compare_stamps(expected, {'/a': {0}}) == [Shortfall('/a', 1, 4), Shortfall('/b', 0, 2)]
    assert str(Shortfall('/b', 1414, 2001)) == '/b 1414 of 2001 (587 missing)'
    assert compare_stamps(expected, expected) == []


def test_lockstep_losses_of_a_bag(tmp_path) -> None:
    from twsbr_tools import bagwriter, contract, msgtypes
    from twsbr_tools.loss import lockstep_losses

    step, samples = 5_000_000, 300
    writer = bagwriter.BagWriter(tmp_path / 'bag', 'mcap')
    writer.open()
    for name, type_name in contract.TOPIC_TYPES.items():
        if name == '/diagnostics':
            continue
        msgdef, rihs01 = msgtypes.message_definition(type_name)
        handle = writer.add_topic(bagwriter.TopicMetadata(
            '/' + name.lstrip('/'), type_name, rihs01, [], message_definition=msgdef))
        for k in range(samples):
            if name == 'measured_positions' and k >= 250:
                break  # lost its tail
            if name == 'wheel_effort_commands':
                if k % 100 == 0:
                    continue  # 3 commands lost
                data = serialize_message(Float64MultiArray(data=[1.0, 2.0]))
            elif name == '/clock':
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(k * step, 10**9)
                data = serialize_message(msg)
            else:  # JointState, JointTrajectory: a header first
                msg = msgtypes.import_message_class(type_name)()
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * step, 10**9)
                data = serialize_message(msg)
            writer.write(handle, k + 1, data)
    writer.close()
    assert lockstep_losses(tmp_path / 'bag', samples, step) == {
        '/measured_positions': 50, '/wheel_effort_commands': 3}
    assert lockstep_losses(tmp_path / 'bag', 250, step) == {'/wheel_effort_commands': 3}
