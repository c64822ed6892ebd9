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

from twsbr_testing import stalls
from twsbr_testing.stalls import (
    CPU_STEAL_S,
    MACHINE_STALL_S,
    USER_HZ,
    StallWatch,
    cpu_ticks,
    rerun_after_machine_stall,
    steal_fraction,
    steal_ticks,
    worst_stolen_s,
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


def test_worst_stolen_is_the_most_one_cpu_lost_between_first_and_last() -> None:
    assert worst_stolen_s([]) == 0.0
    assert worst_stolen_s([(0.0, {0: 5, 1: 7})]) == 0.0
    samples = [(0.0, {0: 5, 1: 7}), (0.5, {0: 6, 1: 9}), (1.0, {0: 8, 1: 27})]
    assert worst_stolen_s(samples) == pytest.approx(20 / USER_HZ)
    assert worst_stolen_s(samples[:2]) == pytest.approx(2 / USER_HZ)
    # A CPU that appeared (hot-plugged) between the samples is left out.
    assert worst_stolen_s([(0.0, {0: 5}), (1.0, {0: 6, 1: 500})]) == pytest.approx(1 / USER_HZ)


def test_steal_ticks_has_every_cpu_of_cpu_ticks() -> None:
    ticks = steal_ticks()
    assert set(os.sched_getaffinity(0)) <= set(ticks)
    for cpu, stolen in ticks.items():
        assert 0 <= stolen <= cpu_ticks(cpu)[0]


def fake_steal(monkeypatch: pytest.MonkeyPatch, per_sample: int) -> None:
    """steal_ticks as if the hypervisor took ``per_sample`` ticks of CPU 0 between reads."""
    count = iter(range(10**9))
    monkeypatch.setattr(stalls, 'steal_ticks', lambda: {0: per_sample * next(count), 1: 0})


def test_a_cpu_stolen_for_long_is_a_stall_and_a_failure_is_run_once_more(
        monkeypatch: pytest.MonkeyPatch) -> None:
    fake_steal(monkeypatch, per_sample=5)  # 5 ticks (50 ms) per 50 ms sample: all of CPU 0
    with StallWatch() as watch:
        time.sleep(0.5)
    assert watch.worst < MACHINE_STALL_S  # the sleeper saw nothing
    assert watch.worst_steal >= CPU_STEAL_S and watch.stalled()

    calls = []

    @rerun_after_machine_stall
    def fails_once() -> None:
        calls.append(1)
        time.sleep(0.5)
        if len(calls) == 1:
            raise AssertionError('fell')

    fails_once()
    assert len(calls) == 2


def test_a_little_steal_is_no_stall(monkeypatch: pytest.MonkeyPatch) -> None:
    fake_steal(monkeypatch, per_sample=0)
    with StallWatch() as watch:
        time.sleep(0.3)
    assert watch.worst_steal == 0.0

    @rerun_after_machine_stall
    def fails() -> None:
        time.sleep(0.3)
        raise AssertionError('fell')

    with pytest.raises(AssertionError, match='fell'):
        fails()
