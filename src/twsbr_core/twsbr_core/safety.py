"""Input validation, watchdogs and a latched fault: what keeps a node safe under bad input.

ROS-free so the same checks run in every node and in tests. A rejected input is counted by
reason (for ``/diagnostics``) and never raises into a callback; a fault latches until an
explicit reset (a ``std_srvs/Trigger`` service in the nodes).
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import chain

#: The largest finite float: the bound of an entry without a limit.
_FLOAT_MAX = sys.float_info.max

#: |value| beyond which a coordinate is absurd rather than merely bad: x [m], psi [rad]
#: (upside down at most), delta [rad] (about 1600 turns).
POSITION_LIMITS = (1.0e3, math.pi, 1.0e4)
#: |value| beyond which a rate is absurd: x' [m/s], psi' [rad/s], delta' [rad/s].
RATE_LIMITS = (1.0e2, 1.0e3, 1.0e3)
#: |value| beyond which an acceleration is absurd: x'' [m/s^2], psi'' / delta'' [rad/s^2].
ACCELERATION_LIMITS = (1.0e4, 1.0e4, 1.0e4)
#: |alpha| beyond which a slope [rad] is absurd (a wall).
SLOPE_LIMIT = math.pi / 2
#: |torque| [N m] beyond which an effort is absurd in any message (the actuators' own limit
#: is a parameter of the nodes that apply it).
EFFORT_LIMIT = 1.0e4


class RejectedInput(ValueError):  # noqa: N818 (a rejection, not an error of ours)
    """An input was refused; ``reason`` is a short stable key for counters."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass
class VectorCheck:
    """Checks one named vector message (e.g. JointState positions).

    Attributes:
        names: expected names in order (empty: no name check).
        length: expected number of values.
        limits: |value| limits per entry (inf: no limit), SI units.
        max_age: reject a sample older than this [s] against the receiver's clock (inf: off).
        max_jump: reject a stamp more than this [s] ahead of the last accepted one (inf: off);
            a far-future stamp would otherwise make every later, genuine sample "go backwards".
    """

    names: Sequence[str]
    length: int
    limits: Sequence[float] = ()
    max_age: float = math.inf
    max_jump: float = math.inf
    rejected: Counter[str] = field(default_factory=Counter)
    accepted: int = 0
    _last_stamp: float | None = None

    def __post_init__(self) -> None:
        self._names = list(self.names)
        # Per-entry |value| bounds of the one-pass test of _check: abs(v) <= bound is False for
        # NaN and +-inf as for a value over its limit (no limit: the largest finite float).
        bounds = [min(limit, _FLOAT_MAX) for limit in self.limits[: self.length]]
        self._bounds = (*bounds, *(_FLOAT_MAX,) * (self.length - len(bounds)))

    def check(
        self,
        values: Sequence[float],
        names: Sequence[str] | None = None,
        stamp: float | None = None,
        now: float | None = None,
        *,
        allow_repeat: bool = False,
        new_time_base: bool = False,
    ) -> tuple[float, ...]:
        """Return the values as floats, or raise :class:`RejectedInput` (and count it).

        ``stamp`` [s] must not go backwards (equal is allowed only with ``allow_repeat``) and
        must not be older than ``max_age`` against ``now`` [s]. ``new_time_base``: the caller
        knows the stamp starts a new time base (a restarted publisher), so it is not compared
        with the last one.
        """
        try:
            result = self._check(values, names, stamp, now, allow_repeat, new_time_base)
        except RejectedInput as exc:
            self.rejected[exc.reason] += 1
            raise
        self.accepted += 1
        if stamp is not None:
            self._last_stamp = stamp
        return result

    def _check(self, values, names, stamp, now, allow_repeat, new_time_base):  # noqa: ANN001, ANN202
        # One pass of C-level iteration per message on the accepted path (the hot path of
        # every node); the reason of a rejection is only worked out when there is one.
        if names is not None and self._names and (
            names if isinstance(names, list) else list(names)
        ) != self._names:
            got = list(names[:8]) + (["..."] if len(names) > 8 else [])  # a flood: short text
            raise RejectedInput("names", f"expected {self._names}, got {got}")
        if len(values) != self.length:
            raise RejectedInput("length", f"expected {self.length} values, got {len(values)}")
        floats = tuple(map(float, values))
        if not all(map(float.__le__, map(abs, floats), self._bounds)):
            if not all(map(math.isfinite, floats)):
                raise RejectedInput("non_finite", f"{floats}")
            for value, limit in zip(floats, self.limits, strict=False):
                if abs(value) > limit:
                    raise RejectedInput("magnitude", f"|{value}| > {limit}")
        if stamp is not None:
            if not math.isfinite(stamp):
                raise RejectedInput("stamp", f"non-finite stamp {stamp}")
            last = None if new_time_base else self._last_stamp
            if last is not None and (stamp < last or (stamp == last and not allow_repeat)):
                raise RejectedInput("stamp_order", f"stamp {stamp} after {last}")
            if last is not None and stamp - last > self.max_jump:
                raise RejectedInput("stamp_jump", f"stamp {stamp} > {last} + {self.max_jump} s")
            if now is not None and now - stamp > self.max_age:
                raise RejectedInput("stale", f"{now - stamp:.3f} s old > {self.max_age} s")
        return floats

    def check_parts(
        self,
        parts: Sequence[Sequence[float]],
        layout: Sequence[int],
        names: Sequence[str] | None = None,
        stamp: float | None = None,
        now: float | None = None,
        *,
        allow_repeat: bool = False,
        new_time_base: bool = False,
    ) -> tuple[float, ...]:
        """:meth:`check` of several arrays of one message (e.g. JointState position and
        velocity), each of which must have its length in ``layout``; returns them joined."""
        for i, (part, expected) in enumerate(zip(parts, layout, strict=True)):
            if len(part) != expected:
                raise self.reject("length", f"array {i}: expected {expected}, got {len(part)}")
        joined = list(chain.from_iterable(parts))
        return self.check(joined, names, stamp, now, allow_repeat=allow_repeat,
                          new_time_base=new_time_base)

    def reject(self, reason: str, detail: str) -> RejectedInput:
        """Count a rejection found outside :meth:`check`; returns the exception to raise."""
        self.rejected[reason] += 1
        return RejectedInput(reason, detail)

    def reset(self, stamp: float | None = None) -> None:
        """Forget the last stamp: after a reset of the node any stamp is accepted again, or,
        with ``stamp`` [s], the stamp of a new time base already accepted (the next ones are
        checked against it)."""
        self._last_stamp = stamp

    @property
    def last_stamp(self) -> float | None:
        """Stamp [s] of the last accepted sample (None before the first or after reset)."""
        return self._last_stamp

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


