"""Commands in flight: a ring of stamped commands, for everything that acts on a command late.

A command computed at t_j (its stamp, integer nanoseconds as the ROS stamps) that acts with a
delay d acts on [t_j + d, t_{j+1} + d): the newest command that has started acting holds
until the next one starts; before the first one acts the torque is zero. Three parts keep
such a queue, each its own copy, and read it through the same kernels
(:func:`~twsbr_core.kernels.queue_push`, :func:`~twsbr_core.kernels.command_pieces`):

* the simulated actuator (``actuator.delay``): the plant integrates each interval piecewise
  with the command acting on each piece (:func:`~twsbr_core.kernels.actuated_advance`);
* observer (7) and the linear observer with ``control.expected_delay``: the observer
  integrates with the commands as they are expected to act
  (:func:`~twsbr_core.kernels.observer_pieces`);
* the controller with ``control.expected_delay``: the estimate is predicted over the commands
  still in flight (:func:`~twsbr_core.kernels.predict_state`).

The ring keeps the last :data:`QUEUE_CAPACITY` commands, so a delay may be up to
:func:`max_delay` (``QUEUE_CAPACITY - 2`` sample periods: the commands acting on one interval
are those stamped from one period before the delay to the delay before its end).
"""

from __future__ import annotations

import numpy as np

from . import kernels

#: Commands the ring keeps.
QUEUE_CAPACITY = 64

#: A ring of stamped commands (:func:`command_queue`): ``pushed`` counts every command ever
#: appended; command i (0-based, in stamp order) sits in slot i % capacity. Torques [N m].
COMMAND_QUEUE = kernels.struct(
    ("pushed", np.int64),
    ("stamp_ns", np.int64, (QUEUE_CAPACITY,)),
    ("c_psi", np.float64, (QUEUE_CAPACITY,)),
    ("c_delta", np.float64, (QUEUE_CAPACITY,)),
    ("c_left", np.float64, (QUEUE_CAPACITY,)),
    ("c_right", np.float64, (QUEUE_CAPACITY,)),
)


def command_queue() -> np.ndarray:
    """An empty queue (a one-element :data:`COMMAND_QUEUE` record, written in place)."""
    zeros = np.zeros(QUEUE_CAPACITY)
    return kernels.record(
        COMMAND_QUEUE,
        pushed=0,
        stamp_ns=np.zeros(QUEUE_CAPACITY, np.int64),
        c_psi=zeros,
        c_delta=zeros,
        c_left=zeros,
        c_right=zeros,
    )


def pieces_buffer() -> np.ndarray:
    """Scratch rows for :func:`~twsbr_core.kernels.command_pieces` (one per command + 1)."""
    return np.empty((QUEUE_CAPACITY + 1, 3))


def max_delay(period: float) -> float:
    """The longest delay [s] a queue serves at sample ``period`` [s]."""
    return (QUEUE_CAPACITY - 2) * period


def newest_stamp(queue: np.ndarray) -> int:
    """The stamp [ns] of the newest command of ``queue`` (-1 when it is empty)."""
    q = queue[0]
    pushed = int(q["pushed"])
    return int(q["stamp_ns"][(pushed - 1) % QUEUE_CAPACITY]) if pushed else -1
