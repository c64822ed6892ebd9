"""When a plant driver publishes, steps, starts its clock and stops: ROS-free start-up logic.

A plant driver (the model simulator ``twsbr_sim``, the MuJoCo plant) goes through four phases:

``waiting``
    for the graph: the node's discovery check (publishers / subscribers of every topic of the
    loop) must hold for ``grace`` seconds before sample 0 is published.
``priming``
    sample 0 is out and the plant is held (not integrated, no torque applied). Sample 0 is
    published again (downstream answers a repeated stamp idempotently) until the loop has
    answered it end to end:

    * lockstep: the command for sample 0 (stamped t_0, or, for unstamped commands, the first
      one, after a quiet ``drain`` when sample 0 went out more than once, since each
      publication yields one command), and the recorder's ``recorder_ready`` when waited for;
    * real time (``wait_for_answer``): a ``control_effort`` stamped t_0 (proof that
      measurement -> observer -> reference -> controller -> driver is matched) and
      ``recorder_ready`` when waited for, then a command on the driver's own actuation input
      received after both (proof that that link is matched too): the clock starts on that
      command, never on an older one. Sample 0 goes out again right after the answer and after
      ``recorder_ready`` (so a command follows at once) and every ``priming_period``, which
      keeps the wall-clock watchdogs downstream fed while the driver waits: the controller's
      stale estimate (0.5 s) and the actuation path's own command watchdog (the ros2_control
      adapter's ``hold_timeout``, 0.2 s). A clean-clone CI run started the MuJoCo plant on
      zero torque: the recorder was ready 1.2 s after the loop closed, sample 0 went out
      every 0.2 s, the adapter's 0.2 s watchdog had zeroed the effort between two of them, and
      the clock started on that held zero.
``running``
    lockstep: each command for the current sample steps the plant; with no command for
    ``command_timeout`` the sample is published again (stamped commands) or a stall is only
    reported (unstamped commands: a duplicate would shift the count). Real time: the node's
    wall-clock timer integrates under the latest command (zero-order hold).
``finished``
    end of the scenario or a fall.

:class:`DriverLogic` only decides; the node (:mod:`twsbr_common.plant_driver`) measures,
publishes and integrates as told. Times ``now`` are seconds on the caller's steady clock.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

#: Seconds the graph must stay connected before sample 0 is published (lets the matching of
#: every publisher/subscriber pair finish, which the graph counts do not guarantee).
BARRIER_GRACE_S = 0.5
#: Period [s] of the republication of sample 0 while priming: half the ros2_control adapter's
#: default 0.2 s ``hold_timeout`` (its command watchdog must not zero the effort between two
#: answers), far below the controller's 0.5 s ``estimate_timeout`` (no stale-estimate latch).
PRIMING_PERIOD_S = 0.1
#: Unstamped lockstep commands: quiet time [s] after the last republication of sample 0 (and
#: the last command) before the command count starts.
DRAIN_S = 0.3


class Phase(enum.Enum):
    """Where a plant driver is (see the module docstring)."""

    WAITING = 'waiting'
    PRIMING = 'priming'
    RUNNING = 'running'
    FINISHED = 'finished'


class Do(enum.Enum):
    """What the node must do now."""

    NOTHING = enum.auto()
    PUBLISH_FIRST = enum.auto()  # measure sample 0 and publish it (priming starts)
    RESEND = enum.auto()  # publish the current sample again (priming cadence, quietly)
    RESEND_STALLED = enum.auto()  # publish it again and warn: no command for command_timeout
    WARN_STALLED = enum.auto()  # warn only: no command for command_timeout (unstamped)
    STEP = enum.auto()  # lockstep: integrate the current sample under ``command``, go on
    START_CLOCK = enum.auto()  # real time: start the wall-clock ticks, holding ``command``


@dataclass(frozen=True)
class DriverRules:
    """How one plant driver starts and steps.

    Attributes:
        lockstep: commands advance the plant sample by sample (else a wall-clock timer does).
        stamped_commands: lockstep commands carry the stamp of their sample (``control_effort``);
            False: unstamped (``/<controller>/commands``), paired with samples by count.
        wait_for_answer: real time: start only on a command after the primed round trip
            (see the module docstring); False starts the clock right after sample 0.
        wait_for_recorder: also wait for ``recorder_ready`` (a recorder saw all of sample 0).
        command_timeout: [s] lockstep: a sample without a command for this long is stalled.
        grace: [s] the graph must be ready for this long before sample 0 (0 = at once).
        priming_period: [s] republication period of sample 0 while priming.
        drain: [s] unstamped lockstep commands: quiet time before counting (see above).
    """

    lockstep: bool
    stamped_commands: bool
    wait_for_answer: bool
    wait_for_recorder: bool
    command_timeout: float
    grace: float = BARRIER_GRACE_S
    priming_period: float = PRIMING_PERIOD_S
    drain: float = DRAIN_S


class DriverLogic:
    """The decisions of a plant driver (see the module docstring); one instance per run.

    The node reports events (:meth:`on_watchdog` every few tens of ms, :meth:`on_command`,
    :meth:`on_answer`, :meth:`on_recorder_ready`) and does what the returned :class:`Do`
    says. ``command`` holds the command to step with (lockstep) or to hold (real time), as
    given by the node: a (C_L, C_R) or joint-effort pair [N m].
    """

    def __init__(self, rules: DriverRules) -> None:
        self.rules = rules
        self.phase = Phase.WAITING
        self.command: tuple[float, float] | None = None
        self.answered = not (rules.wait_for_answer and not rules.lockstep)
        self.recorder_ready = not rules.wait_for_recorder
        self.republished = False  # sample 0 went out more than once
        self._ready_since: float | None = None
        self._last_publish = -math.inf
        self._last_command = -math.inf
        self._last_progress = -math.inf

    # ------------------------------------------------------------------------------------
    def on_watchdog(self, now: float, graph_ready: bool) -> Do:
        """Periodic check; ``graph_ready``: the node's discovery check holds (waiting only)."""
        if self.phase is Phase.WAITING:
            if not graph_ready:
                self._ready_since = None
                return Do.NOTHING
            if self._ready_since is None:
                self._ready_since = now
            if now - self._ready_since < self.rules.grace:
                return Do.NOTHING
            self.phase = Phase.PRIMING
            return self._published(now, Do.PUBLISH_FIRST)
        if self.phase is Phase.PRIMING:
            return self._prime(now)
        stalled = now - self._last_progress > self.rules.command_timeout
        if self.phase is Phase.RUNNING and self.rules.lockstep and stalled:
            self._last_progress = now
            if self.rules.stamped_commands:
                return self._published(now, Do.RESEND_STALLED)
            return Do.WARN_STALLED
        return Do.NOTHING

    def _prime(self, now: float) -> Do:
        rules = self.rules
        if rules.lockstep:
            if self._lockstep_ready(now):
                return self._run(now, Do.STEP)
            if not self.recorder_ready and now - self._last_publish > rules.priming_period:
                self.republished = True
                return self._published(now, Do.RESEND)
            if self.command is None and now - self._last_publish > rules.command_timeout:
                self.republished = True
                return self._published(now, Do.RESEND_STALLED)
            return Do.NOTHING
        if not rules.wait_for_answer and self.recorder_ready:
            return self._run(now, Do.START_CLOCK)
        if now - self._last_publish > rules.priming_period:
            self.republished = True
            return self._published(now, Do.RESEND)
        return Do.NOTHING

    def accepts(self, stamp_ns: int | None, current_ns: int) -> bool:
        """Whether a command stamped ``stamp_ns`` (None: unstamped) is for the current sample
        (stamped lockstep commands must carry its stamp; nothing counts before sample 0 or
        after the end)."""
        if self.phase not in (Phase.PRIMING, Phase.RUNNING):
            return False
        stamped = self.rules.lockstep and self.rules.stamped_commands
        return not stamped or stamp_ns == current_ns

    def on_command(self, now: float, value: tuple[float, float], stamp_ns: int | None,
                current_ns: int) -> Do:
        """A command arrived (stamped with ``stamp_ns``, or None); ``current_ns`` is the
        stamp of the current sample. Real time: it becomes the held command."""
        if not self.accepts(stamp_ns, current_ns):
            return Do.NOTHING
        self.command = value
        self._last_command = now
        if not self.rules.lockstep:
            if self.phase is Phase.PRIMING and self._realtime_ready():
                return self._run(now, Do.START_CLOCK)  # on this command, just received
            return Do.NOTHING
        if self.phase is Phase.RUNNING:
            self._last_progress = now
            return Do.STEP
        if self.recorder_ready and (self.rules.stamped_commands or not self.republished):
            return self._run(now, Do.STEP)
        return Do.NOTHING

    def on_answer(self, now: float, stamp_ns: int, current_ns: int) -> Do:
        """Real time: a stamped ``control_effort`` came back. For sample 0 while priming it
        closes the loop; sample 0 goes out again at once so that a command follows."""
        if (self.phase is not Phase.PRIMING or self.answered or self.rules.lockstep
                or stamp_ns != current_ns):
            return Do.NOTHING
        self.answered = True
        return self._published(now, Do.RESEND)

    def on_recorder_ready(self, now: float) -> Do:
        """``recorder_ready`` arrived."""
        self.recorder_ready = True
        if self.phase is not Phase.PRIMING:
            return Do.NOTHING
        if self.rules.lockstep:
            # Unstamped commands commit from the watchdog (after the drain).
            if self.rules.stamped_commands and self.command is not None:
                return self._run(now, Do.STEP)
            return Do.NOTHING
        if not self.rules.wait_for_answer:
            return self._run(now, Do.START_CLOCK)
        # The clock starts on the next command: sample 0 once more, so that one follows now.
        return self._published(now, Do.RESEND) if self.answered else Do.NOTHING

    def finish(self) -> None:
        """The run is over (end of the scenario, a fall)."""
        self.phase = Phase.FINISHED

    # ------------------------------------------------------------------------------------
    def waiting_for(self) -> list[str]:
        """What the start-up still waits for (empty once running): the logged reason."""
        if self.phase is Phase.WAITING:
            return ['the graph']
        if self.phase is not Phase.PRIMING:
            return []
        missing = []
        if self.rules.lockstep:
            if self.command is None:
                missing.append('the command for sample 0')
            elif not self.rules.stamped_commands and self.republished:
                missing.append(f'{self.rules.drain:g} s without commands (dropping the '
                               'duplicates of sample 0)')
        elif not self.answered:
            missing.append('control_effort stamped for sample 0 (the loop through observer, '
                           'reference and controller)')
        if not self.recorder_ready:
            missing.append('recorder_ready')
        if self.rules.wait_for_answer and self.answered and not self.rules.lockstep:
            missing.append('a command after ' + ('that' if self.recorder_ready else 'both')
                           + ' (the actuation path)')
        return missing

    # ------------------------------------------------------------------------------------
    def _lockstep_ready(self, now: float) -> bool:
        if self.command is None or not self.recorder_ready:
            return False
        if self.rules.stamped_commands or not self.republished:
            return True
        return now - max(self._last_publish, self._last_command) >= self.rules.drain

    def _realtime_ready(self) -> bool:
        """Real time: all but the command the clock starts on is in."""
        return self.recorder_ready and (self.answered or not self.rules.wait_for_answer)

    def _published(self, now: float, do: Do) -> Do:
        self._last_publish = now
        if do in (Do.PUBLISH_FIRST, Do.RESEND_STALLED):
            self._last_progress = now
        return do

    def _run(self, now: float, do: Do) -> Do:
        self.phase = Phase.RUNNING
        self._last_progress = now
        return do


