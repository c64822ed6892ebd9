"""Loss accounting: what the publishers sent against what a recording holds (no rclpy).

Two independent counts, because neither sees every loss:

* :class:`SequenceGaps`: DDS numbers the samples of each writer 1, 2, 3, ...
  (``publication_sequence_number`` of the message info); a jump is a sample the reader never
  got (evicted from a keep-last writer history before it was repaired, or overwritten in the
  reader's own history). It cannot see a lost *tail* (nothing arrives after it), and it is
  only meaningful while the topic has a single publisher.
* :class:`StampAudit`: in a lockstep twsbr graph every sample topic carries one message per
  sample stamp t_k (:data:`twsbr_tools.contract.STAMPED_SAMPLE_TOPICS`), so a stamp that one
  topic has and another lacks is a message lost on the other; this sees lost tails, as long
  as one topic got the sample.

:func:`compare_stamps` compares two recordings of the same run (the launcher's own time
series and the bag) topic by topic.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from pathlib import Path

from twsbr_common.cdr import cdr_stamp_ns

from . import contract


@dataclasses.dataclass
class SequenceGaps:
    """Gaps in one writer's publication sequence numbers.

    A number at or below the last one is a new writer (a restarted publisher, whose numbers
    begin again at 1): counted as a restart, not as a loss.
    """

    last: int | None = None
    missing: int = 0
    restarts: int = 0
    #: False once the topic had several publishers (their numbers interleave).
    enabled: bool = True

    def observe(self, seq: int | None) -> int:
        """Account for sample number ``seq`` (None / 0: the rmw gives none); returns new gaps."""
        if not self.enabled or not seq:
            return 0
        last, self.last = self.last, seq
        if last is None:
            return 0
        if seq <= last:
            self.restarts += 1
            return 0
        gap = seq - last - 1
        self.missing += gap
        return gap


class StampAudit:
    """Stamps per sample topic; :meth:`missing` = stamps other sample topics have and it lacks.

    Only topics with at least one message take part (a topic never seen may not exist in this
    graph, e.g. ground truth on a real robot).
    """

    def __init__(self, topics: Iterable[str]) -> None:
        self.stamps: dict[str, set[int]] = {t: set() for t in topics}

    def add(self, topic: str, ns: int) -> None:
        self.stamps[topic].add(ns)

    def union(self) -> set[int]:
        out: set[int] = set()
        for s in self.stamps.values():
            out |= s
        return out

    def missing(self) -> dict[str, int]:
        """topic -> number of sample stamps it lacks (only topics that lack some)."""
        every = self.union()
        return {t: len(every - s) for t, s in self.stamps.items() if s and len(s) < len(every)}


@dataclasses.dataclass(frozen=True)
class Shortfall:
    """One topic on which a recording lacks samples another recording of the run has."""

    topic: str
    got: int
    expected: int

    def __str__(self) -> str:
        return f'{self.topic} {self.got} of {self.expected} ({self.expected - self.got} missing)'


def compare_stamps(
    expected: Mapping[str, set[int]], got: Mapping[str, set[int]]
) -> list[Shortfall]:
    """Per topic of ``expected``: the samples ``got`` lacks (topics in order of ``expected``)."""
    out = []
    for topic, want in expected.items():
        have = got.get(topic, set()) & want
        if len(have) < len(want):
            out.append(Shortfall(topic, len(have), len(want)))
    return out


def bag_stamps(path: str | Path, topic_names: Iterable[str]) -> dict[str, set[int]]:
    """Leading stamps (:func:`cdr_stamp_ns`) of the messages on ``topic_names`` in a bag.

    Raises:
        Exception: whatever rosbags raises for a bag it cannot read.
    """
    from rosbags.rosbag2 import Reader

    wanted = set(topic_names)
    out: dict[str, set[int]] = {t: set() for t in wanted}
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, _timestamp, data in reader.messages(connections=conns):
            ns = cdr_stamp_ns(data)
            if ns is not None:
                out[conn.topic].add(ns)
    return out


def lockstep_losses(bag: str | Path, samples: int, step_ns: int) -> dict[str, int]:
    """Per topic, the samples of a lockstep run (stamps 0, step_ns, ...) a bag lacks.

    Each stamped sample topic (:data:`~twsbr_tools.contract.STAMPED_SAMPLE_TOPICS`, root
    namespace) must hold every stamp of the grid; ``wheel_effort_commands`` (no stamp) as many
    messages as ``control_effort``. Only topics that lack some are in the result.
    """
    from rosbags.rosbag2 import Reader

    grid = {k * step_ns for k in range(samples)}
    stamped = ['/' + t.lstrip('/') for t in contract.STAMPED_SAMPLE_TOPICS]
    found = bag_stamps(bag, stamped)
    lost = {t: len(grid - found[t]) for t in stamped}
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    lost['/wheel_effort_commands'] = max(
        0, counts.get('/control_effort', 0) - counts.get('/wheel_effort_commands', 0))
    return {t: n for t, n in lost.items() if n}
