"""Constrained linear MPC on the upright linearization, solved by ProxQP at every sample.

Model: (A, B) = :func:`twsbr_core.baseline.linearize_at_upright` of the controller's internal
model (nominal), zero-order hold at the control period T (:func:`zoh`). The decision variables
are the wheel torques w_i = (C_L, C_R) [N m], so the per-wheel limit is a box:
(C_psi, C_delta) = M w with M = [[1/2, 1/2], [-1/2, 1/2]] (README conventions), and

    e_{i+1} = A_d e_i + B_d M w_i,   e_0 = x-hat - x_ref                               (1)

    min_W  sum_{i=1}^{N-1} e_i' Q e_i  +  e_N' P e_N  +  sum_{i=0}^{N-1} w_i' R_w w_i       (2)
    s.t.   -U <= w_i <= U  (each wheel, each step)                                     (3)

Q = diag(1 / s_j^2), R = diag(1 / u_j^2): the Bryson weights of the LQR baseline
(:class:`~twsbr_core.baseline.LqrWeights`), R_w = M' R M; P solves the discrete algebraic
Riccati equation of (A_d, B_d M, Q, R_w), so with no active limit the first input of (2) is
the discrete LQR's, w_0 = -K_d e_0, K_d = (R_w + B_w' P B_w)^-1 B_w' P A_d.

Condensed (E = Phi e_0 + Gamma W, W the N stacked inputs): 1/2 W' H W + g' W with
H = Gamma' Qbar Gamma + Rbar constant and g = F e_0, F = Gamma' Qbar Phi, so per sample only g
changes. ProxQP (proxsuite's baseline build, :mod:`twsbr_mpc.qp`: reproducible to the bit;
dense backend, box constraints) solves it, warm-started from the previous solution shifted by
one step. A failed solve (not converged within
:data:`MAX_ITERATIONS`, or a non-finite answer) and, when a time budget is set (real time
only), a solve that took longer than the budget give the discrete LQR command clipped to the
box instead, and are counted (:class:`MpcStatistics`).

The state estimate is the baseline's :class:`~twsbr_core.baseline.LinearObserver` (no slope
estimate, as LQR): :func:`twsbr_core.loop.build_observer` pairs it with ``control.law: mpc``.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from twsbr_core.baseline import LqrWeights, linearize_at_upright
from twsbr_core.control import Command, ControlLaw, ControllerConfig, Request, limited_command
from twsbr_core.models import PlantModel, make_model
from twsbr_core.reference import ReferenceSample
from twsbr_core.timebase import period_ns, time_from_ns

from .qp import proxqp

#: (C_psi, C_delta) = M_WHEELS (C_L, C_R).
M_WHEELS = np.array([[0.5, 0.5], [-0.5, 0.5]])
#: The LQR baseline's Bryson weights, the default of Q and R.
BRYSON = LqrWeights()
#: Absolute tolerance of ProxQP's primal and dual residuals (no relative one).
EPS_ABS = 1e-6
#: A solve that has not converged after this many iterations counts as failed (the
#: warm-started solves measured take 1 iteration at p50 and 72 at most: bench/mpc.py).
MAX_ITERATIONS = 1000
#: Solve times kept for :meth:`MpcController.take_statistics` (a window, oldest dropped).
WINDOW_SAMPLES = 100_000


def zoh(a: np.ndarray, b: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_d, B_d) of x' = A x + B u with u held over ``period`` [s] (matrix exponential)."""
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    e = expm(big * period)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True)
class MpcProblem:
    """The condensed QP of (1)-(3) and the discrete LQR of the same weights.

    Attributes:
        hessian: H (2N x 2N), constant.
        linear: F (2N x 6), g = F e_0.
        lqr_gain: K_d (2 x 6) of w = -K_d e_0 (wheel torques [N m]; the unconstrained MPC).
        ad, bw: A_d (6 x 6), B_d M (6 x 2) of (1).
        riccati: P (6 x 6), the terminal cost.
    """

    hessian: np.ndarray
    linear: np.ndarray
    lqr_gain: np.ndarray
    ad: np.ndarray
    bw: np.ndarray
    riccati: np.ndarray


