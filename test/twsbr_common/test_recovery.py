"""twsbr_common.recovery: a restarted publisher's new time base, the observer's reset rule."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from twsbr_common.recovery import (
    RESTART_BACK_S,
    RESTART_QUIET_S,
    RUNNING_WITHIN_S,
    TimeBase,
    observer_reset_refusal,
    sequence_number,
)
from twsbr_core.safety import RejectedInput, VectorCheck

PERIOD = 0.005


def stream(base: TimeBase, start: float, n: int, wall: float, sequence: int = 1) -> float:
    """``n`` accepted samples from ``start`` [s], one period apart in stamps and wall time;
    returns the wall time of the last one."""
    for k in range(n):
        assert not base.is_new(start + k * PERIOD, wall + k * PERIOD, sequence + k)
        base.accepted(start + k * PERIOD, wall + k * PERIOD, sequence + k)
    return wall + (n - 1) * PERIOD


def test_a_stamp_far_back_after_a_silence_is_a_new_time_base() -> None:
    base = TimeBase()
    last_wall = stream(base, 2.0, 200, 100.0)  # stamps 2.0 ... 2.995 s
    # The restarted driver's sample 0, 1.5 s of silence later (a new publisher: sequence 1).
    assert base.is_new(0.0, last_wall + 1.5, 1)
    # Without the silence it is a stray or an impostor, whatever its sequence number.
    assert not base.is_new(0.0, last_wall + RESTART_QUIET_S / 2, 1)
    # Far back alone suffices (a forwarding node in between keeps counting on).
    assert base.is_new(0.0, last_wall + 1.5, 10_000)
    assert base.is_new(0.0, last_wall + 1.5, None)


def test_a_little_back_is_a_restart_only_with_a_new_publisher() -> None:
    base = TimeBase()
    last_wall = stream(base, 0.0, 40, 100.0, sequence=1)  # stamps up to 0.195 s
    back = 0.195 - RESTART_BACK_S / 4
    quiet = last_wall + 2 * RESTART_QUIET_S
    assert base.is_new(back, quiet, 1)  # sequence counts from 1 again: a new publisher
    assert not base.is_new(back, quiet, 41)  # the same publisher, late: not a restart
    assert not base.is_new(back, quiet, None)  # unknown publisher: only far back counts


def test_reordered_duplicated_and_resent_samples_are_no_restart() -> None:
    base = TimeBase()
    last_wall = stream(base, 1.0, 10, 100.0)
    last = 1.0 + 9 * PERIOD
    assert not base.is_new(last, last_wall + 1.0, 3)  # a resend: the same stamp
    assert not base.is_new(last + PERIOD, last_wall + 1.0, 3)  # ahead
    assert not base.is_new(last - 4 * PERIOD, last_wall + PERIOD, 11)  # overtaken


@given(
    steps=st.lists(
        st.tuples(st.floats(-RESTART_BACK_S, 0.05), st.floats(0.0, 5.0)),
        min_size=1, max_size=60,
    )
)
def test_a_live_stream_never_restarts(steps: list[tuple[float, float]]) -> None:
    """One publisher (its sequence counting on) that reorders by at most ``back`` and may
    stall for any time never starts a new time base."""
    base = TimeBase()
    stamp, wall = 10.0, 0.0
    base.accepted(stamp, wall, 1)
    for seq, (step, gap) in enumerate(steps, start=2):
        stamp += step
        wall += gap
        assert not base.is_new(stamp, wall, seq)
        base.accepted(stamp, wall, seq)


def test_admit_records_only_what_passed_its_check() -> None:
    check = VectorCheck((), 1)
    base = TimeBase()
    for k in range(10):
        base.admit(3.0 + k * PERIOD, 50.0 + k * PERIOD, k + 1,
                   lambda new, t=3.0 + k * PERIOD: check.check([0.0], None, t, new_time_base=new))
    # Far back, after a silence, but malformed: rejected, and the time base is unchanged.
    with pytest.raises(RejectedInput):
        base.admit(0.0, 60.0, 1, lambda new: check.check([0.0, 1.0], None, 0.0,
                                                         new_time_base=new))
    assert base.restarts == 0
    # Far back, after a silence, well formed: accepted as a new time base, not as stamp_order.
    values, new = base.admit(0.0, 60.0, 1, lambda new: check.check([2.0], None, 0.0,
                                                                  new_time_base=new))
    assert values == (2.0,) and new and base.restarts == 1
    assert dict(check.rejected) == {"length": 1}
    # From there the new time base is the stamp order.
    with pytest.raises(RejectedInput, match="stamp"):
        base.admit(0.0 - PERIOD, 60.0 + PERIOD, 2, lambda new: check.check(
            [0.0], None, -PERIOD, new_time_base=new))
    assert base.restarts == 1


def test_sequence_number_of_message_info() -> None:
    assert sequence_number({"publication_sequence_number": 7}) == 7
    assert sequence_number({"publication_sequence_number": 0}) is None  # not supported
    assert sequence_number({}) is None and sequence_number(None) is None


def test_observer_reset_refused_only_on_a_running_healthy_loop() -> None:
    refusal = observer_reset_refusal(0.01, has_estimate=True, degraded=False)
    assert refusal is not None and "--observer" in refusal and refusal.startswith("refused")
    assert observer_reset_refusal(None, has_estimate=False, degraded=False) is None  # no data
    assert observer_reset_refusal(RUNNING_WITHIN_S + 0.1, True, False) is None  # silent
    assert observer_reset_refusal(0.01, has_estimate=True, degraded=True) is None
    assert observer_reset_refusal(0.01, has_estimate=False, degraded=False) is None
