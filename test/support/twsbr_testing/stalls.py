"""Machine stalls: whether a failed real-time test ran while the whole machine stood still.

On a shared 2-core VM every process of a graph can be descheduled at once for a fifth of a
second or more; a real-time run then fails for reasons no node controls (its watchdogs fire
as designed). :func:`rerun_after_machine_stall` runs such a test once more, and only then.
The hypervisor's share of a CPU (:func:`cpu_ticks`, steal time) tells the same for one CPU
over an interval, where a stall of the whole machine is too coarse a test.
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

#: A sleeping thread of the test process that wakes this much later than asked [s] means the
#: machine stalled (every process of the graph with it): nothing a node does can make a 5 ms
#: sleep in another process overrun by a fifth of a second on an otherwise idle machine.
MACHINE_STALL_S = 0.2


class StallWatch:
    """The machine's worst stall during a ``with`` block: a thread sleeps ``period`` [s] in a
    loop and keeps the largest overrun of its wake-up [s] (:attr:`worst`)."""

    def __init__(self, period: float = 0.005) -> None:
        self.period = period
        self.worst = 0.0
        self._stop = threading.Event()
        self._watching = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)

    def _watch(self) -> None:
        while not self._stop.is_set():
            start = time.monotonic()
            self._watching.set()
            time.sleep(self.period)
            self.worst = max(self.worst, time.monotonic() - start - self.period)

    def __enter__(self) -> StallWatch:
        # Only once the thread is in its first sleep: a stall before it started would be
        # missed (a clean-clone CI run: the test process stopped right after the start).
        self._thread.start()
        self._watching.wait(timeout=5.0)
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)


def rerun_after_machine_stall(test: Callable[..., None]) -> Callable[..., None]:
    """Run a real-time test once more when it failed while the machine stalled for at least
    :data:`MACHINE_STALL_S` (:class:`StallWatch`); all its claims must hold on that run. A
    failure without such a stall fails at once. (A clean-clone CI run: two fault runs fell
    within a minute of each other on an otherwise green suite.)"""

    @functools.wraps(test)
    def attempt(*args: Any, **kwargs: Any) -> None:
        with StallWatch() as stalls:
            try:
                test(*args, **kwargs)
                return
            except AssertionError as failure:
                print(f'\n[machine] worst stall of a 5 ms sleep: {stalls.worst:.3f} s')
                if stalls.worst < MACHINE_STALL_S:
                    raise
                print(f'the machine stalled for {stalls.worst:.3f} s during a failed run '
                      f'({str(failure)[:300]}); running it once more')
        test(*args, **kwargs)

    return attempt


def cpu_ticks(cpu: int) -> tuple[int, int]:
    """(stolen, total) clock ticks (``USER_HZ``, 10 ms) of CPU ``cpu`` since boot, from
    ``/proc/stat``.

    Stolen ("steal"): time the hypervisor ran something else while this virtual CPU had work
    to do. A shared VM's host takes a CPU away for tens of milliseconds at a time (measured
    here: 22 % of a 2 s interval of the network bed's robot CPU, while the VM itself left that
    CPU 25 % idle), which no scheduling inside the VM can prevent; a real-time test measures
    it so that it is not taken for an effect of what the test varies. (0, 0) when the kernel
    does not report the CPU.
    """
    with open('/proc/stat') as stat:
        for line in stat:
            name, *fields = line.split()
            if name == f'cpu{cpu}':
                ticks = [int(f) for f in fields[:8]]  # user .. steal (guest is in user)
                return ticks[7], sum(ticks)
    return 0, 0


def steal_fraction(ticks: Sequence[tuple[int, int]]) -> float:
    """Stolen share of the summed (stolen, total) tick pairs (0 when they hold no time)."""
    total = sum(t for _, t in ticks)
    return sum(s for s, _ in ticks) / total if total else 0.0
