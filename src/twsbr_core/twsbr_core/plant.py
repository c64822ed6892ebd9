"""The simulated robot: eq. (1) integrated at a fine fixed step, with slope, disturbance, noise.

Used by the offline simulator and by the ROS simulator node alike, so both produce the same
numbers for the same scenario.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .models import MODEL_CONSTANTS, PlantModel

#: One slope change as a row of the kernels' slope tables (:meth:`SlopeProfile.changes_array`).
SLOPE_CHANGE = kernels.struct(("time", np.float64), ("value", np.float64), ("duration", np.float64))

#: One disturbance term as a row of the kernels' disturbance tables (:meth:`Disturbance.as_array`).
SINUSOID = kernels.struct(
    ("channel", np.int64),
    ("amplitude", np.float64),
    ("frequency", np.float64),
    ("phase", np.float64),
)

#: What ``kernels.plant_advance`` reads besides the tables (:attr:`PlantSimulator.params`): the
#: true model, the longest RK4 step [s], alpha(0) [rad].
PLANT = kernels.struct(
    ("model", MODEL_CONSTANTS), ("step", np.float64), ("slope_initial", np.float64)
)


@dataclass(frozen=True)
class SlopeChange:
    """The terrain inclination moves to ``value`` [rad] from ``time`` [s] over ``duration`` [s].

    ``duration == 0`` is a step; otherwise a linear ramp from the previous value.
    """

    time: float
    value: float
    duration: float = 0.0

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.time, self.value, self.duration)):
            raise ValueError("slope change fields must be finite")
        if self.duration < 0:
            raise ValueError("slope change 'duration' must be >= 0")


@dataclass(frozen=True)
class SlopeProfile:
    """alpha(t) [rad]: ``initial`` then a sequence of steps and ramps (sorted by time)."""

    initial: float = 0.0
    changes: tuple[SlopeChange, ...] = ()
    _table: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        rows = ((c.time, c.value, c.duration) for c in self.changes)
        # Built once: alpha(t) is evaluated at every plant (or MuJoCo) step.
        object.__setattr__(self, "_table", kernels.table(SLOPE_CHANGE, rows))
        times = [c.time for c in self.changes]
        if times != sorted(times):
            raise ValueError("slope changes must be sorted by time")
        for a, b in zip(self.changes, self.changes[1:], strict=False):
            if a.time + a.duration > b.time:
                raise ValueError(
                    f"slope change at {b.time} s starts before the one at {a.time} ends"
                )

    def changes_array(self) -> np.ndarray:
        """The changes as a :data:`SLOPE_CHANGE` table, shape (n,): the profile's own (do not
        modify it)."""
        return self._table

    def __call__(self, time: float) -> float:
        return kernels.slope_at(float(self.initial), self.changes_array(), float(time))

    def settled_times(self) -> list[float]:
        """Times [s] at which each change is complete (where alpha stops moving)."""
        return [c.time + c.duration for c in self.changes]


@dataclass(frozen=True)
class Sinusoid:
    """One disturbance term d_i(t) = amplitude sin(frequency t + phase) on channel i.

    Attributes:
        channel: 0 (x, [m/s^2]), 1 (psi, [rad/s^2]) or 2 (delta, [rad/s^2]); d enters the
            accelerations of eq. (1) (the paper labels these N m, but they add to x2').
        amplitude: [m/s^2] or [rad/s^2].
        frequency: angular frequency [rad/s].
        phase: [rad].
    """

    channel: int
    amplitude: float
    frequency: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        if self.channel not in (0, 1, 2):
            raise ValueError("disturbance 'channel' must be 0 (x), 1 (psi) or 2 (delta)")
        if not all(math.isfinite(v) for v in (self.amplitude, self.frequency, self.phase)):
            raise ValueError("disturbance fields must be finite")


class Disturbance:
    """d(t) of eq. (1) as a sum of sinusoids."""

    def __init__(self, terms: Sequence[Sinusoid] = ()) -> None:
        self.terms = tuple(terms)
        rows = ((s.channel, s.amplitude, s.frequency, s.phase) for s in self.terms)
        self._table = kernels.table(SINUSOID, rows)

    def as_array(self) -> np.ndarray:
        """The terms as a :data:`SINUSOID` table, shape (n,): the disturbance's own (do not
        modify it)."""
        return self._table

    def __call__(self, time: float) -> tuple[float, float, float]:
        return kernels.disturbance_at(self.as_array(), float(time))


class MeasurementNoise:
    """White measurement noise of the given power on [x, psi, delta].

    ``power`` is a noise power (PSD height) as in Simulink's Band-Limited White Noise block:
    each sample, taken every ``period`` [s], has variance ``power / period`` (SI units^2 s).
    """

    def __init__(self, power: float = 0.0, seed: int = 0) -> None:
        if not (math.isfinite(power) and power >= 0):
            raise ValueError("noise 'power' must be finite and >= 0")
        self.power = power
        self.seed = seed
        self._rng = np.random.default_rng(seed)

    def sample(self, period: float) -> tuple[float, float, float]:
        """One draw (x, psi, delta) for a sample every ``period`` [s]."""
        n = self.block(1, period)[0]
        return float(n[0]), float(n[1]), float(n[2])

    def block(self, count: int, period: float) -> np.ndarray:
        """The next ``count`` draws at once, shape (count, 3): the same numbers, in the same
        order, as ``count`` calls of :meth:`sample`. Zero noise draws nothing."""
        if self.power == 0.0:
            return np.zeros((count, 3))
        return self._rng.normal(0.0, math.sqrt(self.power / period), (count, 3))


class PlantSimulator:
    """The true robot: state, RK4 integration of eq. (1) under held wheel torques.

    Args:
        model: the true plant model (physical or paper), with the true parameters.
        initial_state: [x, psi, delta, x', psi', delta'] at t = 0 (SI).
        slope: alpha(t).
        disturbance: d(t).
        noise: measurement noise.
        step: longest integration step [s]; each ``advance`` splits its interval evenly.
    """

    def __init__(
        self,
        model: PlantModel,
        initial_state: Sequence[float],
        slope: SlopeProfile = SlopeProfile(),
        disturbance: Disturbance | None = None,
        noise: MeasurementNoise | None = None,
        step: float = 5e-4,
    ) -> None:
        if len(initial_state) != 6 or not all(math.isfinite(v) for v in initial_state):
            raise ValueError("plant initial state must be 6 finite numbers")
        if not (math.isfinite(step) and step > 0):
            raise ValueError("plant 'step' must be finite and > 0")
        self.model = model
        self.slope = slope
        self.disturbance = disturbance or Disturbance()
        self.noise = noise or MeasurementNoise()
        self.step = step
        self.time = 0.0
        self._state = np.array(initial_state, dtype=float)
        self._slope_changes = slope.changes_array()
        self._disturbance_terms = self.disturbance.as_array()
        self._params = kernels.record(
            PLANT, frozen=True, model=model.constants, step=step, slope_initial=slope.initial
        )
        self.advance(0.0, 0.0, 0.0)  # load the kernels now, not at the first sample
        _ = self.alpha

    @property
    def params(self) -> np.ndarray:
        """The record ``kernels.plant_advance`` takes with the slope and disturbance tables."""
        return self._params

    @property
    def state(self) -> list[float]:
        """[x, psi, delta, x', psi', delta'] now (SI), as Python floats."""
        return self._state.tolist()

    @state.setter
    def state(self, value: Sequence[float]) -> None:
        self._state = np.array(value, dtype=float)

    @property
    def alpha(self) -> float:
        """True slope [rad] now."""
        return kernels.slope_at(float(self.slope.initial), self._slope_changes, float(self.time))

    def measure(self, period: float) -> tuple[float, float, float]:
        """Noisy positions y = [x, psi, delta] (m, rad, rad) now; ``period`` is the sample time."""
        n = self.noise.sample(period)
        s = self._state
        return float(s[0]) + n[0], float(s[1]) + n[1], float(s[2]) + n[2]

    def advance(self, duration: float, c_left: float, c_right: float) -> None:
        """Integrate ``duration`` [s] with wheel torques (C_L, C_R) [N m] held (RK4).

        The interval is split evenly into steps no longer than ``step``
        (:func:`twsbr_core.kernels.plant_advance`).
        """
        kernels.plant_advance(
            self._params,
            self._state,
            float(self.time),
            float(duration),
            float(c_left),
            float(c_right),
            self._slope_changes,
            self._disturbance_terms,
        )
        if duration > 0:
            self.time = self.time + duration