@dataclass
class Watchdog:
    """Has an input been fed within ``timeout`` [s]? Time comes from the caller's clock."""

    timeout: float
    last: float | None = None

    def feed(self, now: float) -> None:
        self.last = now

    def expired(self, now: float) -> bool:
        """True before the first feed, or when the last one is older than ``timeout``."""
        return self.last is None or now - self.last > self.timeout

    def age(self, now: float) -> float:
        return math.inf if self.last is None else now - self.last


@dataclass
class FaultLatch:
    """A fault that stays until :meth:`reset`; the first reason is kept (what went wrong first)."""

    reason: str | None = None
    count: int = 0

    def trip(self, reason: str) -> bool:
        """Latch ``reason``; True if this call tripped it (it was clear)."""
        self.count += 1
        if self.reason is None:
            self.reason = reason
            return True
        return False

    @property
    def active(self) -> bool:
        return self.reason is not None

    def reset(self) -> str | None:
        """Clear; returns the reason that was latched."""
        reason, self.reason = self.reason, None
        return reason


def clamp_torques(c_left: float, c_right: float, limit: float) -> tuple[float, float, bool]:
    """(C_L, C_R) clamped to +-limit [N m]; non-finite becomes 0. Third value: changed."""
    out = []
    changed = False
    for value in (c_left, c_right):
        if not math.isfinite(value):
            out.append(0.0)
            changed = True
        else:
            clamped = max(-limit, min(limit, value))
            changed = changed or clamped != value
            out.append(clamped)
    return out[0], out[1], changed


@dataclass
class DropoutMonitor:
    """Missing samples, from the stamps of the samples that do arrive (sample time, not wall).

    A gap of more than ``tolerance`` periods between consecutive stamps is a dropout; the
    stream is *degraded* for ``hold`` [s of sample time] after the last one (or after
    :meth:`flag`). Sample time keeps it deterministic in lockstep.

    Attributes:
        period: nominal sample period [s].
        hold: how long [s] a dropout keeps the stream degraded.
        tolerance: gap, in periods, above which samples count as missing.
    """

    period: float
    hold: float = 1.0
    tolerance: float = 1.5
    missing: int = 0
    gaps: int = 0
    _last: float | None = None
    _degraded_until: float = -math.inf

    def observe(self, stamp: float) -> int:
        """Note a processed sample at ``stamp`` [s]; returns how many were missing before it."""
        missed = 0
        if self._last is not None and stamp - self._last > self.tolerance * self.period:
            missed = max(1, round((stamp - self._last) / self.period) - 1)
            self.missing += missed
            self.gaps += 1
            self._degraded_until = stamp + self.hold
        self._last = stamp
        return missed

    def flag(self, stamp: float) -> None:
        """Mark the stream degraded from ``stamp`` [s] on (e.g. an estimate had to be reset)."""
        self._degraded_until = max(self._degraded_until, stamp + self.hold)

    @property
    def degraded(self) -> bool:
        """Whether the last sample is within ``hold`` of a dropout (or :meth:`flag`)."""
        return self._last is not None and self._last <= self._degraded_until

    def reset(self) -> None:
        """Start over: no last stamp, not degraded (the counters are kept)."""
        self._last = None
        self._degraded_until = -math.inf


