"""Input validation, watchdogs and a latched fault: what keeps a node safe under bad input.

ROS-free so the same checks run in every node and in tests. A rejected input is counted by
reason (for ``/diagnostics``) and never raises into a callback; a fault latches until an
explicit reset (a ``std_srvs/Trigger`` service in the nodes).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field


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
    """

    names: Sequence[str]
    length: int
    limits: Sequence[float] = ()
    max_age: float = math.inf
    rejected: Counter[str] = field(default_factory=Counter)
    accepted: int = 0
    _last_stamp: float | None = None

    def check(
        self,
        values: Sequence[float],
        names: Sequence[str] | None = None,
        stamp: float | None = None,
        now: float | None = None,
        *,
        allow_repeat: bool = False,
    ) -> tuple[float, ...]:
        """Return the values as floats, or raise :class:`RejectedInput` (and count it).

        ``stamp`` [s] must not go backwards (equal is allowed only with ``allow_repeat``) and
        must not be older than ``max_age`` against ``now`` [s].
        """
        try:
            result = self._check(values, names, stamp, now, allow_repeat)
        except RejectedInput as exc:
            self.rejected[exc.reason] += 1
            raise
        self.accepted += 1
        if stamp is not None:
            self._last_stamp = stamp
        return result

    def _check(self, values, names, stamp, now, allow_repeat):  # noqa: ANN001, ANN202
        if names is not None and self.names and list(names) != list(self.names):
            raise RejectedInput("names", f"expected {list(self.names)}, got {list(names)}")
        if len(values) != self.length:
            raise RejectedInput("length", f"expected {self.length} values, got {len(values)}")
        floats = tuple(float(v) for v in values)
        if not all(math.isfinite(v) for v in floats):
            raise RejectedInput("non_finite", f"{floats}")
        for value, limit in zip(floats, self.limits, strict=False):
            if abs(value) > limit:
                raise RejectedInput("magnitude", f"|{value}| > {limit}")
        if stamp is not None:
            if not math.isfinite(stamp):
                raise RejectedInput("stamp", f"non-finite stamp {stamp}")
            last = self._last_stamp
            if last is not None and (stamp < last or (stamp == last and not allow_repeat)):
                raise RejectedInput("stamp_order", f"stamp {stamp} after {last}")
            if now is not None and now - stamp > self.max_age:
                raise RejectedInput("stale", f"{now - stamp:.3f} s old > {self.max_age} s")
        return floats

    def reset(self) -> None:
        self._last_stamp = None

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
