"""Read a rosbag2 bag (MCAP or sqlite3) and assemble the run's time series from it.

:func:`read_bag` streams the bag once through rosbags' :class:`rosbags.rosbag2.Reader`
(which opens bag directories and bare ``.mcap`` / ``.db3`` files) and deserializes only the
twsbr topics, with ``rclpy.serialization.deserialize_message`` and the installed rclpy
message classes. That is the lenient path: rosbags' own CDR deserializer rejects messages
whose last field is an empty ``float64[]`` when Fast CDR left out the final padding, which
the rmw does.

:class:`SeriesBuilder` turns the messages into rows of
:data:`twsbr_core.loop.COLUMNS` keyed by header stamp, exactly as the launcher's
monitor does (``twsbr_bringup.launch.Monitor``): one row per stamp of the ground-truth
state -- or, in a bag from a real robot without ground truth, of the measurements (else of
the estimates); other topics fill their columns in the row of the same stamp.

Any failure to read the bag (truncated, corrupt, not a bag) raises :class:`BagError`, whose
text is one line.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twsbr_common import topics
from twsbr_core.loop import COLUMNS
from twsbr_core.timebase import NS_PER_S, time_from_ns

from . import msgtypes

_INDEX = {name: i for i, name in enumerate(COLUMNS)}


class BagError(Exception):
    """The bag cannot be read; ``str()`` is a one-line explanation."""


def _one_line(text: str) -> str:
    return ' '.join(str(text).split())


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def _padded(values: Sequence[float], n: int) -> list[float]:
    out = [float(v) for v in list(values)[:n]]
    return out + [math.nan] * (n - len(out))


# Row contents of each topic: (first column, number of columns, extractor(msg) -> values).
def _gt(msg: Any) -> list[float]:
    return _padded(msg.position, 3) + _padded(msg.velocity, 3)


def _slope(msg: Any) -> list[float]:
    return _padded(msg.position, 1)


def _meas(msg: Any) -> list[float]:
    return _padded(msg.position, 3)


def _est_slope(msg: Any) -> list[float]:
    return _padded(msg.position, 1) + _padded(msg.effort, 1)


def _ref(msg: Any) -> list[float] | None:
    if not msg.points:
        return None
    pt = msg.points[0]
    p, v, a = (_padded(x, 3) for x in (pt.positions, pt.velocities, pt.accelerations))
    return [p[0], v[0], a[0], p[1], p[2], v[2], a[2]]


def _effort(msg: Any) -> list[float]:
    return _padded(msg.effort, 4)


#: relative topic -> (type, first column, extractor). The same fields as the launcher's monitor.
SERIES_TOPICS: dict[str, tuple[str, str, Callable[[Any], list[float] | None]]] = {
    topics.GROUND_TRUTH_STATE: ('sensor_msgs/msg/JointState', 'x', _gt),
    topics.GROUND_TRUTH_SLOPE: ('sensor_msgs/msg/JointState', 'alpha', _slope),
    topics.MEASURED_POSITIONS: ('sensor_msgs/msg/JointState', 'y_x', _meas),
    topics.ESTIMATED_STATE: ('sensor_msgs/msg/JointState', 'x_hat', _gt),
    topics.ESTIMATED_SLOPE: ('sensor_msgs/msg/JointState', 'alpha_hat', _est_slope),
    topics.REFERENCE: ('trajectory_msgs/msg/JointTrajectory', 'x_r', _ref),
    topics.CONTROL_EFFORT: ('sensor_msgs/msg/JointState', 'c_psi', _effort),
    topics.SLIDING_VARIABLES: ('sensor_msgs/msg/JointState', 's_0', _meas),
}
#: Topics whose stamps define the rows, in order of preference.
ROW_TOPICS = (topics.GROUND_TRUTH_STATE, topics.MEASURED_POSITIONS, topics.ESTIMATED_STATE)
#: Topics only a simulator has.
GROUND_TRUTH_TOPICS = (topics.GROUND_TRUTH_STATE, topics.GROUND_TRUTH_SLOPE)


def _column_topics() -> dict[str, str]:
    out = {}
    for topic, (_type, first, extract) in SERIES_TOPICS.items():
        width = {_gt: 6, _slope: 1, _meas: 3, _est_slope: 2, _ref: 7, _effort: 4}[extract]
        i = _INDEX[first]
        for name in COLUMNS[i:i + width]:
            out[name] = topic
    return out


#: column -> relative topic that fills it.
COLUMN_TOPICS = _column_topics()


class SeriesBuilder:
    """Rows of :data:`COLUMNS` keyed by header stamp (integer ns), filled topic by topic."""

    def __init__(self) -> None:
        self.rows: dict[int, list[float]] = {}
        self.stamps: dict[str, set[int]] = {t: set() for t in SERIES_TOPICS}

    def add(self, topic: str, msg: Any) -> None:
        """Put the message of relative ``topic`` (a key of :data:`SERIES_TOPICS`) in its row."""
        _type, first, extract = SERIES_TOPICS[topic]
        values = extract(msg)
        if values is None:
            return
        ns = _stamp_ns(msg.header.stamp)
        row = self.rows.get(ns)
        if row is None:
            row = [math.nan] * len(COLUMNS)
            row[0] = time_from_ns(ns)
            self.rows[ns] = row
        i = _INDEX[first]
        row[i:i + len(values)] = values
        self.stamps[topic].add(ns)

    def row_topic(self) -> str | None:
        """The topic whose stamps are the rows: ground truth, else measurements, else estimates."""
        for topic in ROW_TOPICS:
            if self.stamps[topic]:
                return topic
        return None

    def series(self) -> dict[str, np.ndarray]:
        """Every column (NaN where no message filled it), rows in stamp order."""
        topic = self.row_topic()
        stamps = sorted(self.stamps[topic]) if topic else []
        data = np.array([self.rows[ns] for ns in stamps], dtype=float).reshape(-1, len(COLUMNS))
        return {name: data[:, i].copy() for i, name in enumerate(COLUMNS)}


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