@dataclass
class TorqueSupervisor:
    """May the controller command torque? The latched-fault logic of the controller node.

    Trips :attr:`latch` (zero torque until :meth:`reset`) on

    * ``stale_estimate``: two consecutive control samples more than ``estimate_timeout``
      apart in *sample time* (both modes), or, on wall time only (the caller decides: not in
      lockstep, where the wall clock says nothing about the data), no control sample for
      ``estimate_timeout`` [s] of the caller's clock once the samples have advanced past the
      first one (:meth:`check_clock`). Until then the driver is priming: it republishes its
      sample 0 and holds its plant until the loop has answered it end to end, however long its
      own links take to match, so there is no running robot to protect and a latch would only
      leave the robot on zero torque once it starts;
    * ``invalid_estimate``: a non-finite or absurd estimate (:meth:`invalid`);
    * ``fallen``: |psi-hat| > ``fall_pitch`` [rad].

    ``estimate_timeout`` <= 0 disables both stale checks.
    """

    estimate_timeout: float
    fall_pitch: float
    latch: FaultLatch = field(default_factory=FaultLatch)
    last_psi: float = 0.0
    _last_stamp: float | None = None
    _last_clock: float | None = None
    _first_stamp: float | None = None  # of the first sample since the start or a reset [s]

    def on_sample(self, stamp: float, psi: float, now: float) -> bool:
        """A complete control sample (estimate + reference) at ``stamp`` [s] with psi-hat
        [rad], at ``now`` [s] on the caller's clock; returns whether torque may be applied."""
        timeout = self.estimate_timeout
        if timeout > 0 and self._last_stamp is not None and stamp - self._last_stamp > timeout:
            self.latch.trip("stale_estimate")
        if self._first_stamp is None:
            self._first_stamp = stamp
        self._last_stamp = stamp
        self._last_clock = now
        self.last_psi = psi
        if not abs(psi) <= self.fall_pitch:  # also catches NaN
            self.latch.trip("fallen")
        return not self.latch.active

    def invalid(self) -> None:
        """An estimate arrived non-finite or beyond sane bounds."""
        self.latch.trip("invalid_estimate")

    def check_clock(self, now: float) -> bool:
        """Wall-time staleness at ``now`` [s]; True if this call tripped the latch. Armed once
        a sample later than the first one arrived (a priming driver repeats its first)."""
        last = self._last_clock
        if last is None or self._last_stamp == self._first_stamp:
            return False
        if self.estimate_timeout > 0 and now - last > self.estimate_timeout:
            return self.latch.trip("stale_estimate")
        return False

    def stale_for(self, now: float) -> float:
        """Seconds since the last control sample on the caller's clock (inf before the first)."""
        return math.inf if self._last_clock is None else now - self._last_clock

    def reset(self, now: float) -> tuple[bool, str]:
        """Clear the fault, unless the last estimate still says the robot is down.

        The stale checks start again with the next control samples, as at start-up: until
        then no torque is computed, so the last command (zero, while latched) stands.
        ``now`` [s] is the caller's clock (kept for the interface; nothing is timed from it).
        Returns (success, message) for a ``std_srvs/Trigger`` response.
        """
        if not abs(self.last_psi) <= self.fall_pitch:
            return False, (
                f"refused: the last estimate has |psi| = {abs(self.last_psi):.3f} rad > "
                f"{self.fall_pitch} rad (stand the robot up first)"
            )
        reason = self.latch.reset()
        self._last_stamp = None
        self._last_clock = None
        self._first_stamp = None
        return True, f"cleared fault: {reason}" if reason else "no fault was latched"


@dataclass
class MeanMax:
    """Mean and maximum of a quantity over a reporting window (e.g. latency [s])."""

    count: int = 0
    total: float = 0.0
    maximum: float = 0.0

    def add(self, value: float) -> None:
        self.count += 1
        self.total += value
        self.maximum = max(self.maximum, value)

    def take(self) -> tuple[float, float]:
        """(mean, max) since the last call (0, 0 when empty), and start a new window."""
        result = (self.total / self.count, self.maximum) if self.count else (0.0, 0.0)
        self.count, self.total, self.maximum = 0, 0.0, 0.0
        return result
