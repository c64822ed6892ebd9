"""Sample times as integer nanoseconds, so offline runs and ROS stamps agree to the bit.

ROS stamps are (sec, nanosec); converting both the offline loop's times and the stamps through
one function keeps the graph free of numerical differences (same float for the same sample).
"""

from __future__ import annotations

import math

NS_PER_S = 1_000_000_000


def period_ns(rate_hz: float) -> int:
    """Sample period [ns] of a rate [Hz], rounded to the nanosecond."""
    if not rate_hz > 0:
        raise ValueError(f"rate must be > 0, got {rate_hz!r}")
    return max(1, round(NS_PER_S / rate_hz))


def time_from_ns(ns: int) -> float:
    """Seconds from integer nanoseconds (the one conversion every component uses)."""
    return ns / NS_PER_S


def ns_from_time(seconds: float) -> int:
    return round(seconds * NS_PER_S)


def split_ns(ns: int) -> tuple[int, int]:
    """(sec, nanosec) for a ROS ``builtin_interfaces/Time``."""
    return divmod(ns, NS_PER_S)


def sample_count(duration: float, rate_hz: float) -> int:
    """Control samples of a run of ``duration`` [s] at ``rate_hz``: t_0 = 0 to the last t_k <=
    duration (1e-9 of a period of slack against rounding), both ends included.

    The one count the offline loop, the batch and the simulator nodes all use.
    """
    period = time_from_ns(period_ns(rate_hz))
    return int(math.floor(duration / period + 1e-9)) + 1
