"""Checks of the paper's claims, computed (not quoted): the README's "What the paper gets wrong".

- :func:`closed_loop_eigenvalues`: a law, linearized with the true state fed back, at rest.
- :func:`energy_drift`: energy gained by a model with zero input (the robot's energy function).
- :func:`equilibrium_table`: eq. (18) against the exact static equilibria of both models.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from twsbr_core.control import ControllerConfig, SlidingModeController
from twsbr_core.models import PlantModel, make_model, paper_equilibrium_pitch
from twsbr_core.params import TABLE_1, RobotParameters
from twsbr_core.reference import ReferenceSample


def closed_loop_jacobian(
    model: PlantModel, config: ControllerConfig, alpha: float = 0.0, step: float = 1e-6
) -> np.ndarray:
    """Jacobian (6x6) of x' = f(x, u(x)) at the model's rest point on slope ``alpha``.

    The law sees the true state and the true alpha (no observer), and the reference is the rest
    point itself, so any instability belongs to the law, not to estimation. The boundary layer
    is linear there (k S / (|S| + eps) ~ (k / eps) S); it is replaced by that linear term so the
    finite differences do not straddle the kink of |S|.
    """
    linear = dataclasses.replace(
        config, k=1e-300, beta=config.beta + config.k / config.epsilon, torque_limit=1e9
    )
    controller = SlidingModeController(model, linear)
    psi0 = model.equilibrium_pitch(alpha)
    rest = np.array([0.0, psi0, 0.0, 0.0, 0.0, 0.0])
    reference = ReferenceSample(0.0, (0.0, 0.0, 0.0), (psi0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def vector_field(state: np.ndarray) -> np.ndarray:
        command = controller.compute(state, alpha, reference)
        acc = model.accelerations(state, alpha, command.c_psi, command.c_delta)
        return np.array([state[3], state[4], state[5], *acc])

    jac = np.zeros((6, 6))
    for j in range(6):
        dx = np.zeros(6)
        dx[j] = step
        jac[:, j] = (vector_field(rest + dx) - vector_field(rest - dx)) / (2 * step)
    return jac


def closed_loop_eigenvalues(
    model: PlantModel, config: ControllerConfig, alpha: float = 0.0
) -> np.ndarray:
    """Eigenvalues [1/s] of :func:`closed_loop_jacobian`, sorted by decreasing real part."""
    eig = np.linalg.eigvals(closed_loop_jacobian(model, config, alpha))
    return eig[np.argsort(-eig.real)]


def energy_drift(
    model: PlantModel,
    initial_state: Sequence[float],
    alpha: float,
    duration: float,
    step: float = 2e-4,
) -> float:
    """Energy [J] gained over ``duration`` [s] with zero torque, no disturbance (RK4)."""

    def f(s: np.ndarray) -> np.ndarray:
        return np.array([s[3], s[4], s[5], *model.accelerations(s, alpha, 0.0, 0.0)])

    state = np.asarray(initial_state, dtype=float)
    e0 = model.energy(state, alpha)
    for _ in range(int(round(duration / step))):
        k1 = f(state)
        k2 = f(state + 0.5 * step * k1)
        k3 = f(state + 0.5 * step * k2)
        k4 = f(state + step * k3)
        state = state + step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return model.energy(state, alpha) - e0


def equilibrium_table(
    alphas: Sequence[float], params: RobotParameters = TABLE_1
) -> list[dict[str, float]]:
    """Per slope [rad]: eq. (18), the physical and the paper model's exact equilibria [rad]."""
    physical, paper = make_model("physical", params), make_model("paper", params)
    rows = []
    for alpha in alphas:
        exact = physical.equilibrium_pitch(alpha)
        eq18 = paper_equilibrium_pitch(params, alpha)
        rows.append(
            {
                "alpha_rad": float(alpha),
                "eq18_rad": eq18,
                "physical_exact_rad": exact,
                "paper_model_exact_rad": paper.equilibrium_pitch(alpha),
                "eq18_relative_error": (eq18 - exact) / exact if exact else 0.0,
            }
        )
    return rows
