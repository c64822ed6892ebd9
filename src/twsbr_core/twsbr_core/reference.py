"""Reference trajectories: x_r and delta_r with trapezoidal velocity, and psi_ref from alpha-hat.

A trapezoidal velocity profile has bounded, piecewise-constant acceleration, so x_r'' exists
everywhere (the sliding-mode laws feed it forward). psi_ref follows the slope estimate, either
by the exact static equilibrium of the controller's model (default) or by eq. (18).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .models import MODEL_CONSTANTS, PlantModel

PSI_REFERENCE_MODES = ("exact", "paper")

#: One trapezoidal move as a row of the kernels' move tables (:meth:`Profile.moves_array`):
#: start [s], signed distance [m or rad], max speed, max acceleration (SI, > 0).
MOVE = kernels.struct(
    ("start", np.float64),
    ("distance", np.float64),
    ("max_speed", np.float64),
    ("max_acceleration", np.float64),
)

#: What ``kernels.reference_sample`` reads besides the move tables
#: (:attr:`ReferenceGenerator.params`): the internal model, psi_ref by eq. (18) or exact, the
#: clamp on alpha-hat [rad], and the initial x_r [m] and delta_r [rad].
REFERENCE = kernels.struct(
    ("model", MODEL_CONSTANTS),
    ("paper_mode", np.bool_),
    ("alpha_limit", np.float64),
    ("x_initial", np.float64),
    ("delta_initial", np.float64),
)

#: (value, rate, acceleration) of one reference coordinate, SI.
Triple = tuple[float, float, float]


@dataclass(frozen=True)
class TrapezoidalMove:
    """A rest-to-rest move by ``distance`` starting at ``start`` [s].

    The speed ramps at ``max_acceleration`` up to ``max_speed`` (or less, for a short move:
    then the profile is triangular), cruises, and ramps down.

    Attributes:
        start: start time [s].
        distance: signed displacement [m or rad].
        max_speed: cruise speed magnitude [m/s or rad/s] (> 0).
        max_acceleration: acceleration magnitude [m/s^2 or rad/s^2] (> 0).
    """

    start: float
    distance: float
    max_speed: float
    max_acceleration: float

    def __post_init__(self) -> None:
        for name in ("start", "distance", "max_speed", "max_acceleration"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"move '{name}' must be finite")
        if self.max_speed <= 0 or self.max_acceleration <= 0:
            raise ValueError("move 'max_speed' and 'max_acceleration' must be > 0")

    @property
    def duration(self) -> float:
        """Length of the move [s]: two ramps and the cruise (:func:`kernels.move_shape`)."""
        ramp, cruise, _ = kernels.move_shape(
            float(self.distance), float(self.max_speed), float(self.max_acceleration)
        )
        return 2 * ramp + cruise

    def sample(self, time: float) -> tuple[float, float, float]:
        """(position, velocity, acceleration) of the move at ``time``, relative to its start."""
        start, distance, speed, acceleration = (float(v) for v in self.as_row())
        return kernels.move_sample(start, distance, speed, acceleration, float(time))

    def as_row(self) -> tuple[float, float, float, float]:
        """(start, distance, max_speed, max_acceleration): a :data:`MOVE` row."""
        return self.start, self.distance, self.max_speed, self.max_acceleration


@dataclass(frozen=True)
class Profile:
    """An initial value plus a sum of moves: one coordinate's reference (x_r or delta_r)."""

    initial: float = 0.0
    moves: tuple[TrapezoidalMove, ...] = ()
    _table: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        table = kernels.table(MOVE, (m.as_row() for m in self.moves))
        object.__setattr__(self, "_table", table)  # built once: sample() runs per sample

    def moves_array(self) -> np.ndarray:
        """The moves as a :data:`MOVE` table, shape (n,): the profile's own (do not modify it)."""
        return self._table

    def sample(self, time: float) -> tuple[float, float, float]:
        """(value, rate, acceleration) at ``time`` [s]."""
        return kernels.profile_sample(float(self.initial), self.moves_array(), float(time))


@dataclass(frozen=True)
class ReferenceSample:
    """References at one instant: value, first and second derivative of x_r, psi_ref, delta_r.

    Each triple is (value, rate, acceleration) in SI units; psi_ref is held constant between
    slope changes (Assumption 1: alpha piecewise constant), so its derivatives are zero.
    """

    time: float
    x: tuple[float, float, float]
    psi: tuple[float, float, float]
    delta: tuple[float, float, float]

    @classmethod
    def at_rest(cls, time: float) -> ReferenceSample:
        """Everything zero at ``time`` [s]: upright at the origin."""
        return cls(time, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def triples(self) -> tuple[Triple, Triple, Triple]:
        """(x_r, psi_ref, delta_r) triples as floats: the reference the kernels take."""
        x, psi, delta = self.x, self.psi, self.delta
        return (
            (float(x[0]), float(x[1]), float(x[2])),
            (float(psi[0]), float(psi[1]), float(psi[2])),
            (float(delta[0]), float(delta[1]), float(delta[2])),
        )

    def as_rows(self) -> tuple[Sequence[float], Sequence[float], Sequence[float]]:
        """(positions, rates, accelerations), each ordered [x, psi, delta]."""
        rows = (self.x, self.psi, self.delta)
        return tuple(tuple(r[i] for r in rows) for i in range(3))  # type: ignore[return-value]


class ReferenceGenerator:
    """x_r(t), delta_r(t) from profiles, psi_ref from the slope estimate alpha-hat.

    Args:
        model: the controller's internal model, for ``psi_mode='exact'``.
        x_profile, delta_profile: the trajectories.
        psi_mode: ``'exact'`` (static equilibrium of ``model``) or ``'paper'`` (eq. (18)).
        alpha_limit: |alpha-hat| used for psi_ref is clamped here [rad], so a wild estimate
            cannot ask for a wild lean.
    """

    def __init__(
        self,
        model: PlantModel,
        x_profile: Profile = Profile(),
        delta_profile: Profile = Profile(),
        psi_mode: str = "exact",
        alpha_limit: float = 0.5,
    ) -> None:
        if psi_mode not in PSI_REFERENCE_MODES:
            raise ValueError(f"psi reference mode must be one of {PSI_REFERENCE_MODES}")
        self.model = model
        self.x_profile = x_profile
        self.delta_profile = delta_profile
        self.psi_mode = psi_mode
        self.alpha_limit = alpha_limit
        self._x_moves = x_profile.moves_array()
        self._delta_moves = delta_profile.moves_array()
        self._params = kernels.record(
            REFERENCE,
            frozen=True,
            model=model.constants,
            paper_mode=psi_mode == "paper",
            alpha_limit=alpha_limit,
            x_initial=x_profile.initial,
            delta_initial=delta_profile.initial,
        )
        self.sample(0.0, 0.0)  # load the kernels now, not at the first sample

    @property
    def params(self) -> np.ndarray:
        """The record ``kernels.reference_sample`` takes besides the tables (:data:`REFERENCE`)."""
        return self._params

    def psi_reference(self, alpha_hat: float) -> float:
        """psi_ref [rad] for slope estimate ``alpha_hat`` [rad]."""
        return kernels.psi_reference(self._params, float(alpha_hat))

    def sample(self, time: float, alpha_hat: float) -> ReferenceSample:
        """x_r, psi_ref(alpha_hat), delta_r at ``time`` [s] for slope estimate ``alpha_hat``."""
        x, psi, delta = kernels.reference_sample(
            self._params, self._x_moves, self._delta_moves, float(time), float(alpha_hat)
        )
        return ReferenceSample(time, x, psi, delta)
