"""Sliding-mode control laws: the paper's (19)-(21) with (45), and a coupled surface that balances.

Both laws take the observer's estimate (xh, alpha-hat) and a :class:`ReferenceSample`, evaluate
F-tilde and G-tilde of the controller's internal model at (xh, alpha-hat) (the Lipschitz
prolongation), use the boundary-layer reaching term k S / (|S| + eps) + beta S, and return the
torques (C_psi, C_delta) split onto the wheels and limited per wheel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import place_poles

from .models import PlantModel, merge_torques, split_torques
from .prolongation import ProlongationBounds
from .reference import ReferenceSample

LAWS = ("coupled", "paper", "lqr")


@dataclass(frozen=True)
class ControllerConfig:
    """Design parameters of the laws (section 4 values as defaults).

    Attributes:
        law: ``'coupled'`` (default, balances), ``'paper'`` (eq. (21) with (45)) or ``'lqr'``
            (the baseline of :mod:`twsbr_core.baseline`: LQR + linear observer, no slope).
        k: reaching gain k of (21) (paper: 16).
        epsilon: boundary-layer width eps of (21) (paper: 0.1).
        beta: linear reaching gain beta of (21) [1/s] (paper: 10).
        lam: lambda of the sliding variable (19) [1/s] (paper: 10); the yaw channel of both laws.
        sliding_poles: poles [1/s] of the reduced (sliding) x/psi dynamics of the coupled surface.
        torque_limit: |C_L|, |C_R| limit [N m], applied after the split.
        bounds: the Lipschitz prolongation used inside F-tilde and G-tilde.
    """

    law: str = "coupled"
    k: float = 16.0
    epsilon: float = 0.1
    beta: float = 10.0
    lam: float = 10.0
    sliding_poles: tuple[float, float, float] = (-6.0, -7.0, -8.0)
    torque_limit: float = 100.0
    bounds: ProlongationBounds = field(default_factory=ProlongationBounds)

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"controller 'law' must be one of {LAWS}, got {self.law!r}")
        for name in ("k", "epsilon", "beta", "lam", "torque_limit"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"controller '{name}' must be finite and > 0, got {value!r}")
        poles = tuple(float(p) for p in self.sliding_poles)
        if len(poles) != 3 or not all(math.isfinite(p) and p < 0 for p in poles):
            raise ValueError("controller 'sliding_poles' must be 3 finite negative numbers")
        if len(set(poles)) != 3:
            raise ValueError("controller 'sliding_poles' must be distinct")
        object.__setattr__(self, "sliding_poles", poles)


@dataclass(frozen=True)
class Command:
    """One control output.

    Attributes:
        c_psi, c_delta: torques [N m] actually commanded (after the wheel limit).
        c_left, c_right: wheel torques [N m] after the limit.
        sliding: the sliding variables (paper: S of (19), 3 values; coupled: [s, S_delta]).
        saturated: True when the wheel limit clipped the request.
    """

    c_psi: float
    c_delta: float
    c_left: float
    c_right: float
    sliding: tuple[float, ...]
    saturated: bool


def reaching(s: float, k: float, epsilon: float, beta: float) -> float:
    """Boundary-layer reaching term k s / (|s| + eps) + beta s of (21)."""
    return k * s / (abs(s) + epsilon) + beta * s


def coupled_surface_coefficients(
    model: PlantModel, poles: Sequence[float], alpha: float = 0.0
) -> tuple[float, float, float]:
    """(c1, c2, c3) of s = c1 (x - x_r) + c2 (x' - x_r') + c3 (psi - psi_ref) + psi'.

    The model is linearized at rest at its equilibrium on slope ``alpha``:
    x'' = a1 psi + b1 u, psi'' = a2 psi + b2 u. In regular form, z = x' - (b1/b2) psi' is
    unactuated: x' = z + (b1/b2) w, z' = (a1 - b1 a2 / b2) psi, psi' = w. Treating w = psi' as
    the input of that 3-state system, pole placement gives w = -K [x, z, psi]; the surface is
    s ~ w + K [x, z, psi], normalized so psi' has coefficient 1. On s = 0 the errors then
    decay with exactly the chosen ``poles``.
    """
    psi0 = model.equilibrium_pitch(alpha)
    h = 1e-6
    f1p, f2p, *_ = model.terms(psi0 + h, 0.0, alpha)
    f1m, f2m, *_ = model.terms(psi0 - h, 0.0, alpha)
    _, _, g11, g21, _ = model.terms(psi0, 0.0, alpha)
    # Gravity terms at rest, plus the equilibrium torque's share of the slope of G.
    u0 = model.equilibrium_torque(psi0, alpha)
    _, _, g11p, g21p, _ = model.terms(psi0 + h, 0.0, alpha)
    _, _, g11m, g21m, _ = model.terms(psi0 - h, 0.0, alpha)
    a1 = (f1p - f1m + (g11p - g11m) * u0) / (2 * h)
    a2 = (f2p - f2m + (g21p - g21m) * u0) / (2 * h)
    b1, b2 = g11, g21
    ratio = b1 / b2
    a_reduced = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, a1 - ratio * a2], [0.0, 0.0, 0.0]])
    b_reduced = np.array([[ratio], [0.0], [1.0]])
    gains = place_poles(a_reduced, b_reduced, np.asarray(poles, dtype=float)).gain_matrix[0]
    k1, k2, k3 = (float(v) for v in gains)
    scale = 1.0 - k2 * ratio
    if abs(scale) < 1e-9:
        raise ValueError("sliding poles give a surface without psi' (degenerate); choose others")
    return k1 / scale, k2 / scale, k3 / scale


class SlidingModeController:
    """Eq. (21)-type control with the paper's or the coupled sliding variable."""

    def __init__(self, model: PlantModel, config: ControllerConfig | None = None) -> None:
        self.model = model
        self.config = config or ControllerConfig()
        self.surface = coupled_surface_coefficients(model, self.config.sliding_poles)

    def compute(
        self, state: Sequence[float], alpha_hat: float, reference: ReferenceSample
    ) -> Command:
        """Torques for estimate ``state`` (SI, state order) and ``alpha_hat`` [rad]."""
        cfg = self.config
        psi_s, w_s, alpha_s, _ = cfg.bounds.saturate(state[1], state[4], alpha_hat)
        f1, f2, g11, g21, g32 = self.model.terms(psi_s, w_s, alpha_s)
        x_r, psi_r, delta_r = reference.x, reference.psi, reference.delta
        # Yaw channel, eq. (19)-(21) row 3 (F3 = 0): both laws.
        e_d = delta_r[0] - state[2]
        e_d_dot = delta_r[1] - state[5]
        s_delta = cfg.lam * e_d + e_d_dot
        c_delta = (
            delta_r[2] + cfg.lam * e_d_dot + reaching(s_delta, cfg.k, cfg.epsilon, cfg.beta)
        ) / g32
        if cfg.law == "paper":
            c_psi, sliding = self._paper_x_psi(state, f1, f2, g11, g21, x_r, psi_r)
            sliding = (*sliding, s_delta)
        else:
            c_psi, s = self._coupled_x_psi(state, f1, f2, g11, g21, x_r, psi_r)
            sliding = (s, s_delta)
        return self._limited(c_psi, c_delta, sliding)

    def _paper_x_psi(self, state, f1, f2, g11, g21, x_r, psi_r):  # noqa: ANN001, ANN202
        """Rows 1-2 of (21) through the generalized inverse (45): one torque, two channels."""
        cfg = self.config
        v = []
        sliding = []
        for i, (ref, f) in enumerate(((x_r, f1), (psi_r, f2))):
            e = ref[0] - state[i]
            e_dot = ref[1] - state[3 + i]
            s = cfg.lam * e + e_dot  # (19)
            sliding.append(s)
            v.append(ref[2] - f + cfg.lam * e_dot + reaching(s, cfg.k, cfg.epsilon, cfg.beta))
        return v[0] / (2.0 * g11) + v[1] / (2.0 * g21), tuple(sliding)

    def _coupled_x_psi(self, state, f1, f2, g11, g21, x_r, psi_r):  # noqa: ANN001, ANN202
        """Equivalent control on s = c1 e_x + c2 e_x' + c3 e_psi + e_psi' plus the reaching law.

        s' = c1 e_x' + c2 (f1 + g11 u - x_r'') + c3 e_psi' + f2 + g21 u - psi_ref'' is set to
        -(k s / (|s| + eps) + beta s) and solved for u = C_psi.
        """
        cfg = self.config
        c1, c2, c3 = self.surface
        e_x = state[0] - x_r[0]
        e_v = state[3] - x_r[1]
        e_psi = state[1] - psi_r[0]
        e_w = state[4] - psi_r[1]
        s = c1 * e_x + c2 * e_v + c3 * e_psi + e_w
        drift = c1 * e_v + c2 * (f1 - x_r[2]) + c3 * e_w + f2 - psi_r[2]
        c_psi = -(reaching(s, cfg.k, cfg.epsilon, cfg.beta) + drift) / (c2 * g11 + g21)
        return c_psi, s

    def _limited(self, c_psi: float, c_delta: float, sliding: tuple[float, ...]) -> Command:
        return limited_command(c_psi, c_delta, sliding, self.config.torque_limit)


def limited_command(
    c_psi: float, c_delta: float, sliding: tuple[float, ...], torque_limit: float
) -> Command:
    """Split (C_psi, C_delta) onto the wheels, clamp each to +-torque_limit [N m], merge back."""
    c_left, c_right = split_torques(c_psi, c_delta)
    left = max(-torque_limit, min(torque_limit, c_left))
    right = max(-torque_limit, min(torque_limit, c_right))
    applied_psi, applied_delta = merge_torques(left, right)
    return Command(
        c_psi=applied_psi,
        c_delta=applied_delta,
        c_left=left,
        c_right=right,
        sliding=sliding,
        saturated=(left != c_left) or (right != c_right),
    )


def zero_command(n_sliding: int = 2) -> Command:
    """The safe command: zero torque on both wheels."""
    return Command(0.0, 0.0, 0.0, 0.0, (0.0,) * n_sliding, False)
