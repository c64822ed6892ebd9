"""Child node processes: which of them exited early, and stopping them (SIGINT, then for the
ones that hang their stacks, SIGTERM and SIGKILL). One helper for ``twsbr-launch`` and the
tests' graph harnesses.

A twsbr node exits on SIGINT within a second or two (its executor stops, its reliable
subscribers acknowledge, it destroys its node), at worst within its own bounded waits
(:data:`~twsbr_common.runtime.EXIT_WAITS_S`: a subscriber that never acknowledges) and the
teardown after them. One that takes longer is hung somewhere: it is asked for each thread's
Python stack first (SIGUSR1; every node registers it, :mod:`twsbr_common.runtime`), so its
stderr says where, then terminated.
"""

from __future__ import annotations

import contextlib
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Mapping

from twsbr_common.runtime import EXIT_WAITS_S

#: Seconds a node gets to destroy its node, shut rclpy down and leave the interpreter after
#: its own exit waits. A clean-clone CI run stopped a controller whose subscriber (the
#: recorder, SIGSTOPped by the test) had not acknowledged: it waited its full 1 + 4 s and was
#: still exiting when the 5 s SIGINT timeout then in force ran out (SIGUSR1 found it past
#: Python's shutdown and killed it).
TEARDOWN_S = 3.0
#: Seconds a node gets to exit after SIGINT, then after SIGTERM, then after SIGKILL.
SIGINT_TIMEOUT_S = EXIT_WAITS_S + TEARDOWN_S
SIGTERM_TIMEOUT_S = 2.0
SIGKILL_TIMEOUT_S = 5.0
#: Seconds between SIGUSR1 and SIGTERM (faulthandler writes the stacks in its signal handler).
STACKS_S = 0.5
#: Seconds gdb gets to attach to a hung process and print its native stacks.
NATIVE_STACKS_TIMEOUT_S = 60.0
#: Innermost frames of each native stack printed: where it waits, not the interpreter below
#: (a clean-clone CI run's message kept the last 4000 characters of 36-frame stacks only).
NATIVE_FRAMES = 14


def exited_early(processes: Mapping[str, subprocess.Popen[bytes]]) -> dict[str, int]:
    """Name -> exit status of each process, other than the simulator, that has exited.

    The simulator ends a run (a harness reads its status first); it may exit between that
    look and this one, and a normal end must not be reported as a node that died early.
    """
    return {name: p.returncode for name, p in processes.items()
            if name != 'sim' and p.poll() is not None}


def print_native_stacks(name: str, pid: int) -> None:
    """Print the innermost :data:`NATIVE_FRAMES` native (C/C++) frames of each thread of process
    ``pid`` to stderr, if gdb is installed: a hang inside rclpy, rcl or the DDS is below the
    Python stacks."""
    gdb = shutil.which('gdb')
    if gdb is None:
        return
    try:
        out = subprocess.run([gdb, '-p', str(pid), '-batch', '-nx', '-ex',
                              f'thread apply all bt {NATIVE_FRAMES}'],
                             capture_output=True, text=True, timeout=NATIVE_STACKS_TIMEOUT_S,
                             check=False).stdout
    except (OSError, subprocess.TimeoutExpired) as exc:
        out = f'gdb failed: {exc}'
    print(f'--- native stacks of {name} (pid {pid}), hung at exit:\n{out}', file=sys.stderr,
          flush=True)


def _signal_and_wait(procs: Iterable[subprocess.Popen], sig: int, timeout: float) -> None:
    """Send ``sig`` to each and wait until all have exited or ``timeout`` [s] passed."""
    procs = list(procs)
    for p in procs:
        p.send_signal(sig)
    deadline = time.monotonic() + timeout
    for p in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(max(0.0, deadline - time.monotonic()))


def stop_processes(procs: Mapping[str, subprocess.Popen], sigint_timeout: float = SIGINT_TIMEOUT_S,
                   *, ask_for_stacks: bool = True) -> dict[str, int | None]:
    """Stop every live process of ``procs``; return each one's exit status.

    SIGINT to all; the ones still running ``sigint_timeout`` [s] later get SIGUSR1 (with
    ``ask_for_stacks``: a process without a SIGUSR1 handler dies of it), then SIGTERM
    (:data:`SIGTERM_TIMEOUT_S`; between them, their native stacks if gdb is installed:
    :func:`print_native_stacks`), then SIGKILL. The status is None for those: the process did
    not stop on SIGINT (a hang at shutdown). A process that had exited keeps its status.
    """
    alive = [p for p in procs.values() if p.poll() is None]
    _signal_and_wait(alive, signal.SIGINT, sigint_timeout)
    hung = {name for name, p in procs.items() if p.poll() is None}
    if hung and ask_for_stacks:
        for name in hung:
            procs[name].send_signal(signal.SIGUSR1)
        time.sleep(STACKS_S)
        for name in hung:
            if procs[name].poll() is None:
                print_native_stacks(name, procs[name].pid)
            else:  # faulthandler is gone once the interpreter finalizes: SIGUSR1 kills
                print(f'--- {name} (pid {procs[name].pid}) exited on SIGUSR1 with status '
                      f'{procs[name].returncode}: it was past its Python code (finalizing)',
                      file=sys.stderr, flush=True)
    for sig, timeout in ((signal.SIGTERM, SIGTERM_TIMEOUT_S), (signal.SIGKILL, SIGKILL_TIMEOUT_S)):
        _signal_and_wait([p for p in procs.values() if p.poll() is None], sig, timeout)
    return {name: None if name in hung else p.returncode for name, p in procs.items()}