def condensed_problem(
    model: PlantModel, period: float, horizon: int, weights: LqrWeights = BRYSON
) -> MpcProblem:
    """H, F and K_d of (1)-(3) for ``model`` at control ``period`` [s], ``horizon`` steps."""
    a, b = linearize_at_upright(model)
    ad, bd = zoh(a, b, period)
    bw = bd @ M_WHEELS
    q = np.diag([1.0 / v**2 for v in weights.state])
    r = np.diag([1.0 / v**2 for v in weights.torque])
    rw = M_WHEELS.T @ r @ M_WHEELS
    p = solve_discrete_are(ad, bw, q, rw)
    n, m, steps = 6, 2, horizon
    # Row block i of Phi is A_d^(i+1); block (i, j <= i) of Gamma is A_d^(i-j) B_w.
    powers = [np.eye(n)]
    for _ in range(steps):
        powers.append(ad @ powers[-1])
    phi = np.vstack(powers[1:])
    gamma = np.zeros((steps * n, steps * m))
    for i in range(steps):
        for j in range(i + 1):
            gamma[i * n : (i + 1) * n, j * m : (j + 1) * m] = powers[i - j] @ bw
    qbar = np.kron(np.eye(steps), q)
    qbar[-n:, -n:] = p
    hessian = gamma.T @ qbar @ gamma + np.kron(np.eye(steps), rw)
    hessian = 0.5 * (hessian + hessian.T)
    lqr_gain = np.linalg.solve(rw + bw.T @ p @ bw, bw.T @ p @ ad)
    return MpcProblem(hessian, gamma.T @ qbar @ phi, lqr_gain, ad, bw, p)


@dataclass(frozen=True)
class MpcStatistics:
    """Solves of one window (since the last :meth:`MpcController.take_statistics`) and totals.

    Attributes:
        solve_times: seconds per solve of the window (``qp.update`` + ``qp.solve``, wall).
        iterations: ProxQP iterations per solve of the window.
        solves: solves in total.
        overruns: samples in total answered by the LQR because the solve exceeded the budget.
        failures: samples in total answered by the LQR because the solve failed.
        active: samples in total whose first input has a wheel at its limit.
    """

    solve_times: np.ndarray
    iterations: np.ndarray
    solves: int
    overruns: int
    failures: int
    active: int

    def summary(self) -> dict[str, object]:
        """Window percentiles [us] and totals, as ``/diagnostics`` values."""
        out: dict[str, object] = {}
        if len(self.solve_times):
            us = self.solve_times * 1e6
            out.update({
                "mpc.solve_us.p50": f"{np.percentile(us, 50):.0f}",
                "mpc.solve_us.p99": f"{np.percentile(us, 99):.0f}",
                "mpc.solve_us.max": f"{us.max():.0f}",
                "mpc.iterations.max": int(self.iterations.max()),
            })  # fmt: skip
        out.update({
            "mpc.solves": self.solves, "mpc.fallback.overrun": self.overruns,
            "mpc.fallback.failure": self.failures, "mpc.limit_active_samples": self.active,
        })  # fmt: skip
        return out


