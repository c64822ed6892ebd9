"""The run's time series from the graph's topics: rows of :data:`twsbr_core.loop.COLUMNS`.

One implementation, used by the launcher's monitor (``twsbr_bringup.launch.Monitor``, on
the messages it received) and by ``twsbr_tools.bag`` (a recorded bag): :data:`SERIES_TOPICS`
says which columns each topic fills and how, :class:`SeriesBuilder` keys the rows by header
stamp (integer ns). One row per stamp of the ground-truth state -- or, in a bag from a real
robot without ground truth, of the measurements (else of the estimates); the other topics
fill their columns in the row of the same stamp.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from twsbr_common import topics
from twsbr_core.loop import COLUMNS
from twsbr_core.timebase import NS_PER_S, time_from_ns

_INDEX = {name: i for i, name in enumerate(COLUMNS)}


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


def row_values(topic: str, msg: Any) -> list[float] | None:
    """The columns a message of relative ``topic`` fills (copied out of it), or None."""
    return SERIES_TOPICS[topic][2](msg)


class SeriesBuilder:
    """Rows of :data:`COLUMNS` keyed by header stamp (integer ns), filled topic by topic."""

    def __init__(self) -> None:
        self.rows: dict[int, list[float]] = {}
        self.stamps: dict[str, set[int]] = {t: set() for t in SERIES_TOPICS}

    def add(self, topic: str, msg: Any) -> None:
        """Put the message of relative ``topic`` (a key of :data:`SERIES_TOPICS`) in its row."""
        self.add_values(topic, _stamp_ns(msg.header.stamp), row_values(topic, msg))

    def add_values(self, topic: str, ns: int, values: Sequence[float] | None) -> None:
        """Put ``values`` (:func:`row_values` of a message of ``topic`` stamped ``ns`` [ns])
        in the row; None puts nothing."""
        if values is None:
            return
        _type, first, _extract = SERIES_TOPICS[topic]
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
