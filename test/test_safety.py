"""ROS-free safety pieces: validation with counted rejections, watchdog, latched fault."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from twsbr_core.safety import FaultLatch, RejectedInput, VectorCheck, Watchdog, clamp_torques


def make_check() -> VectorCheck:
    return VectorCheck(names=["x", "psi", "delta"], length=3, limits=[1e3, 3.2, 1e4], max_age=0.5)


def test_valid_input_passes_and_is_counted():
    check = make_check()
    assert check.check([1, 0.1, 2], ["x", "psi", "delta"], stamp=1.0, now=1.1) == (1.0, 0.1, 2.0)
    assert check.accepted == 1 and check.rejected_total == 0


@pytest.mark.parametrize(
    ("values", "names", "stamp", "now", "reason"),
    [
        ([0, 0, 0], ["x", "pitch", "delta"], 2.0, 2.0, "names"),
        ([0, 0], ["x", "psi", "delta"], 2.0, 2.0, "length"),
        ([0, math.nan, 0], ["x", "psi", "delta"], 2.0, 2.0, "non_finite"),
        ([0, math.inf, 0], ["x", "psi", "delta"], 2.0, 2.0, "non_finite"),
        ([0, 5.0, 0], ["x", "psi", "delta"], 2.0, 2.0, "magnitude"),
        ([0, 0, 0], ["x", "psi", "delta"], 0.5, 2.0, "stamp_order"),
        ([0, 0, 0], ["x", "psi", "delta"], 1.0, 2.0, "stamp_order"),
        ([0, 0, 0], ["x", "psi", "delta"], 1.2, 2.0, "stale"),
    ],
)
def test_bad_input_is_rejected_with_a_reason_and_counted(values, names, stamp, now, reason):
    check = make_check()
    check.check([0, 0, 0], ["x", "psi", "delta"], stamp=1.0, now=1.0)
    with pytest.raises(RejectedInput) as info:
        check.check(values, names, stamp=stamp, now=now)
    assert info.value.reason == reason
    assert check.rejected[reason] == 1 and check.accepted == 1


def test_repeat_stamp_allowed_only_when_asked():
    check = make_check()
    check.check([0, 0, 0], stamp=1.0)
    assert check.check([0, 0, 0], stamp=1.0, allow_repeat=True) == (0.0, 0.0, 0.0)


def test_watchdog():
    dog = Watchdog(timeout=0.1)
    assert dog.expired(0.0)
    dog.feed(1.0)
    assert not dog.expired(1.05)
    assert dog.expired(1.2)
    assert dog.age(1.2) == pytest.approx(0.2)


def test_fault_latch_keeps_the_first_reason_until_reset():
    latch = FaultLatch()
    assert latch.trip("stale estimate") and latch.active
    assert not latch.trip("fallen")
    assert latch.reason == "stale estimate" and latch.count == 2
    assert latch.reset() == "stale estimate" and not latch.active


@given(
    st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True)
)
def test_clamped_torques_are_always_finite_and_within_the_limit(left, right):
    c_left, c_right, _ = clamp_torques(left, right, 20.0)
    assert math.isfinite(c_left) and math.isfinite(c_right)
    assert abs(c_left) <= 20.0 and abs(c_right) <= 20.0