class MpcController(ControlLaw):
    """The MPC of the module docstring; the interface of the other laws (:class:`ControlLaw`).

    Args:
        model: the controller's internal model (linearized at upright).
        config: ``law`` should be ``'mpc'``; ``torque_limit`` is U of (3) [N m],
            ``mpc_horizon`` is N [samples].
        period: control period T [s] (the ZOH of (1)).
        weights: Bryson weights of Q and R (default: the LQR baseline's).
        time_budget: longest solve [s] whose answer is used; a longer one gives the LQR
            command (counted). ``None``: no budget (offline and lockstep: deterministic).
        warm_start: start each solve from the previous solution shifted by one step
            (``False``: from zero; the benchmark's comparison).
        eps_abs: ProxQP's absolute residual tolerance.
    """

    def __init__(
        self,
        model: PlantModel,
        config: ControllerConfig,
        period: float,
        weights: LqrWeights = BRYSON,
        time_budget: float | None = None,
        warm_start: bool = True,
        eps_abs: float = EPS_ABS,
    ) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"MPC period must be finite and > 0 s, got {period!r}")
        self.model = model
        self.config = config
        self.period = period
        self.horizon = int(config.mpc_horizon)
        self.time_budget = time_budget
        self.warm_start = warm_start
        self.problem = condensed_problem(model, period, self.horizon, weights)
        self.torque_limit = float(config.torque_limit)
        size = 2 * self.horizon
        qp = proxqp.dense.QP(size, 0, 0, True)  # n, n_eq, n_in, box constraints
        qp.settings.eps_abs = eps_abs
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = MAX_ITERATIONS
        qp.settings.initial_guess = proxqp.InitialGuess.WARM_START
        box = np.full(size, self.torque_limit)
        qp.init(self.problem.hessian, np.zeros(size), None, None, None, None, None, -box, box)
        self._qp = qp
        self._linear_columns = [np.ascontiguousarray(c) for c in self.problem.linear.T]
        self._gain_columns = [np.ascontiguousarray(c) for c in self.problem.lqr_gain.T]
        self._eps = eps_abs
        self._solved = proxqp.QPSolverOutput.PROXQP_SOLVED
        self._warm = np.zeros(size)  # W of the last solve
        self._times: deque[float] = deque(maxlen=WINDOW_SAMPLES)
        self._iterations: deque[int] = deque(maxlen=WINDOW_SAMPLES)
        self.solves = self.overruns = self.failures = self.active = 0

    def reset(self) -> None:
        """Forget the warm start (a new run)."""
        self._warm[:] = 0.0

    def wheel_torques(self, error: np.ndarray) -> tuple[float, float]:
        """(C_L, C_R) [N m] within +-U for state error e_0 = x-hat - x_ref (state order, SI)."""
        limit = self.torque_limit
        g = self._product(self._linear_columns, error)
        if self.warm_start:  # shifted by one step, the last input repeated
            warm = np.concatenate([self._warm[2:], self._warm[-2:]])
        else:
            warm = np.zeros_like(self._warm)
        start = time.perf_counter()
        x, iterations, solved = self._solve(g, warm)
        elapsed = time.perf_counter() - start
        self.solves += 1
        self._times.append(elapsed)
        self._iterations.append(iterations)
        if not solved or not np.all(np.isfinite(x)):
            self.failures += 1
            self.reset()
            return self._lqr(error)
        self._warm = np.clip(x, -limit, limit)
        if self.time_budget is not None and elapsed > self.time_budget:
            self.overruns += 1
            return self._lqr(error)
        left, right = float(self._warm[0]), float(self._warm[1])
        # ProxQP meets the box to eps_abs: a wheel that close to U is at the limit.
        if max(abs(left), abs(right)) >= limit - 10 * self._eps:
            self.active += 1
        return left, right

    @staticmethod
    def _product(columns: list[np.ndarray], vector: np.ndarray) -> np.ndarray:
        """sum_j columns[j] vector[j], summed in the order of j.

        Written out instead of ``matrix @ vector``, whose BLAS kernels may choose the order
        of the sum by the operands' memory alignment: the same estimate must give the same
        torque to the last bit in every process (the lockstep graph equals the offline run).
        """
        out = columns[0] * vector[0]
        for j in range(1, len(columns)):
            out += columns[j] * vector[j]
        return out

    def _solve(self, g: np.ndarray, warm: np.ndarray) -> tuple[np.ndarray, int, bool]:
        """(W, iterations, converged) of the QP with linear term ``g``, started at ``warm``."""
        self._qp.update(g=g)
        self._qp.solve(warm, None, None)
        results = self._qp.results
        return results.x, int(results.info.iter), results.info.status == self._solved

    def _lqr(self, error: np.ndarray) -> tuple[float, float]:
        """The fallback: the discrete LQR of the same weights, each wheel clipped to +-U."""
        left, right = -self._product(self._gain_columns, error)
        limit = self.torque_limit
        return float(np.clip(left, -limit, limit)), float(np.clip(right, -limit, limit))

    def request(
        self, state: Sequence[float], alpha_hat: float, reference: ReferenceSample
    ) -> Request:
        """(C_psi, C_delta) [N m] of the first MPC input (no sliding variables)."""
        del alpha_hat  # no slope estimate, as the LQR baseline
        x, psi, delta = reference.x, reference.psi, reference.delta
        ref = np.array((x[0], psi[0], delta[0], x[1], psi[1], delta[1]))  # state order
        left, right = self.wheel_torques(np.asarray(state, dtype=float) - ref)
        return 0.5 * (left + right), 0.5 * (right - left), ()  # M_WHEELS (C_L, C_R)

    def compute(
        self, state: Sequence[float], alpha_hat: float, reference: ReferenceSample
    ) -> Command:
        """The command for estimate ``state``: within +-U per wheel always (``saturated``:
        a wheel at its limit)."""
        active = self.active
        command = limited_command(*self.request(state, alpha_hat, reference), self.torque_limit)
        return replace(command, saturated=command.saturated or self.active > active)

    def take_statistics(self) -> MpcStatistics:
        """The solves since the last call, and the totals; starts a new window."""
        stats = MpcStatistics(
            np.array(self._times, dtype=float), np.array(self._iterations, dtype=int),
            self.solves, self.overruns, self.failures, self.active,
        )  # fmt: skip
        self._times.clear()
        self._iterations.clear()
        return stats

    def diagnostics(self) -> dict[str, object]:
        """``/diagnostics`` values: :meth:`take_statistics` summarized (a new window)."""
        return self.take_statistics().summary()


def build(scenario: Any) -> MpcController:
    """The MPC of a :class:`~twsbr_core.scenario.Scenario` (the ``twsbr_core.control_laws``
    entry point ``mpc``, called by :func:`twsbr_core.loop.build_controller`)."""
    model = make_model(scenario.control_model, scenario.robot)
    period = time_from_ns(period_ns(scenario.control_rate))  # the loop's sample period
    return MpcController(model, scenario.controller, period)
