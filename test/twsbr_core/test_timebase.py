"""Sample times as integer nanoseconds, and the one sample count of a run."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twsbr_core.timebase import (
    NS_PER_S,
    ns_from_time,
    period_ns,
    sample_count,
    split_ns,
    time_from_ns,
)


def test_periods_round_to_the_nanosecond():
    assert period_ns(200.0) == 5_000_000
    assert period_ns(333.0) == 3_003_003  # 3003003.003 ns
    assert period_ns(3e9) == 1  # never zero
    for bad in (0.0, -5.0, math.nan):
        with pytest.raises(ValueError, match="rate must be > 0"):
            period_ns(bad)


@settings(max_examples=200, deadline=None)
@given(ns=st.integers(0, 10**15))
def test_nanoseconds_round_trip_through_seconds_and_stamps(ns):
    assert ns_from_time(time_from_ns(ns)) == ns
    sec, nanosec = split_ns(ns)
    assert 0 <= nanosec < NS_PER_S and sec * NS_PER_S + nanosec == ns


@pytest.mark.parametrize(
    ("duration", "rate", "count"),
    [(60.0, 200.0, 12001), (60.0, 1000.0, 60001), (1.5, 333.0, 500), (0.0, 200.0, 1)],
)
def test_sample_count_includes_both_ends(duration, rate, count):
    assert sample_count(duration, rate) == count


@settings(max_examples=300, deadline=None)
@given(duration=st.floats(0.0, 100.0), rate=st.floats(1.0, 2000.0))
def test_sample_count_is_every_sample_time_up_to_the_duration(duration, rate):
    """t_k = k T for k < count, all within the duration up to 1e-9 of a period, and no more."""
    n = sample_count(duration, rate)
    period = time_from_ns(period_ns(rate))
    assert n >= 1
    assert (n - 1) * period <= duration + 1e-9 * period * (1 + 1e-6)
    assert n * period > duration + 1e-9 * period * (1 - 1e-6)


def test_a_duration_a_hair_short_of_a_period_still_counts_it():
    """Rounding (4.35 s at 200 Hz is 869.9999999999999 periods) does not drop the last one."""
    assert 4.35 / time_from_ns(period_ns(200.0)) < 870
    assert sample_count(4.35, 200.0) == 871
