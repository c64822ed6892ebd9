"""The baseline a user would otherwise pick: LQR at upright plus a linear (Luenberger) observer.

No slope estimate: the observer's alpha-hat is always 0 and psi_ref is that of flat ground, so
on a slope the baseline leans only as far as its state error makes it. Both classes have the
interfaces of :class:`~twsbr_core.observer.AdaptiveObserver` and
:class:`~twsbr_core.control.SlidingModeController`, so the loop and the nodes run them as is.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import kernels
from .control import ControlLaw, ControllerConfig, Request, state_tuple
from .models import PlantModel
from .observer import Estimate, ObserverConfig, SampledObserver, observer_matrices
from .reference import ReferenceSample

#: The LQR gain the kernels read (:attr:`LqrController.gains`): K (2x6) of u = -K (x - x_ref),
#: u = (C_psi, C_delta) [N m], x in state order (SI).
LQR = kernels.struct(("gain", np.float64, (2, 6)))

#: The Luenberger observer's matrices the kernels read (:attr:`LinearObserver.gains`):
#: A - L C (6x6), B (6x2), L (6x3) of x-hat' = (A - L C) x-hat + B u + L y.
LINEAR_OBSERVER = kernels.struct(
    ("a_lc", np.float64, (6, 6)), ("b", np.float64, (6, 2)), ("l", np.float64, (6, 3))
)


def linearize_at_upright(model: PlantModel) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of eq. (1) at rest upright on flat ground, state order, u = (C_psi, C_delta)."""
    h = 1e-6
    f1p, f2p, *_ = model.terms(h, 0.0, 0.0)
    f1m, f2m, *_ = model.terms(-h, 0.0, 0.0)
    _, _, g11, g21, g32 = model.terms(0.0, 0.0, 0.0)
    a = np.zeros((6, 6))
    a[0:3, 3:6] = np.eye(3)
    a[3, 1] = (f1p - f1m) / (2 * h)
    a[4, 1] = (f2p - f2m) / (2 * h)
    b = np.zeros((6, 2))
    b[3, 0], b[4, 0], b[5, 1] = g11, g21, g32
    return a, b


@dataclass(frozen=True)
class LqrWeights:
    """Bryson's rule: acceptable magnitudes of each state [SI] and torque [N m]."""

    state: tuple[float, ...] = (0.05, 0.05, 0.05, 0.5, 1.0, 1.0)
    torque: tuple[float, float] = (20.0, 10.0)


def lqr_gain(model: PlantModel, weights: LqrWeights = LqrWeights()) -> np.ndarray:
    """K (2x6) of u = -K (x - x_ref): LQR on the upright model, K = R^-1 B^T X.

    X solves the continuous algebraic Riccati equation A^T X + X A - X B R^-1 B^T X + Q = 0
    (scipy; the same computation as python-control's ``lqr`` without slycot).
    """
    from scipy.linalg import solve_continuous_are

    a, b = linearize_at_upright(model)
    q = np.diag([1.0 / v**2 for v in weights.state])
    r = np.diag([1.0 / v**2 for v in weights.torque])
    x = solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ x)


class LqrController(ControlLaw):
    """u = -K (x-hat - x_ref) on the upright model; the wheel limit as for the other laws."""

    def __init__(
        self,
        model: PlantModel,
        config: ControllerConfig | None = None,
        weights: LqrWeights = LqrWeights(),
    ) -> None:
        self.model = model
        self.config = config or ControllerConfig(law="lqr")
        self.gain = lqr_gain(model, weights)
        self._gains = kernels.record(LQR, frozen=True, gain=self.gain)
        self._load_kernels()

    @property
    def gains(self) -> np.ndarray:
        """The record ``kernels.lqr_command`` takes (:data:`LQR`)."""
        return self._gains

    def request(
        self, state: Sequence[float], alpha_hat: float, reference: ReferenceSample
    ) -> Request:
        """Unlimited (C_psi, C_delta) [N m] (no sliding variables) for estimate ``state``."""
        del alpha_hat  # the baseline has no slope estimate
        c_psi, c_delta = kernels.lqr_command(self._gains, state_tuple(state), reference.triples())
        return c_psi, c_delta, ()


def luenberger_gain(model: PlantModel, poles: Sequence[float]) -> np.ndarray:
    """L (6x3) placing the eigenvalues of A - L C at ``poles`` (dual pole placement).

    Tits and Yang's method (``scipy.signal.place_poles``, as python-control's ``place``).
    """
    from scipy.signal import place_poles  # slow to import: only when the baseline is built

    a, _ = linearize_at_upright(model)
    _, _, c = observer_matrices(3)
    return place_poles(a.T, c.T, np.asarray(poles, dtype=float), method="YT").gain_matrix.T


class LinearObserver(SampledObserver):
    """x-hat' = A x-hat + B u + L (y - C x-hat) on the upright model; alpha-hat = 0.

    Discretized like the adaptive observer (RK4 substeps, y linear between samples), so the
    two are compared on the same footing.
    """

    def __init__(
        self,
        model: PlantModel,
        config: ObserverConfig | None = None,
        poles: Sequence[float] = (-8.0, -9.0, -10.0, -11.0, -12.0, -13.0),
    ) -> None:
        self.model = model
        self.config = config or ObserverConfig()
        a, b = linearize_at_upright(model)
        l_gain = luenberger_gain(model, poles)
        _, _, c = observer_matrices(3)
        self._gains = kernels.record(
            LINEAR_OBSERVER, frozen=True, a_lc=a - l_gain @ c, b=b, l=l_gain
        )
        self.reset()
        self._load_kernels()

    @property
    def gains(self) -> np.ndarray:
        """The record ``kernels.linear_observer_integrate`` takes (:data:`LINEAR_OBSERVER`)."""
        return self._gains

    @property
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A - L C, B, L) of the observer ODE: shapes (6, 6), (6, 2), (6, 3)."""
        gains = self._gains[0]
        return gains["a_lc"], gains["b"], gains["l"]

    def initial_state(self) -> np.ndarray:
        """x-hat(0) [x, psi, delta, x', psi', delta'] (SI)."""
        return np.array(self.config.initial_estimate, dtype=float)

    def _reset_state(self) -> None:
        self._x = self.initial_state()

    def _state_vector(self) -> np.ndarray:
        return self._x

    def estimate(self) -> Estimate:
        time = self.time
        return Estimate(math.nan if time is None else time, tuple(self._x.tolist()), 0.0, math.nan)

    def _integrate(self, interval, steps, y_prev, y, control):  # noqa: ANN001, ANN202
        kernels.linear_observer_integrate(self._gains, self._x, interval, steps, y_prev, y, control)
