"""The simulated robot: eq. (1) integrated at a fine fixed step, with slope, disturbance, noise.

Used by the offline simulator and by the ROS simulator node alike, so both produce the same
numbers for the same scenario.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .models import PlantModel, merge_torques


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

    def __post_init__(self) -> None:
        times = [c.time for c in self.changes]
        if times != sorted(times):
            raise ValueError("slope changes must be sorted by time")
        for a, b in zip(self.changes, self.changes[1:], strict=False):
            if a.time + a.duration > b.time:
                raise ValueError(
                    f"slope change at {b.time} s starts before the one at {a.time} ends"
                )

    def __call__(self, time: float) -> float:
        value = self.initial
        for change in self.changes:
            if time < change.time:
                break
            if change.duration > 0 and time < change.time + change.duration:
                return value + (change.value - value) * (time - change.time) / change.duration
            value = change.value
        return value

    def constant_over(self, start: float, stop: float) -> float | None:
        """alpha if it does not change on [start, stop] [s], else None (a fast path)."""
        for change in self.changes:
            if change.duration == 0.0:
                if start < change.time <= stop:
                    return None
            elif change.time < stop and change.time + change.duration > start:
                return None
        return self(start)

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

    def __call__(self, time: float) -> tuple[float, float, float]:
        d = [0.0, 0.0, 0.0]
        for term in self.terms:
            d[term.channel] += term.amplitude * math.sin(term.frequency * time + term.phase)
        return d[0], d[1], d[2]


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
        if self.power == 0.0:
            return 0.0, 0.0, 0.0
        n = self._rng.normal(0.0, math.sqrt(self.power / period), 3)
        return float(n[0]), float(n[1]), float(n[2])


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
        self.state = [float(v) for v in initial_state]

    @property
    def alpha(self) -> float:
        """True slope [rad] now."""
        return self.slope(self.time)

    def measure(self, period: float) -> tuple[float, float, float]:
        """Noisy positions y = [x, psi, delta] (m, rad, rad) now; ``period`` is the sample time."""
        n = self.noise.sample(period)
        s = self.state
        return s[0] + n[0], s[1] + n[1], s[2] + n[2]

    def advance(self, duration: float, c_left: float, c_right: float) -> None:
        """Integrate ``duration`` [s] with wheel torques (C_L, C_R) [N m] held (RK4)."""
        if duration <= 0:
            return
        c_psi, c_delta = merge_torques(c_left, c_right)
        steps = max(1, math.ceil(duration / self.step - 1e-9))
        h = duration / steps
        t0 = self.time
        s = self.state
        constant_alpha = self.slope.constant_over(t0, t0 + duration)
        slope, disturbance, terms = self.slope, self.disturbance, self.model.terms
        # Shared by consecutive steps: the end of one is the start of the next.
        a_end = constant_alpha if constant_alpha is not None else slope(t0)
        d_end = disturbance(t0)

        def acc(psi: float, w: float, alpha: float, d: tuple[float, float, float]):  # noqa: ANN202
            f1, f2, g11, g21, g32 = terms(psi, w, alpha)
            return f1 + g11 * c_psi + d[0], f2 + g21 * c_psi + d[1], g32 * c_delta + d[2]

        # RK4 written out on the six scalars (x1' = x2 makes half of each stage trivial).
        x, p, q, v, w, r = s
        hh, h6 = 0.5 * h, h / 6.0
        for i in range(steps):
            t = t0 + i * h
            a0, d0 = a_end, d_end
            t_mid, t_end = t + hh, t + h
            if constant_alpha is None:
                a_mid, a_end = slope(t_mid), slope(t_end)
            else:
                a_mid = a_end = constant_alpha
            d_mid, d_end = disturbance(t_mid), disturbance(t_end)
            ax1, ap1, aq1 = acc(p, w, a0, d0)
            v2, w2, r2 = v + hh * ax1, w + hh * ap1, r + hh * aq1
            ax2, ap2, aq2 = acc(p + hh * w, w2, a_mid, d_mid)
            v3, w3, r3 = v + hh * ax2, w + hh * ap2, r + hh * aq2
            ax3, ap3, aq3 = acc(p + hh * w2, w3, a_mid, d_mid)
            v4, w4, r4 = v + h * ax3, w + h * ap3, r + h * aq3
            ax4, ap4, aq4 = acc(p + h * w3, w4, a_end, d_end)
            x += h6 * (v + 2.0 * (v2 + v3) + v4)
            p += h6 * (w + 2.0 * (w2 + w3) + w4)
            q += h6 * (r + 2.0 * (r2 + r3) + r4)
            v += h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4)
            w += h6 * (ap1 + 2.0 * (ap2 + ap3) + ap4)
            r += h6 * (aq1 + 2.0 * (aq2 + aq3) + aq4)
        s = [x, p, q, v, w, r]
        self.state = s
        self.time = t0 + duration
