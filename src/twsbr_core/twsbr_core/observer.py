"""Adaptive high-gain observer of eq. (7)-(8) (after Farza et al., Automatica 2009).

System (6): x' = A x + f(x, rho) + g(x, rho) u + B d, y = C x = x1, with n = 6, p = 3 outputs
and one unknown parameter rho = alpha. The observer (7)::

    xh'   = A xh + g(xh, rh) u + f(xh, rh) - theta Delta^-1 (S^-1 + Y P Y^T) C^T K (C x~)
    rh'   = -theta P Y^T C^T K (C x~)
    Y'    = theta (A - S^-1 C^T C) Y + Delta (df/drho + dg/drho u),   Y(0) = 0
    P'    = -theta P Y^T C^T C Y P + theta P,                          P(0) > 0

with x~ = xh - x (so C x~ = xh1 - y), Delta = diag(I3, I3 / theta) and S-bar the solution of
(8): S + A^T S + S A = C^T C. f and g are evaluated through the Lipschitz prolongation.

Discretization: between two measurements (any spacing) the observer ODE is integrated with
fixed-step RK4 substeps no longer than ``max_substep``; the measurement is interpolated
linearly between the two samples and the input held (zero-order hold), so an irregular or
missing sample only lengthens one interval. The right-hand side and the RK4 substeps are
:func:`twsbr_core.kernels.adaptive_observer_integrate` (the same code the batch loop runs).

Command queue: with an expected delay d_e (``control.expected_delay``) the input is not the
command of the previous sample held, but the commands as they are expected to act: each
command the observer is given joins its queue (stamped with its sample) and acts on
[t_j + d_e, t_{j+1} + d_e); an interval is integrated piecewise, split where the acting
command changes (:func:`twsbr_core.kernels.observer_pieces`), y still linear between the two
samples. So the estimate, and alpha-hat, stay consistent with a plant whose commands act late.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .commands import COMMAND_QUEUE, command_queue
from .models import MODEL_CONSTANTS, PlantModel
from .prolongation import PROLONGATION_BOUNDS, ProlongationBounds
from .timebase import ns_from_time

# Section 4 of the paper: initial estimate and gains.
PAPER_INITIAL_ESTIMATE = (0.1, 0.24, 0.5, 0.5, 0.5, 0.0)
PAPER_INITIAL_ALPHA = 0.0
#: Longest interval [s] between two measurements the observer integrates. A longer one is a
#: lost stream (or a garbage stamp), not a sample: it would cost interval / max_substep RK4
#: substeps (a stamp years ahead: hours of CPU inside one call), so it is refused instead.
MAX_INTERVAL_S = 60.0

#: A sampled observer's bookkeeping (:attr:`SampledObserver.sampling`): its settings, the
#: last measurement y = (x [m], psi [rad], delta [rad]) at ``time`` [s] (``started`` after it)
#: and, with an expected delay [ns] (0: none), the commands it was given (their queue).
SAMPLING = kernels.struct(
    ("max_substep", np.float64),
    ("start_at_measurement", np.bool_),
    ("started", np.bool_),
    ("time", np.float64),
    ("y_x", np.float64),
    ("y_psi", np.float64),
    ("y_delta", np.float64),
    ("delay_ns", np.int64),
    ("queue", COMMAND_QUEUE),
)

#: The gains of observer (7) the kernels read (:attr:`AdaptiveObserver.gains`): the internal
#: model, the prolongation, theta [1/s], K = k I, S^-1 C^T = [l1 I; l2 I], the cap on P.
ADAPTIVE_OBSERVER = kernels.struct(
    ("model", MODEL_CONSTANTS),
    ("bounds", PROLONGATION_BOUNDS),
    ("theta", np.float64),
    ("k", np.float64),
    ("l1", np.float64),
    ("l2", np.float64),
    ("p_max", np.float64),
)


def observer_matrices(n_outputs: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of eq. (6) for ``n_outputs`` double integrators."""
    eye, zero = np.eye(n_outputs), np.zeros((n_outputs, n_outputs))
    a = np.block([[zero, eye], [zero, zero]])
    b = np.vstack([zero, eye])
    c = np.hstack([eye, zero])
    return a, b, c


def solve_s_bar(n_outputs: int = 3) -> np.ndarray:
    """S-bar, the SPD solution of the algebraic Lyapunov equation (8).

    (8) is S + A^T S + S A = C^T C, i.e. (A + I/2)^T S + S (A + I/2) = C^T C, solved here
    numerically (for this A, C the answer is [[1, -1], [-1, 2]] kron I3).
    """
    # Imported here, not with the module: scipy.linalg is 60-100 ms of a controller's start
    # (which imports this module through the scenario and never solves (8)).
    from scipy.linalg import solve_continuous_lyapunov

    a, _, c = observer_matrices(n_outputs)
    shifted = a + 0.5 * np.eye(a.shape[0])
    # scipy solves M X + X M^H = Q; with M = shifted^T this is (8).
    s_bar = solve_continuous_lyapunov(shifted.T, c.T @ c)
    return 0.5 * (s_bar + s_bar.T)


