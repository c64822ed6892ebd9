"""twsbr_testing.stalls.rerun_after_machine_stall: a failed real-time run is run once
more only when the machine itself stalled meanwhile (here: the test process stopped with
SIGSTOP for 0.4 s, as a descheduled VM stops every process); cpu_ticks and steal_fraction,
the hypervisor's share of one CPU."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from twsbr_testing.stalls import (
    MACHINE_STALL_S,
    StallWatch,
    cpu_ticks,
    rerun_after_machine_stall,
    steal_fraction,
)

STOPPED_S = 0.4


def stop_this_process(seconds: float) -> None:
    """SIGSTOP this process; a child sends SIGCONT after ``seconds``."""
    waker = subprocess.Popen(['sh', '-c', f'sleep {seconds}; kill -CONT {os.getpid()}'])
    os.kill(os.getpid(), signal.SIGSTOP)
    waker.wait(timeout=10)


def test_a_stopped_process_is_a_stall_and_an_idle_one_is_not() -> None:
    with StallWatch() as idle:
        subprocess.run(['sleep', '0.3'], check=True)
    assert idle.worst < MACHINE_STALL_S
    with StallWatch() as stopped:
        stop_this_process(STOPPED_S)
    assert stopped.worst >= MACHINE_STALL_S


def test_a_failure_without_a_stall_fails_at_once() -> None:
    calls = []

    @rerun_after_machine_stall
    def fails() -> None:
        calls.append(1)
        raise AssertionError('fell')

    with pytest.raises(AssertionError, match='fell'):
        fails()
    assert len(calls) == 1


def test_a_failure_during_a_stall_is_run_once_more_and_must_pass() -> None:
    calls = []

    @rerun_after_machine_stall
    def fails_while_stalled() -> None:
        calls.append(1)
        if len(calls) == 1:
            stop_this_process(STOPPED_S)
            raise AssertionError('fell')

    fails_while_stalled()
    assert len(calls) == 2

    @rerun_after_machine_stall
    def always_fails() -> None:
        stop_this_process(STOPPED_S)
        raise AssertionError('fell again')

    with pytest.raises(AssertionError, match='fell again'):
        always_fails()


def test_cpu_ticks_count_up_and_an_unknown_cpu_has_none() -> None:
    cpu = min(os.sched_getaffinity(0))
    start, (stolen, total) = time.monotonic(), cpu_ticks(cpu)
    assert 0 <= stolen <= total and total > 0
    time.sleep(0.2)
    elapsed, (later_stolen, later_total) = time.monotonic() - start, cpu_ticks(cpu)
    # The CPU's time passes at USER_HZ ticks a second, busy or idle (the reads' own 10 ms
    # granularity either side).
    hz = os.sysconf('SC_CLK_TCK')
    assert later_stolen >= stolen
    assert abs((later_total - total) - elapsed * hz) <= 2 + 0.1 * elapsed * hz
    assert cpu_ticks(10**6) == (0, 0)


def test_steal_fraction_sums_the_intervals() -> None:
    assert steal_fraction([(1, 10), (3, 10)]) == pytest.approx(0.2)
    assert steal_fraction([(3, 100)]) == pytest.approx(0.03)
    assert steal_fraction([]) == 0.0
    assert steal_fraction([(0, 0)]) == 0.0


@given(st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 10**6))))
def test_steal_fraction_is_a_share(pairs: list[tuple[int, int]]) -> None:
    ticks = [(min(a, b), max(a, b)) for a, b in pairs]  # stolen <= total
    share = steal_fraction(ticks)
    assert 0.0 <= share <= 1.0
    assert share == 0.0 or any(s for s, _ in ticks)
