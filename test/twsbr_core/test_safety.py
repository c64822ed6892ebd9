"""ROS-free safety pieces: validation with counted rejections, watchdog, latched fault."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from twsbr_core.safety import (
    DropoutMonitor,
    FaultLatch,
    MeanMax,
    RejectedInput,
    TorqueSupervisor,
    VectorCheck,
    Watchdog,
    clamp_torques,
)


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


def test_a_stamp_far_ahead_is_rejected_and_does_not_block_later_samples():
    check = VectorCheck(names=["alpha"], length=1, max_jump=5.0)
    check.check([0.0], ["alpha"], stamp=1.0)
    with pytest.raises(RejectedInput) as info:
        check.check([0.0], ["alpha"], stamp=1e6)
    assert info.value.reason == "stamp_jump"
    assert check.check([0.0], ["alpha"], stamp=1.005) == (0.0,)
    assert check.last_stamp == 1.005


def test_check_parts_checks_each_array_length():
    check = VectorCheck(names=["x", "psi", "delta"], length=6)
    values = check.check_parts(([1, 2, 3], [4, 5, 6]), (3, 3), ["x", "psi", "delta"])
    assert values == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    with pytest.raises(RejectedInput) as info:  # 2 + 4 values: the right total, wrong split
        check.check_parts(([1, 2], [3, 4, 5, 6]), (3, 3), ["x", "psi", "delta"])
    assert info.value.reason == "length"
    assert check.rejected == {"length": 1} and check.accepted == 1


def test_reset_forgets_the_last_stamp():
    check = make_check()
    check.check([0, 0, 0], stamp=10.0)
    check.reset()
    assert check.check([0, 0, 0], stamp=0.0) == (0.0, 0.0, 0.0)


def test_reset_to_a_new_time_base_checks_the_next_stamps_against_it():
    check = VectorCheck(names=["x", "psi", "delta"], length=3, limits=[1e3, 3.2, 1e4], max_jump=5.0)
    check.check([0, 0, 0], stamp=10.0)
    check.reset(0.0)  # a restarted publisher's first stamp, already accepted
    with pytest.raises(RejectedInput) as info:
        check.check([0, 0, 0], stamp=1e9)
    assert info.value.reason == "stamp_jump"
    assert check.check([0, 0, 0], stamp=0.005) == (0.0, 0.0, 0.0)


def test_dropout_monitor_counts_missing_samples_and_holds_degraded_in_sample_time():
    monitor = DropoutMonitor(period=0.005, hold=1.0)
    for k in range(10):
        assert monitor.observe(k * 0.005) == 0
    assert not monitor.degraded
    assert monitor.observe(20 * 0.005) == 10  # samples 10..19 missing
    assert monitor.degraded and monitor.gaps == 1 and monitor.missing == 10
    monitor.observe(20 * 0.005 + 0.999)  # jittered sample more than 1.5 periods later
    assert monitor.gaps == 2
    for k in range(1, 400):
        monitor.observe(1.099 + k * 0.005)
    assert not monitor.degraded  # 1 s of sample time without a gap
    monitor.flag(3.0)
    monitor.observe(3.0)
    assert monitor.degraded


def test_supervisor_latches_on_a_sample_time_gap_and_on_the_wall_clock():
    sup = TorqueSupervisor(estimate_timeout=0.5, fall_pitch=1.0)
    assert sup.on_sample(0.0, 0.1, now=100.0)
    assert not sup.check_clock(100.4)
    assert sup.on_sample(0.4, 0.1, now=100.4)
    assert not sup.on_sample(1.0, 0.1, now=100.5)  # 0.6 s of sample time skipped
    assert sup.latch.reason == "stale_estimate"
    ok, message = sup.reset(now=200.0)
    assert ok and "stale_estimate" in message and not sup.latch.active
    assert not sup.check_clock(300.0)  # re-armed by the next samples, as at start-up
    assert sup.on_sample(5.0, 0.0, now=300.0)  # no gap check across the reset either
    assert sup.on_sample(5.005, 0.0, now=300.005)
    assert not sup.check_clock(300.5)
    assert sup.check_clock(300.51)  # nothing for 0.505 s of wall time
    assert not sup.on_sample(5.01, 0.0, now=300.6)  # stays latched: no implicit resume


def test_supervisor_wall_clock_check_waits_while_the_driver_primes_its_first_sample():
    """A driver republishes sample 0 (plant held) until its own links match: however long
    that takes, the wall-clock check arms only once the samples advance."""
    sup = TorqueSupervisor(estimate_timeout=0.5, fall_pitch=1.0)
    assert sup.on_sample(0.0, 0.1, now=100.0)
    assert not sup.check_clock(102.0) and not sup.latch.active  # waited 2 s on sample 0
    assert sup.on_sample(0.0, 0.1, now=102.1)  # a resend of sample 0
    assert not sup.check_clock(103.0)
    assert sup.on_sample(0.005, 0.1, now=103.1)  # the plant runs: armed from here on
    assert not sup.check_clock(103.6)
    assert sup.check_clock(103.61) and sup.latch.reason == "stale_estimate"


def test_supervisor_wall_clock_check_waits_for_the_first_sample():
    sup = TorqueSupervisor(estimate_timeout=0.5, fall_pitch=1.0)
    assert not sup.check_clock(1e9) and not sup.latch.active
    assert sup.stale_for(0.0) == math.inf


@pytest.mark.parametrize("psi", [1.2, -1.01, math.nan])
def test_supervisor_latches_on_a_fall_and_refuses_reset_while_down(psi):
    sup = TorqueSupervisor(estimate_timeout=0.0, fall_pitch=1.0)
    assert not sup.on_sample(0.0, psi, now=0.0)
    assert sup.latch.reason == "fallen"
    ok, message = sup.reset(now=1.0)
    assert not ok and "refused" in message and sup.latch.active
    assert not sup.on_sample(10.0, 0.0, now=2.0)  # timeout 0: no stale checks
    assert sup.latch.reason == "fallen"
    assert sup.reset(now=3.0)[0] and sup.on_sample(10.005, 0.0, now=3.0)


def test_supervisor_invalid_estimate():
    sup = TorqueSupervisor(estimate_timeout=0.5, fall_pitch=1.0)
    sup.invalid()
    assert not sup.on_sample(0.0, 0.0, now=0.0) and sup.latch.reason == "invalid_estimate"


def test_mean_max_window():
    stats = MeanMax()
    assert stats.take() == (0.0, 0.0)
    for value in (1.0, 3.0, 2.0):
        stats.add(value)
    assert stats.take() == (2.0, 3.0)
    assert stats.take() == (0.0, 0.0)