@dataclass(frozen=True)
class ObserverConfig:
    """Design parameters of observer (7).

    Attributes:
        theta: high-gain parameter theta [1/s] (> 1, paper: 10).
        p0: initial adaptation gain P(0) [rad^2 per unit of Y^T Y] (> 0, paper: 1).
        output_gain: K = output_gain * I3, the design matrix K of (7) (paper: identity).
        max_substep: longest RK4 substep [s] between measurements.
        p_max: upper bound on P. Not in (7): when C Y fades (alpha-hat at its prolongation
            bound, no excitation) P' = theta P grows without limit and the gain Y P Y^T makes
            the ODE stiff; the cap keeps the discretization stable. Inactive in normal runs.
        initial_estimate: xh(0) = [x, psi, delta, x', psi', delta'] (SI); default at rest
            (the paper's section-4 values, :data:`PAPER_INITIAL_ESTIMATE`, are pinned by the
            shipped paper scenarios).
        initial_alpha: rho-hat(0) [rad], section 4.
        start_at_measurement: when True (default), the positions of xh(0) are the first
            measurement instead of ``initial_estimate[:3]`` (velocities and alpha-hat keep
            theirs): what a real robot wants. False (the paper's wrong start) in the shipped
            paper scenarios.
        bounds: the Lipschitz prolongation of section 3.
    """

    theta: float = 10.0
    p0: float = 1.0
    output_gain: float = 1.0
    max_substep: float = 1e-3
    p_max: float = 1e3
    initial_estimate: tuple[float, ...] = (0.0,) * 6
    initial_alpha: float = PAPER_INITIAL_ALPHA
    start_at_measurement: bool = True
    bounds: ProlongationBounds = field(default_factory=ProlongationBounds)

    def __post_init__(self) -> None:
        checks = {
            "theta": self.theta > 0,
            "p0": self.p0 > 0,
            "output_gain": self.output_gain > 0,
            "max_substep": self.max_substep > 0,
            "p_max": self.p_max > self.p0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                raise ValueError(
                    f"observer '{name}' must be finite and > 0 (p_max > p0), got {value!r}"
                )
        if len(self.initial_estimate) != 6 or not all(
            math.isfinite(v) for v in self.initial_estimate
        ):
            raise ValueError("observer 'initial_estimate' must be 6 finite numbers")
        object.__setattr__(self, "initial_estimate", tuple(float(v) for v in self.initial_estimate))
        if not math.isfinite(self.initial_alpha):
            raise ValueError("observer 'initial_alpha' must be finite")


@dataclass(frozen=True)
class Estimate:
    """Observer output at ``time`` [s]: state estimate (SI, state order), alpha-hat [rad]."""

    time: float
    state: tuple[float, ...]
    alpha: float
    adaptation_gain: float


class SampledObserver:
    """Sampled-data bookkeeping shared by the observers: checks, time origin, holds.

    Subclasses keep their state, implement :meth:`estimate`, :meth:`_reset_state` and
    :meth:`_integrate` over one interval (y linear between the two samples, u held).
    """

    config: ObserverConfig
    #: [s] the loop delay the observer assumes (its command queue; 0: the input is held).
    expected_delay: float = 0.0

    def reset(self) -> None:
        """Back to the configured initial estimate (and, for (7), Y = 0, P = P(0)); the
        command queue empties."""
        self._reset_state()
        self._sampling = kernels.record(
            SAMPLING,
            max_substep=self.config.max_substep,
            start_at_measurement=self.config.start_at_measurement,
            started=False,
            time=math.nan,
            y_x=0.0,
            y_psi=0.0,
            y_delta=0.0,
            delay_ns=ns_from_time(self.expected_delay),
            queue=command_queue(),
        )
        self._pieces = np.empty((len(self._sampling[0]["queue"]["stamp_ns"]) + 1, 10))

    @property
    def sampling(self) -> np.ndarray:
        """The bookkeeping record :func:`kernels.take_measurement` updates (:data:`SAMPLING`)."""
        return self._sampling

    @property
    def time(self) -> float | None:
        """Time [s] of the last processed measurement (None before the first)."""
        last = self._sampling[0]
        return float(last["time"]) if last["started"] else None

    def update(
        self,
        time: float,
        measurement: Sequence[float],
        control: Sequence[float],
        control_time: float | None = None,
    ) -> Estimate:
        """Advance to ``time`` [s] and take in ``measurement`` y = [x, psi, delta] (m, rad, rad).

        ``control`` = (C_psi, C_delta) [N m] is the command computed at ``control_time`` [s]
        (default: the previous measurement's time): without an expected delay it is the input
        held since the previous measurement; with one it joins the command queue and the
        interval is integrated with the commands as they act. The first call only sets the
        time origin.

        Raises:
            ValueError: if ``time`` goes backwards or lies more than :data:`MAX_INTERVAL_S`
                after the previous measurement, or the measurement is not 3 finite numbers.
        """
        y = (float(measurement[0]), float(measurement[1]), float(measurement[2]))
        if not all(math.isfinite(v) for v in y):
            raise ValueError(f"measurement must be finite, got {y}")
        last = self.time
        if last is not None and time < last:
            raise ValueError(f"measurement time went backwards: {time} < {last}")
        if last is not None and time - last > MAX_INTERVAL_S:
            raise ValueError(
                f"measurement {time - last:.6g} s after the previous one (> {MAX_INTERVAL_S:g} s):"
                " a lost stream, not a sampling interval"
            )
        u = (float(control[0]), float(control[1]))
        queue = self._sampling["queue"]  # a view: the kernels write the record in place
        delay_ns = int(self._sampling[0]["delay_ns"])
        if delay_ns and last is not None:
            stamp = ns_from_time(last if control_time is None else control_time)
            kernels.queue_push(queue, stamp, u[0], u[1], 0.0, 0.0)
        interval, steps, y_prev = kernels.take_measurement(
            self._sampling, self._state_vector(), float(time), y
        )
        if steps > 0 and not delay_ns:
            self._integrate(interval, steps, y_prev, y, u)
        elif steps > 0:
            pieces = self._pieces
            n = kernels.observer_pieces(
                queue, delay_ns, last, interval, y_prev, y,
                self.config.max_substep, pieces,
            )  # fmt: skip
            for row in pieces[:n]:
                self._integrate(
                    float(row[0]), int(row[1]), (row[2], row[3], row[4]),
                    (row[5], row[6], row[7]), (row[8], row[9]),
                )  # fmt: skip
        return self.estimate()

    def _load_kernels(self) -> None:
        """Compile (or load from numba's disk cache) the kernels now, not at the first sample.

        A real-time node builds its observer before its first measurement arrives.
        """
        self.update(0.0, (0.0, 0.0, 0.0), (0.0, 0.0))
        self.update(self.config.max_substep, (0.0, 0.0, 0.0), (0.0, 0.0))
        if self.expected_delay:
            self.update(2.0 * self.config.max_substep, (0.0, 0.0, 0.0), (0.0, 0.0))
        self.reset()

    def estimate(self) -> Estimate:
        raise NotImplementedError

    def _state_vector(self) -> np.ndarray:
        """The internal state whose first three entries are the position estimates."""
        raise NotImplementedError

    def _reset_state(self) -> None:
        raise NotImplementedError

    def _integrate(
        self,
        interval: float,
        steps: int,
        y_prev: tuple[float, float, float],
        y: tuple[float, float, float],
        control: tuple[float, float],
    ) -> None:
        raise NotImplementedError


class AdaptiveObserver(SampledObserver):
    """Observer (7) as a sampled-data estimator: call :meth:`update` with each measurement."""

    def __init__(
        self, model: PlantModel, config: ObserverConfig | None = None, *,
        expected_delay: float = 0.0,
    ) -> None:
        self.model = model
        self.config = config or ObserverConfig()
        self.expected_delay = expected_delay
        s_bar = solve_s_bar(3)
        a, _, c = observer_matrices(3)
        # The structure S^-1 C^T = [l1 I; l2 I] is what makes the scalar code below valid.
        gain = np.linalg.solve(s_bar, c.T)
        self.s_bar = s_bar
        self._l1 = float(gain[0, 0])
        self._l2 = float(gain[3, 0])
        expected = np.vstack([self._l1 * np.eye(3), self._l2 * np.eye(3)])
        if not np.allclose(gain, expected, atol=1e-9):
            raise RuntimeError("S-bar^-1 C^T lacks the block structure observer (7) relies on")
        self._gains = kernels.record(
            ADAPTIVE_OBSERVER,
            frozen=True,
            model=model.constants,
            bounds=self.config.bounds.record,
            theta=self.config.theta,
            k=self.config.output_gain,
            l1=self._l1,
            l2=self._l2,
            p_max=self.config.p_max,
        )
        self.reset()
        self._load_kernels()

    # --------------------------------------------------------------------------------------
    @property
    def gains(self) -> np.ndarray:
        """The record of ``kernels.adaptive_observer_integrate`` (:data:`ADAPTIVE_OBSERVER`)."""
        return self._gains

    def initial_state(self) -> np.ndarray:
        """z(0) = [xh(0) (6), Y(0) = 0 (6), P(0), rho-hat(0)] (SI)."""
        cfg = self.config
        return kernels.adaptive_observer_state(cfg.initial_estimate, cfg.p0, cfg.initial_alpha)

    def _reset_state(self) -> None:
        self._z = self.initial_state()

    def _state_vector(self) -> np.ndarray:
        return self._z

    def estimate(self) -> Estimate:
        state, alpha, gain = kernels.adaptive_observer_estimate(self._z)
        time = self.time
        return Estimate(math.nan if time is None else time, state, alpha, gain)

    def _integrate(self, interval, steps, y_prev, y, control):  # noqa: ANN001, ANN202
        kernels.adaptive_observer_integrate(
            self._gains, self._z, interval, steps, y_prev, y, control
        )
