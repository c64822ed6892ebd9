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

from . import kernels
from .models import MODEL_CONSTANTS, PlantModel
from .prolongation import PROLONGATION_BOUNDS, ProlongationBounds
from .reference import ReferenceSample

LAWS = ("coupled", "paper", "lqr")

#: The gains of the sliding-mode laws the kernels read (:attr:`SlidingModeController.gains`):
#: the internal model and prolongation, k, epsilon, beta [1/s] and lambda [1/s] of (19)-(21),
#: the coupled surface s = c1 e_x + c2 e_x' + c3 e_psi + e_psi' (c1 [rad/(m s)], c2 [rad/m],
#: c3 [1/s]), and ``paper``: law (21)+(45) instead of the coupled one.
SLIDING_MODE = kernels.struct(
    ("model", MODEL_CONSTANTS),
    ("bounds", PROLONGATION_BOUNDS),
    ("k", np.float64),
    ("epsilon", np.float64),
    ("beta", np.float64),
    ("lam", np.float64),
    ("c1", np.float64),
    ("c2", np.float64),
    ("c3", np.float64),
    ("paper", np.bool_),
)

#: What a law asks for before the wheel limit: (C_psi [N m], C_delta [N m], sliding values).
Request = tuple[float, float, tuple[float, ...]]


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
    return kernels.reaching(float(s), float(k), float(epsilon), float(beta))


#: Coupled-surface designs already computed, by :func:`surface_key`. The design needs
#: scipy.signal, whose import is most of a controller process's start-up; a caller that keeps
#: designs across processes (the controller node's design cache) fills this before building.
SURFACE_DESIGNS: dict[str, tuple[float, float, float]] = {}


def surface_key(model: PlantModel, poles: Sequence[float], alpha: float = 0.0) -> str:
    """Everything :func:`coupled_surface_coefficients` depends on, exactly (float repr)."""
    return repr((type(model).__qualname__, model.params, tuple(float(p) for p in poles),
                 float(alpha)))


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
    key = surface_key(model, poles, alpha)
    known = SURFACE_DESIGNS.get(key)
    if known is not None:
        return known
    # scipy.signal takes about 0.9 s to import: only the controller's construction needs it,
    # not every process that reads a scenario (sim, observer, reference, recorder).
    from scipy.signal import place_poles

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
    design = (k1 / scale, k2 / scale, k3 / scale)
    SURFACE_DESIGNS[key] = design
    return design


class ControlLaw:
    """A law: :meth:`request` its torques, :meth:`compute` them wheel-limited (what the
    controller node publishes; the closed loop runs the two as its phases 4 and 5)."""

    config: ControllerConfig

    def request(
        self, state: Sequence[float], alpha_hat: float, reference: ReferenceSample
    ) -> Request:
        raise NotImplementedError

    def compute(
        self, state: Sequence[float], alpha_hat: float, reference: ReferenceSample
    ) -> Command:
        """The command for estimate ``state`` and ``alpha_hat``: :meth:`request`, wheel-limited."""
        return limited_command(*self.request(state, alpha_hat, reference), self.config.torque_limit)

    def _load_kernels(self) -> None:
        """Compile (or load from numba's disk cache) the kernels now, not at the first sample."""
        self.compute((0.0,) * 6, 0.0, ReferenceSample.at_rest(0.0))


class SlidingModeController(ControlLaw):
    """Eq. (21)-type control with the paper's or the coupled sliding variable.

    The law itself is :func:`twsbr_core.kernels.sliding_mode_command` (paper: rows 1-2 of (21)
    through the generalized inverse (45); coupled: equivalent control on
    s = c1 e_x + c2 e_x' + c3 e_psi + e_psi' plus the reaching law; yaw: row 3 of (21)).
    """

    def __init__(self, model: PlantModel, config: ControllerConfig | None = None) -> None:
        self.model = model
        self.config = config or ControllerConfig()
        self.surface = coupled_surface_coefficients(model, self.config.sliding_poles)
        cfg = self.config
        c1, c2, c3 = self.surface
        self._gains = kernels.record(
            SLIDING_MODE,
            frozen=True,
            model=model.constants,
            bounds=cfg.bounds.record,
            k=cfg.k,
            epsilon=cfg.epsilon,
            beta=cfg.beta,
            lam=cfg.lam,
            c1=c1,
            c2=c2,
            c3=c3,
            paper=cfg.law == "paper",
        )
        self._load_kernels()

    @property
    def gains(self) -> np.ndarray:
        """The record ``kernels.sliding_mode_command`` takes (:data:`SLIDING_MODE`)."""
        return self._gains

    def request(
        self, state: Sequence[float], alpha_hat: float, reference: ReferenceSample
    ) -> Request:
        """Unlimited (C_psi, C_delta) [N m] and the sliding variables, for estimate ``state``
        (SI, state order) and ``alpha_hat`` [rad]: paper (S_x, S_psi, S_delta) of (19),
        coupled (s, S_delta)."""
        c_psi, c_delta, s0, s1, s2 = kernels.sliding_mode_command(
            self._gains, state_tuple(state), float(alpha_hat), reference.triples()
        )
        return c_psi, c_delta, (s0, s1, s2) if self.config.law == "paper" else (s0, s1)


def state_tuple(state: Sequence[float]) -> tuple[float, ...]:
    """[x, psi, delta, x', psi', delta'] as the six floats the kernels take (SI)."""
    x, psi, delta, x_dot, psi_dot, delta_dot = state
    return float(x), float(psi), float(delta), float(x_dot), float(psi_dot), float(delta_dot)


def limited_command(
    c_psi: float, c_delta: float, sliding: tuple[float, ...], torque_limit: float
) -> Command:
    """Split (C_psi, C_delta) onto the wheels, clamp each to +-torque_limit [N m], merge back."""
    applied_psi, applied_delta, left, right, saturated = kernels.limit_torques(
        float(c_psi), float(c_delta), float(torque_limit)
    )
    return Command(
        c_psi=applied_psi,
        c_delta=applied_delta,
        c_left=left,
        c_right=right,
        sliding=sliding,
        saturated=saturated,
    )


def zero_command(n_sliding: int = 2) -> Command:
    """The safe command: zero torque on both wheels."""
    return Command(0.0, 0.0, 0.0, 0.0, (0.0,) * n_sliding, False)
