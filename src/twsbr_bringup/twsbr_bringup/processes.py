"""Stopping child node processes: SIGINT, then (for the ones that hang) their stacks, SIGTERM
and SIGKILL. One helper for ``twsbr-launch`` and the tests' graph harnesses.

A twsbr node exits on SIGINT within a second or two (its executor stops, it destroys its
node). One that does not is hung somewhere: it is asked for each thread's Python stack first
(SIGUSR1; every node registers it, :mod:`twsbr_common.runtime`), so its stderr says where,
then terminated.
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import time
from collections.abc import Iterable, Mapping

#: Seconds a node gets to exit after SIGINT, then after SIGTERM, then after SIGKILL.
SIGINT_TIMEOUT_S = 5.0
SIGTERM_TIMEOUT_S = 2.0
SIGKILL_TIMEOUT_S = 5.0
#: Seconds between SIGUSR1 and SIGTERM (faulthandler writes the stacks in its signal handler).
STACKS_S = 0.5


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
    (:data:`SIGTERM_TIMEOUT_S`), then SIGKILL. The status is None for those: the process did
    not stop on SIGINT (a hang at shutdown). A process that had exited keeps its status.
    """
    alive = [p for p in procs.values() if p.poll() is None]
    _signal_and_wait(alive, signal.SIGINT, sigint_timeout)
    hung = {name for name, p in procs.items() if p.poll() is None}
    if hung and ask_for_stacks:
        for name in hung:
            procs[name].send_signal(signal.SIGUSR1)
        time.sleep(STACKS_S)
    for sig, timeout in ((signal.SIGTERM, SIGTERM_TIMEOUT_S), (signal.SIGKILL, SIGKILL_TIMEOUT_S)):
        _signal_and_wait([p for p in procs.values() if p.poll() is None], sig, timeout)
    return {name: None if name in hung else p.returncode for name, p in procs.items()}
