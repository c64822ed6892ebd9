"""Read a rosbag2 bag (MCAP or sqlite3) and assemble the run's time series from it.

:func:`read_bag` streams the bag once through rosbags' :class:`rosbags.rosbag2.Reader`
(which opens bag directories and bare ``.mcap`` / ``.db3`` files) and deserializes only the
twsbr topics, with ``rclpy.serialization.deserialize_message`` and the installed rclpy
message classes. That is the lenient path: rosbags' own CDR deserializer rejects messages
whose last field is an empty ``float64[]`` when Fast CDR left out the final padding, which
the rmw does.

:class:`twsbr_common.series.SeriesBuilder` turns the messages into rows of
:data:`twsbr_core.loop.COLUMNS` keyed by header stamp, as the launcher's monitor does (one
implementation of which topic fills which columns: :data:`~twsbr_common.series.SERIES_TOPICS`).

Any failure to read the bag (truncated, corrupt, not a bag) raises :class:`BagError`, whose
text is one line.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from twsbr_common.series import SERIES_TOPICS, SeriesBuilder
from twsbr_core.timebase import NS_PER_S

from . import msgtypes


class BagError(Exception):
    """The bag cannot be read; ``str()`` is a one-line explanation."""


def _one_line(text: str) -> str:
    return ' '.join(str(text).split())


@dataclasses.dataclass
class TopicInfo:
    """One topic of a bag."""

    name: str
    type_name: str
    count: int = 0
    type_hash: str = ''
    #: The relative twsbr topic it feeds (None: not part of the time series).
    role: str | None = None


@dataclasses.dataclass
class BagContents:
    """What :func:`read_bag` found."""

    path: Path
    storage: str
    ros_distro: str
    topics: dict[str, TopicInfo]
    start_ns: int
    end_ns: int
    builder: SeriesBuilder
    #: Receive-time span [s] of the row topic's messages (the run's wall time, if recorded
    #: with wall-clock stamps).
    row_topic_seconds: float | None

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / NS_PER_S


def match_topics(names: Iterable[str], namespace: str = '') -> dict[str, str]:
    """Bag topic -> relative twsbr topic it carries.

    ``/<namespace>/<topic>`` matches; without an exact match, a bag topic ending in
    ``/<topic>`` is taken when it is the only one (a robot recorded under a namespace).
    """
    names = list(names)
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    out: dict[str, str] = {}
    for rel in SERIES_TOPICS:
        exact = f'{ns}/{rel}'
        if exact in names:
            out[exact] = rel
            continue
        ends = [n for n in names if n.endswith('/' + rel)]
        if len(ends) == 1:
            out[ends[0]] = rel
    return out


def storage_of(path: Path) -> str:
    if path.is_dir():
        meta = path / 'metadata.yaml'
        if meta.is_file():
            for line in meta.read_text(encoding='utf-8', errors='replace').splitlines():
                key, _, value = line.strip().partition(':')
                if key == 'storage_identifier':
                    return value.strip() or 'unknown'
        return 'unknown'
    return {'.mcap': 'mcap', '.db3': 'sqlite3'}.get(path.suffix, 'unknown')


def read_bag(path: str | Path, namespace: str = '') -> BagContents:
    """Read the whole bag at ``path`` (directory, ``.mcap`` or ``.db3``).

    Raises:
        BagError: the bag is missing, truncated, corrupt or holds a message that does not
            deserialize as its topic's type.
    """
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    builder = SeriesBuilder()
    infos: dict[str, TopicInfo] = {}
    first_last: dict[str, list[int]] = {}
    current = ''
    try:
        with Reader(path) as reader:
            roles = match_topics([c.topic for c in reader.connections], namespace)
            classes: dict[int, Any] = {}
            for conn in reader.connections:
                info = infos.setdefault(
                    conn.topic, TopicInfo(conn.topic, conn.msgtype, 0, conn.digest or '')
                )
                role = roles.get(conn.topic)
                if role is not None and conn.msgtype == SERIES_TOPICS[role][0]:
                    info.role = role
                    classes[conn.id] = msgtypes.import_message_class(conn.msgtype)
            distro = str(reader.ros_distro or '')
            start, end = reader.start_time, reader.end_time
            for conn, timestamp, raw in reader.messages():
                info = infos[conn.topic]
                info.count += 1
                cls = classes.get(conn.id)
                if cls is None:
                    continue
                current = f'message {info.count} of {conn.topic} [{conn.msgtype}]'
                msg = deserialize_message(bytes(raw), cls)
                builder.add(info.role, msg)
                span = first_last.setdefault(info.role, [timestamp, timestamp])
                span[1] = timestamp
    except BagError:
        raise
    except Exception as exc:
        where = f' at {current}' if current else ''
        raise BagError(
            _one_line(f'cannot read bag {path}{where} (truncated or corrupt?): '
                      f'{type(exc).__name__}: {exc}')
        ) from exc
    row_topic = builder.row_topic()
    span = first_last.get(row_topic) if row_topic else None
    return BagContents(
        path=path,
        storage=storage_of(path),
        ros_distro=distro,
        topics=infos,
        start_ns=int(start) if infos else 0,
        end_ns=int(end) if infos else 0,
        builder=builder,
        row_topic_seconds=(span[1] - span[0]) / NS_PER_S if span else None,
    )


def available_columns(series: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The columns that hold at least one finite value (others: no data)."""
    return {
        name: values for name, values in series.items()
        if name == 't' or np.isfinite(np.asarray(values, dtype=float)).any()
    }
