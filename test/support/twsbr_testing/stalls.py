"""Machine stalls: whether a failed real-time test ran while the whole machine stood still.

On a shared 2-core VM every process of a graph can be descheduled at once for a fifth of a
second or more; a real-time run then fails for reasons no node controls (its watchdogs fire
as designed); so can the processes on one CPU while the hypervisor runs something else on
it (steal time, :func:`cpu_ticks`), which a sleeper on the other CPU does not see.
:func:`rerun_after_machine_stall` runs such a test once more, and only then.
"""

from __future__ import annotations

import collections
import functools
import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

#: A sleeping thread of the test process that wakes this much later than asked [s] means the
#: machine stalled (every process of the graph with it): nothing a node does can make a 5 ms
#: sleep in another process overrun by a fifth of a second on an otherwise idle machine.
MACHINE_STALL_S = 0.2
#: The hypervisor taking one CPU this long [s] within :data:`STEAL_WINDOW_S` stalls the
#: processes on it the same way, while a sleeper on the other CPU may see nothing: half a
#: stall of the machine's two CPUs (typical here: under 0.01 s in a second; bursts of 0.44 s
#: in two seconds).
CPU_STEAL_S = 0.1
#: Window [s] of :data:`CPU_STEAL_S`, and how often [s] :class:`StallWatch` reads the steal.
STEAL_WINDOW_S = 1.0
STEAL_SAMPLE_S = 0.05
#: Clock ticks a second of /proc/stat.
USER_HZ = os.sysconf('SC_CLK_TCK')


class StallWatch:
    """The machine's worst stall during a ``with`` block: a thread sleeps ``period`` [s] in a
    loop and keeps the largest overrun of its wake-up [s] (:attr:`worst`), and every
    :data:`STEAL_SAMPLE_S` reads each CPU's steal time, keeping the most any one CPU lost to
    the hypervisor within :data:`STEAL_WINDOW_S` [s] (:attr:`worst_steal`)."""

    def __init__(self, period: float = 0.005) -> None:
        self.period = period
        self.worst = 0.0
        self.worst_steal = 0.0
        self._steal: collections.deque[tuple[float, dict[int, int]]] = collections.deque()
        self._stop = threading.Event()
        self._watching = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)

    def _watch(self) -> None:
        sampled = -math.inf
        while not self._stop.is_set():
            start = time.monotonic()
            if start - sampled >= STEAL_SAMPLE_S:
                sampled = start
                self._sample_steal(start)
            self._watching.set()
            time.sleep(self.period)
            self.worst = max(self.worst, time.monotonic() - start - self.period)

    def _sample_steal(self, now: float) -> None:
        self._steal.append((now, steal_ticks()))
        while now - self._steal[0][0] > STEAL_WINDOW_S:
            self._steal.popleft()
        self.worst_steal = max(self.worst_steal, worst_stolen_s(self._steal))

    def stalled(self) -> bool:
        """Whether the machine stalled (:data:`MACHINE_STALL_S`) or the hypervisor took one
        CPU for :data:`CPU_STEAL_S` within :data:`STEAL_WINDOW_S`."""
        return self.worst >= MACHINE_STALL_S or self.worst_steal >= CPU_STEAL_S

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
    """Run a real-time test once more when it failed while the machine stalled
    (:meth:`StallWatch.stalled`: a sleep woke :data:`MACHINE_STALL_S` late, or the hypervisor
    took one CPU for :data:`CPU_STEAL_S` within a second); all its claims must hold on that
    run. A failure without such a stall fails at once. (A clean-clone CI run: two fault runs
    fell within a minute of each other on an otherwise green suite.)"""

    @functools.wraps(test)
    def attempt(*args: Any, **kwargs: Any) -> None:
        with StallWatch() as stalls:
            try:
                test(*args, **kwargs)
                return
            except AssertionError as failure:
                print(f'\n[machine] worst stall of a 5 ms sleep: {stalls.worst:.3f} s; most '
                      f'of one CPU stolen within {STEAL_WINDOW_S:g} s: {stalls.worst_steal:.2f} s')
                if not stalls.stalled():
                    raise
                print(f'the machine stalled during a failed run ({str(failure)[:300]}); '
                      'running it once more')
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
    ticks = _proc_stat_cpus().get(cpu)
    return (ticks[7], sum(ticks)) if ticks else (0, 0)


def steal_ticks() -> dict[int, int]:
    """Stolen clock ticks (``USER_HZ``) since boot of every CPU (:func:`cpu_ticks`)."""
    return {cpu: ticks[7] for cpu, ticks in _proc_stat_cpus().items()}


def worst_stolen_s(samples: Sequence[tuple[float, dict[int, int]]]) -> float:
    """The most any one CPU lost to the hypervisor [s] between the first and the last of
    ``samples`` ((time [s], :func:`steal_ticks`) pairs, oldest first)."""
    if len(samples) < 2:
        return 0.0
    (_, first), (_, last) = samples[0], samples[-1]
    stolen = (last[cpu] - first[cpu] for cpu in last.keys() & first.keys())
    return max(stolen, default=0) / USER_HZ


def _proc_stat_cpus() -> dict[int, list[int]]:
    """Per CPU: its /proc/stat ticks user, nice, system, idle, iowait, irq, softirq, steal
    (guest time is in user)."""
    cpus = {}
    with open('/proc/stat') as stat:
        for line in stat:
            name, *fields = line.split()
            if name.startswith('cpu') and name[3:].isdigit():
                cpus[int(name[3:])] = [int(f) for f in fields[:8]]
    return cpus


def steal_fraction(ticks: Sequence[tuple[int, int]]) -> float:
    """Stolen share of the summed (stolen, total) tick pairs (0 when they hold no time)."""
    total = sum(t for _, t in ticks)
    return sum(s for s, _ in ticks) / total if total else 0.0
