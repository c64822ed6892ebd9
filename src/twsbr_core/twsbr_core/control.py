"""Sliding-mode control laws: the paper's (19)-(21) with (45), a coupled surface that balances,
and the robust coupled law (the default) that balances within the torque a robot has.

The laws take the observer's estimate (xh, alpha-hat) and a :class:`ReferenceSample`, evaluate
F-tilde and G-tilde of the controller's internal model at (xh, alpha-hat) (the Lipschitz
prolongation), use the boundary-layer reaching term k S / (|S| + eps) + beta S, and return the
torques (C_psi, C_delta) split onto the wheels and limited per wheel.

``robust``: the coupled law with (1) nested saturations of its surface's outer loop, a speed
bound inside a lean bound that follows the torque left once the slope is held, their
derivatives in the equivalent control, (2) a floor on the input gain of s', (3) balance-first
torque allocation, and (4), with ``expected_delay``, the estimate predicted to the time the
command acts over the commands still in flight (observer (7) then integrates the commands as
they act: :mod:`twsbr_core.commands`). Inside the bounds it is the coupled law.
(:func:`twsbr_core.kernels.robust_surface`, :func:`~twsbr_core.kernels.allocate_torques`,
:func:`~twsbr_core.kernels.predict_state`.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .commands import command_queue, newest_stamp
from .devices import ACTUATOR
from .models import MODEL_CONSTANTS, PlantModel
from .plant import SINUSOID, SLOPE_CHANGE
from .prolongation import PROLONGATION_BOUNDS, ProlongationBounds
from .reference import ReferenceSample
from .timebase import ns_from_time

LAWS = ("robust", "coupled", "paper", "lqr", "mpc")
#: Laws that estimate with the LQR baseline's linear observer (no slope estimate).
LINEAR_OBSERVER_LAWS = ("lqr", "mpc")
ALLOCATIONS = ("balance_first", "per_wheel")
#: Longest RK4 step [s] of the prediction over the expected delay.
PREDICTION_STEP = 1e-3

#: The gains of the sliding-mode laws the kernels read (:attr:`SlidingModeController.gains`):
#: the internal model and prolongation, k, epsilon, beta [1/s] and lambda [1/s] of (19)-(21),
#: the coupled surface s = c1 e_x + c2 e_x' + c3 e_psi + e_psi' (c1 [rad/(m s)], c2 [rad/m],
#: c3 [1/s]), ``paper``: law (21)+(45) instead of the coupled one, ``robust``: the robust
#: coupled law and its settings (:func:`twsbr_core.kernels.robust_surface`: the torque limit
#: [N m] it assumes, the lean bound's fraction and cap [rad], the speed bound [m/s], the knee
#: of the saturations, the floor of the input gain, the lean one N m holds [rad / N m]).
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
    ("robust", np.bool_),
    ("torque_limit", np.float64),
    ("lean_fraction", np.float64),
    ("lean_max", np.float64),
    ("speed_max", np.float64),
    ("saturation_margin", np.float64),
    ("gain_floor", np.float64),
    ("lean_per_torque", np.float64),
)

#: What :func:`twsbr_core.kernels.predict_state` reads (:attr:`ControlLaw.prediction`): the
#: internal model (motors without dynamics), the |alpha-hat| clamp [rad], the expected delay
#: [ns] (0: no prediction) and the RK4 step [s].
PREDICTION = kernels.struct(
    ("model", MODEL_CONSTANTS),
    ("actuator", ACTUATOR),
    ("alpha_limit", np.float64),
    ("delay_ns", np.int64),
    ("step", np.float64),
)

#: What a law asks for before the wheel limit: (C_psi [N m], C_delta [N m], sliding values).
Request = tuple[float, float, tuple[float, ...]]


@dataclass(frozen=True)
class ControllerConfig:
    """Design parameters of the laws (section 4 values as defaults).

    Attributes:
        law: ``'robust'`` (default: the robust coupled law), ``'coupled'`` (balances with
            torque to spare), ``'paper'`` (eq. (21) with (45)), ``'lqr'`` (the baseline of
            :mod:`twsbr_core.baseline`: LQR + linear observer, no slope) or ``'mpc'``
            (constrained MPC with the same observer, package ``twsbr_mpc``).
        k: reaching gain k of (21) (paper: 16).
        epsilon: boundary-layer width eps of (21) (paper: 0.1).
        beta: linear reaching gain beta of (21) [1/s] (paper: 10).
        lam: lambda of the sliding variable (19) [1/s] (paper: 10); the yaw channel of every
            sliding-mode law.
        sliding_poles: poles [1/s] of the reduced (sliding) x/psi dynamics of the coupled surface.
        torque_limit: |C_L|, |C_R| limit [N m], applied after the split (what the law assumes).
        lean_fraction: robust: the lean bound is this fraction of the lean the spare torque
            holds at rest (0: no lean bound).
        lean_max: robust: cap of the lean bound [rad].
        speed_max: robust: bound of the surface's speed demand [m/s] (0: none).
        saturation_margin: robust: fraction of each bound over which its smooth saturation
            bends (0 < margin < 1).
        gain_floor: robust: |input gain of s'| is kept at least this fraction of |g21| (0: no
            floor).
        allocation: ``'balance_first'`` (C_psi clipped first, C_delta gets the torque left) or
            ``'per_wheel'`` (each wheel clipped, pitch and yaw torque lost alike); None:
            balance-first for the robust law, per wheel for the others (:attr:`balance_first`).
        expected_delay: [s] the loop delay the controller and the observer assume: the
            command computed at t_k acts from t_k + expected_delay (0: at once).
        mpc_horizon: prediction horizon N of the MPC [samples].
        bounds: the Lipschitz prolongation used inside F-tilde and G-tilde.
    """

    law: str = "robust"
    k: float = 16.0
    epsilon: float = 0.1
    beta: float = 10.0
    lam: float = 10.0
    sliding_poles: tuple[float, float, float] = (-6.0, -7.0, -8.0)
    torque_limit: float = 100.0
    lean_fraction: float = 0.4
    lean_max: float = 0.3
    speed_max: float = 1.0
    saturation_margin: float = 0.2
    gain_floor: float = 0.05
    allocation: str | None = None
    expected_delay: float = 0.0
    mpc_horizon: int = 50
    bounds: ProlongationBounds = field(default_factory=ProlongationBounds)

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"controller 'law' must be one of {LAWS}, got {self.law!r}")
        if self.allocation is not None and self.allocation not in ALLOCATIONS:
            raise ValueError(
                f"controller 'allocation' must be one of {ALLOCATIONS}, got {self.allocation!r}"
            )
        for name in ("k", "epsilon", "beta", "lam", "torque_limit", "lean_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"controller '{name}' must be finite and > 0, got {value!r}")
        for name, ok in (
            ("lean_fraction", self.lean_fraction >= 0),
            ("speed_max", self.speed_max >= 0),
            ("expected_delay", self.expected_delay >= 0),
            ("saturation_margin", 0 < self.saturation_margin < 1),
            ("gain_floor", 0 <= self.gain_floor < 1),
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                raise ValueError(f"controller '{name}' is out of range, got {value!r}")
        horizon = self.mpc_horizon
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise ValueError(f"controller 'mpc_horizon' must be an integer >= 1, got {horizon!r}")
        poles = tuple(float(p) for p in self.sliding_poles)
        if len(poles) != 3 or not all(math.isfinite(p) and p < 0 for p in poles):
            raise ValueError("controller 'sliding_poles' must be 3 finite negative numbers")
        if len(set(poles)) != 3:
            raise ValueError("controller 'sliding_poles' must be distinct")
        object.__setattr__(self, "sliding_poles", poles)

    @property
    def balance_first(self) -> bool:
        """Whether the wheel limit allocates balance first (``allocation``; unset: the robust
        law does, the others clip per wheel)."""
        if self.allocation is None:
            return self.law == "robust"
        return self.allocation == "balance_first"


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


#: Empty slope and disturbance tables: the prediction assumes neither.
_NO_SLOPE = kernels.table(SLOPE_CHANGE, ())
_NO_DISTURBANCE = kernels.table(SINUSOID, ())


class ControlLaw:
    """A law: :meth:`request` its torques, :meth:`compute` the command (what the controller
    node publishes; the closed loop's phases 4 and 5): with ``expected_delay`` the request on
    the estimate predicted to the time the command acts, then the wheel limit (balance first
    or per wheel, :attr:`ControllerConfig.balance_first`)."""

    config: ControllerConfig
    #: :data:`PREDICTION` record, and the commands issued (commands.COMMAND_QUEUE) that the
    #: prediction integrates; set by :meth:`_set_up_prediction` (None: no prediction).
    _prediction: np.ndarray | None = None
    _issued: np.ndarray | None = None

    def request(
        self, state: Sequence[float], alpha_hat: float, reference: ReferenceSample
    ) -> Request:
        raise NotImplementedError

    def compute(
        self, state: Sequence[float], alpha_hat: float, reference: ReferenceSample
    ) -> Command:
        """The command for estimate ``state`` and ``alpha_hat`` at the sample of
        ``reference.time`` [s]: :meth:`request` (on the predicted estimate when an expected
        delay is set), wheel-limited."""
        predicting = self.config.expected_delay > 0 and self._prediction is not None
        if predicting:
            state = kernels.predict_state(
                self._prediction, self._issued, state_tuple(state), float(alpha_hat),
                float(reference.time), _NO_SLOPE, _NO_DISTURBANCE,
            )  # fmt: skip
        config = self.config
        command = limited_command(
            *self.request(state, alpha_hat, reference), config.torque_limit, config.balance_first
        )
        if predicting:
            self._issue(ns_from_time(reference.time), command)
        return command

    @property
    def prediction(self) -> np.ndarray:
        """The :data:`PREDICTION` record (delay 0 when the law does not predict)."""
        if self._prediction is None:
            raise AttributeError("this law has no prediction record")
        return self._prediction

    @property
    def issued(self) -> np.ndarray:
        """The commands issued that are still in flight (a ``commands.COMMAND_QUEUE``)."""
        if self._issued is None:
            raise AttributeError("this law keeps no issued commands")
        return self._issued

    def _set_up_prediction(self, model: PlantModel) -> None:
        """Build the prediction record over ``model`` and an empty queue of issued commands."""
        config = self.config
        self._prediction = kernels.record(
            PREDICTION,
            frozen=True,
            model=model.constants,
            actuator=np.zeros(1, ACTUATOR),
            alpha_limit=config.bounds.alpha,
            delay_ns=ns_from_time(config.expected_delay),
            step=PREDICTION_STEP,
        )
        self._issued = command_queue()

    def _issue(self, stamp_ns: int, command: Command) -> None:
        """Keep ``command`` for the prediction; a stamp before the newest starts a new run
        (a restarted simulator), so the queue starts over."""
        assert self._issued is not None
        values = (command.c_psi, command.c_delta, command.c_left, command.c_right)
        pushed = kernels.queue_push(self._issued, stamp_ns, *values)
        if not pushed and stamp_ns < newest_stamp(self._issued):
            self._issued = command_queue()
            kernels.queue_push(self._issued, stamp_ns, *values)

    def _load_kernels(self) -> None:
        """Compile (or load from numba's disk cache) the kernels now, not at the first sample."""
        self.compute((0.0,) * 6, 0.0, ReferenceSample.at_rest(0.0))
        if self._issued is not None:
            self._issued = command_queue()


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
            robust=cfg.law == "robust",
            torque_limit=cfg.torque_limit,
            lean_fraction=cfg.lean_fraction,
            lean_max=cfg.lean_max,
            speed_max=cfg.speed_max,
            saturation_margin=cfg.saturation_margin,
            gain_floor=cfg.gain_floor,
            lean_per_torque=lean_per_torque(model),
        )
        self._set_up_prediction(model)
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
        coupled (s, S_delta), robust (s, S_delta, the lean it asks for [rad])."""
        c_psi, c_delta, s0, s1, s2 = kernels.sliding_mode_command(
            self._gains, state_tuple(state), float(alpha_hat), reference.triples()
        )
        return c_psi, c_delta, (s0, s1) if self.config.law == "coupled" else (s0, s1, s2)


def lean_per_torque(model: PlantModel) -> float:
    """|b2| / a2 [rad / N m] of ``model`` upright on flat ground (psi'' = a2 psi + b2 C_psi):
    the lean one N m per wheel holds at rest."""
    from .baseline import linearize_at_upright  # baseline builds on this module

    a, b = linearize_at_upright(model)
    return abs(float(b[4, 0])) / float(a[4, 1])


def state_tuple(state: Sequence[float]) -> tuple[float, ...]:
    """[x, psi, delta, x', psi', delta'] as the six floats the kernels take (SI)."""
    x, psi, delta, x_dot, psi_dot, delta_dot = state
    return float(x), float(psi), float(delta), float(x_dot), float(psi_dot), float(delta_dot)


def limited_command(
    c_psi: float,
    c_delta: float,
    sliding: tuple[float, ...],
    torque_limit: float,
    balance_first: bool = False,
) -> Command:
    """(C_psi, C_delta) onto the wheels within +-torque_limit [N m] each: clamped per wheel
    and merged back, or ``balance_first`` (:func:`twsbr_core.kernels.allocate_torques`)."""
    applied_psi, applied_delta, left, right, saturated = kernels.allocate_torques(
        float(c_psi), float(c_delta), float(torque_limit), bool(balance_first)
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
