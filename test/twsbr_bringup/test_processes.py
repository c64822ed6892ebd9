"""twsbr_bringup.processes on real child processes: which exited early; stop_processes sends
SIGINT first, and a process that hangs is asked for its stacks (SIGUSR1), then terminated,
then killed."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys

import pytest

from twsbr_bringup.processes import (
    NATIVE_FRAMES,
    SIGINT_TIMEOUT_S,
    TEARDOWN_S,
    exited_early,
    stop_processes,
)
from twsbr_common.runtime import EXIT_WAITS_S

#: A child that installs its handlers, says so, and sleeps; ``IGNORE`` names the signals it
#: ignores (a node hung at shutdown ignores SIGINT in effect).
CHILD = r"""
import faulthandler, signal, sys, time
for name in sys.argv[1:]:
    signal.signal(getattr(signal, name), signal.SIG_IGN)
faulthandler.register(signal.SIGUSR1, all_threads=True)
print('ready', flush=True)
def waiting_for_ever():
    while True:
        time.sleep(0.05)
waiting_for_ever()
"""


def _start(*ignored: str) -> subprocess.Popen[str]:
    p = subprocess.Popen([sys.executable, '-c', CHILD, *ignored], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout is not None and p.stdout.readline() == 'ready\n'
    return p


def test_each_process_is_stopped_and_the_hung_ones_say_where(
    capsys: pytest.CaptureFixture[str]
) -> None:
    done = subprocess.Popen([sys.executable, '-c', 'raise SystemExit(3)'])
    done.wait()
    procs = {
        'stops': _start(),
        'hangs': _start('SIGINT'),  # SIGTERM stops it
        'stubborn': _start('SIGINT', 'SIGTERM'),  # only SIGKILL does
        'done': done,
    }
    codes = stop_processes(procs, sigint_timeout=1.0)
    assert codes['done'] == 3  # had exited: its status is kept
    assert codes['stops'] == -signal.SIGINT  # Python's exit on an unhandled SIGINT
    assert codes['hangs'] is None and procs['hangs'].returncode == -signal.SIGTERM
    assert codes['stubborn'] is None and procs['stubborn'].returncode == -signal.SIGKILL
    for name in ('hangs', 'stubborn'):  # the stacks, from faulthandler, before SIGTERM
        stderr = procs[name].stderr.read()
        assert 'waiting_for_ever' in stderr and 'most recent call first' in stderr, stderr
    assert 'most recent call first' not in procs['stops'].stderr.read()  # not asked
    native = capsys.readouterr().err  # and below them, the native stacks gdb found
    if shutil.which('gdb') is not None:
        for name in ('hangs', 'stubborn'):
            assert f'native stacks of {name} (pid {procs[name].pid})' in native, native
        assert 'native stacks of stops' not in native and 'Thread 1' in native, native
        # The innermost frames only (a failure message keeps the end of the output).
        assert '#0 ' in native and f'#{NATIVE_FRAMES} ' not in native, native
    for p in procs.values():
        for stream in (p.stdout, p.stderr):
            if stream is not None:
                stream.close()


def test_a_simulator_that_ends_the_run_is_not_a_node_that_exited_early() -> None:
    # The launcher looks at the simulator, then at the others: a simulator that ends the run
    # between the two looks (a clean-clone CI run) is its normal end, not an early exit.
    def start(code: str) -> subprocess.Popen[bytes]:
        return subprocess.Popen([sys.executable, '-c', code])

    procs = {'sim': start('pass'), 'observer': start('raise SystemExit(3)'),
             'controller': start('import time; time.sleep(30)')}
    try:
        procs['sim'].wait(10)
        procs['observer'].wait(10)
        assert exited_early(procs) == {'observer': 3}
    finally:
        procs['controller'].kill()
        procs['controller'].wait(10)


def test_a_node_is_given_its_own_exit_waits_and_the_teardown(
    capsys: pytest.CaptureFixture[str]
) -> None:
    """A node whose subscriber never acknowledges waits :data:`EXIT_WAITS_S` before it tears
    down (twsbr_common.runtime): stopping it must not call that a hang."""
    assert SIGINT_TIMEOUT_S >= EXIT_WAITS_S + TEARDOWN_S
    slow = EXIT_WAITS_S + 0.5 * TEARDOWN_S  # its waits ran out, then a slow teardown [s]
    code = ('import signal, sys, time\n'
            f'signal.signal(signal.SIGINT, lambda *_: (time.sleep({slow}), sys.exit(0)))\n'
            "print('ready', flush=True)\n"
            'while True:\n    time.sleep(0.05)\n')
    p = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None and p.stdout.readline() == 'ready\n'
    try:
        assert stop_processes({'controller': p}) == {'controller': 0}
        assert 'hung at exit' not in capsys.readouterr().err
    finally:
        p.stdout.close()


def test_the_readme_states_the_stop_timeouts() -> None:
    from twsbr_common.runtime import ACK_WAIT_S, EXECUTOR_SHUTDOWN_S
    from twsbr_testing.paths import README

    text = ' '.join(README.read_text().split())
    assert (f'A node gets {SIGINT_TIMEOUT_S:g} s from its SIGINT to exit: its own waits at exit '
            f'({EXECUTOR_SHUTDOWN_S:g} s for the executor, up to {ACK_WAIT_S:g} s for its '
            f"reliable subscribers' acknowledgements) and {TEARDOWN_S:g} s to tear down") in text
    assert f'did not exit within {SIGINT_TIMEOUT_S:g} s of SIGINT' in text
