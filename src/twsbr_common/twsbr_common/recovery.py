"""Recovery decisions of the loop's nodes, ROS-free: a restarted driver's new time base, and
whether a reset of the observer would disturb a healthy loop.

A restarted driver (simulator, MuJoCo plant, real-robot driver) stamps its samples from its
own start again, so its first measurement lies far behind the last one the observer saw. The
input checks (:class:`twsbr_core.safety.VectorCheck`) would reject it (``stamp_order``) forever;
:class:`TimeBase` tells such a restart from a reordered, duplicated or injected message:

* the stamp lies more than ``back`` seconds behind the last accepted one (the graph reorders by
  a few periods at most), or behind it at all while the publication sequence number went down
  (rclpy ``MessageInfo``: a new publisher counts from 1 again); and
* the stream went quiet first: no message was accepted for ``quiet`` seconds of wall time (the
  old publisher is gone). A message stamped in the past while the stream is alive is an
  impostor or a stray, and stays rejected.

The node then re-initialises from that message, as at its own start, and counts it.

:func:`observer_reset_refusal` is the rule of the observer's ``~/reset``: it refuses while the
loop runs healthily (a reset mid-run throws the estimate away and topples the robot), unless
forced (``twsbr-reset --observer``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

T = TypeVar('T')

#: A stamp this far [s] behind the last accepted one is a new time base: further back than any
#: reordering in the graph (the fault suite's delays reorder by 20 ms).
RESTART_BACK_S = 0.5
#: A new time base needs this much wall-clock silence [s] of its stream first: a restarted
#: driver takes over a second to come up, while a live stream at 200 Hz is never quiet for
#: 0.3 s unless it stalls.
RESTART_QUIET_S = 0.3
#: The observer counts as running while its last measurement is at most this old [s, wall].
RUNNING_WITHIN_S = 0.5


@dataclass
class TimeBase:
    """Watches the stamps of one input stream for a restarted publisher.

    Attributes:
        back: stamps further than this [s] behind the last accepted one start a new time base.
        quiet: wall-clock silence [s] of the stream required before a new time base.
        restarts: new time bases accepted so far.
    """

    back: float = RESTART_BACK_S
    quiet: float = RESTART_QUIET_S
    restarts: int = 0
    _stamp: float | None = None
    _sequence: int | None = None
    _wall: float | None = None

    def is_new(self, stamp: float, now: float, sequence: int | None = None) -> bool:
        """Would a message stamped ``stamp`` [s], received at ``now`` [s, wall], with
        publication sequence number ``sequence`` (None: unknown) start a new time base?

        Changes nothing: call :meth:`accepted` (or :meth:`restarted`) once it passed its checks.
        """
        last = self._stamp
        if last is None or stamp >= last:
            return False
        if self._wall is not None and now - self._wall < self.quiet:
            return False  # the old publisher is still talking
        if last - stamp > self.back:
            return True
        return sequence is not None and self._sequence is not None and sequence < self._sequence

    def accepted(self, stamp: float, now: float, sequence: int | None = None) -> None:
        """A message of the stream passed its checks (with :meth:`is_new` false)."""
        self._stamp = stamp
        self._wall = now
        if sequence is not None:
            self._sequence = sequence

    def restarted(self, stamp: float, now: float, sequence: int | None = None) -> None:
        """The message for which :meth:`is_new` was true passed its checks: a new time base."""
        self.restarts += 1
        self.accepted(stamp, now, sequence)

    def admit(
        self, stamp: float, now: float, sequence: int | None, check: Callable[[bool], T]
    ) -> tuple[T, bool]:
        """Run the message's ``check(new_time_base)`` (which raises on a rejected message) and
        record it; returns (what the check returned, whether it started a new time base)."""
        new = self.is_new(stamp, now, sequence)
        result = check(new)
        if new:
            self.restarted(stamp, now, sequence)
        else:
            self.accepted(stamp, now, sequence)
        return result, new

    def reset(self) -> None:
        """Forget the stream (after ``~/reset``): its next message is a first one."""
        self._stamp = None
        self._sequence = None
        self._wall = None


def sequence_number(info: object) -> int | None:
    """The publication sequence number of an rclpy ``MessageInfo`` (a dict), if the middleware
    gives one (None otherwise)."""
    value = info.get('publication_sequence_number') if isinstance(info, dict) else None
    return value if isinstance(value, int) and value > 0 else None


def observer_reset_refusal(
    measurement_age: float | None, has_estimate: bool, degraded: bool
) -> str | None:
    """Why the observer must not be reset now (None: it may).

    Args:
        measurement_age: wall seconds since its last measurement (None: none yet).
        has_estimate: it publishes estimates (it has processed a measurement since its start
            or last reset).
        degraded: dropouts or a failed estimate in the last second of sample time.

    A running, healthy observer is what keeps the robot up: resetting it mid-run replaces the
    estimate by the initial one and the controller then topples the robot. A silent, degraded
    or not yet started observer may be reset.
    """
    if measurement_age is None or measurement_age > RUNNING_WITHIN_S:
        return None
    if not has_estimate or degraded:
        return None
    return (
        f'refused: the loop is running and the observer healthy (last measurement '
        f'{measurement_age:.3f} s ago, not degraded); resetting it would throw its estimate '
        'away mid-run. twsbr-reset --observer resets it anyway'
    )
