"""twsbr_testing.stalls.rerun_after_machine_stall: a failed real-time run is run once
more only when the machine itself stalled meanwhile (here: the test process stopped with
SIGSTOP for 0.4 s, as a descheduled VM stops every process)."""

from __future__ import annotations

import os
import signal
import subprocess

import pytest

from twsbr_testing.stalls import MACHINE_STALL_S, StallWatch, rerun_after_machine_stall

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