def missing_text(missing: Sequence[str]) -> str:
    """``['the observer (subscriber of a)', 'the observer (publisher of b)', 'x']`` ->
    ``'the observer (subscriber of a, publisher of b); x'``: one group per node."""
    groups: dict[str, list[str]] = {}
    for item in missing:
        who, sep, what = item.partition(' (')
        groups.setdefault(who, [])
        if sep:
            groups[who].append(what.rstrip(')'))
    return '; '.join(f'{who} ({", ".join(whats)})' if whats else who
                     for who, whats in groups.items())


class LoopGate:
    """Zero effort until the loop is closed: the start-up of a driver that cannot hold its
    robot (the ros2_control adapter on wall time).

    The loop is closed once a ``control_effort`` comes back stamped with one of the last
    ``memory`` measurement stamps this driver published. Until then a wheel command is kept
    back: forwarded as it is if the stamped ``control_effort`` of the same controller output
    closes the loop within ``hold`` seconds (the controller publishes both back to back, in
    either order on the wire), else as zeros. After closing, commands pass unchanged. Every
    command gives exactly one output (one-to-one, as the driver contract wants).
    """

    ZERO = (0.0, 0.0)

    def __init__(self, hold: float = 0.05, memory: int = 1000) -> None:
        self.hold = hold
        self.closed = False
        self.zeroed = 0  # commands forwarded as zeros before the loop closed
        self._stamps: set[int] = set()
        self._order: deque[int] = deque()
        self._memory = memory
        self._pending: tuple[Sequence[float], float] | None = None  # (command, arrival)

    def measured(self, stamp_ns: int) -> None:
        """A measurement stamped ``stamp_ns`` went out."""
        if self.closed or stamp_ns in self._stamps:
            return
        self._stamps.add(stamp_ns)
        self._order.append(stamp_ns)
        if len(self._order) > self._memory:
            self._stamps.discard(self._order.popleft())

    def command(self, now: float, value: Sequence[float]) -> list[Sequence[float]]:
        """A wheel command arrived: the outputs to send now (zero, one or two)."""
        if self.closed:
            return [value]
        out = self._expire(now, force=True)
        self._pending = (value, now)
        return out

    def answer(self, stamp_ns: int) -> list[Sequence[float]]:
        """A stamped ``control_effort`` arrived: the outputs to send now."""
        if self.closed or stamp_ns not in self._stamps:
            return []
        self.closed = True
        self._stamps.clear()
        self._order.clear()
        pending, self._pending = self._pending, None
        return [] if pending is None else [pending[0]]

    def tick(self, now: float) -> list[Sequence[float]]:
        """Periodic: a command held back for longer than ``hold`` goes out as zeros."""
        return self._expire(now, force=False)

    def _expire(self, now: float, *, force: bool) -> list[Sequence[float]]:
        if self._pending is None or (not force and now - self._pending[1] < self.hold):
            return []
        self._pending = None
        self.zeroed += 1
        return [self.ZERO]
