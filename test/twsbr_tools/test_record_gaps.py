"""twsbr-record's loss count: gaps in the DDS publication sequence numbers, and its summary."""

from __future__ import annotations

from pathlib import Path

from hypothesis import given
from hypothesis import strategies as st

from twsbr_tools.record import TopicStats, count_sequence_gap, format_summary


def test_gaps_count_what_never_arrived() -> None:
    stats = TopicStats('sensor_msgs/msg/JointState')
    assert [count_sequence_gap(stats, n) for n in (5, 6, 7, 10, 11, 412)] == [0, 0, 0, 2, 0, 400]
    assert stats.lost == 402 and stats.lost_known


def test_no_number_counts_nothing_and_going_back_makes_the_count_unknown() -> None:
    stats = TopicStats('diagnostic_msgs/msg/DiagnosticArray')
    assert count_sequence_gap(stats, None) == 0 and count_sequence_gap(stats, 0) == 0
    assert stats.last_sequence is None
    for n in (3, 4, 1, 9):  # two publishers interleave (or one restarted)
        count_sequence_gap(stats, n)
    assert not stats.lost_known and stats.lost == 0


@given(st.sets(st.integers(1, 5000), min_size=1))
def test_received_plus_lost_is_the_span(received: set[int]) -> None:
    stats = TopicStats('std_msgs/msg/Float64MultiArray')
    for n in sorted(received):
        count_sequence_gap(stats, n)
    assert len(received) + stats.lost == max(received) - min(received) + 1


def test_summary_has_a_lost_column() -> None:
    a = TopicStats('sensor_msgs/msg/JointState', received=10, written=10, lost=3)
    b = TopicStats('diagnostic_msgs/msg/DiagnosticArray', received=2, written=2,
                   lost_known=False)
    text = format_summary(Path('bag'), 'mcap', {'/measured_positions': a, '/diagnostics': b}, 1.0)
    rows = {line.split()[0]: line.split()[2:] for line in text.splitlines()[1:]}
    assert rows['topic'] == ['received', 'written', 'lost']
    assert rows['/measured_positions'] == ['10', '10', '3']
    assert rows['/diagnostics'] == ['2', '2', '-']
