"""A disturbance-aware observer: (7) extended with the disturbances d(t) as oscillator states.

Beyond the paper. Observer (7) models x2' = F + G u and nothing else, so a disturbance d(t) of
eq. (1) that it does not know reaches its estimates: a pitch disturbance d_psi looks to it like
a slope (|d F / d alpha| is about 24 rad/s^2 per rad on the pitch row), and in scenario 2 its
d_psi = -0.2 cos(2 t) rad/s^2 keeps alpha-hat oscillating by about +-0.01 rad.

When the frequencies of the disturbances are known (:class:`DisturbanceModel`), each sinusoid
becomes two states of the observer, d_j and d_j', with d_j'' = -omega_j^2 d_j, and d_j adds to
x2' of its channel. The augmented state xi = [x1, x2, (d_j, d_j')...] has the linear part

    xi' = A xi + [0; F(x, alpha) + G(x, alpha) u; 0],   y = C xi = x1,
    A = [[0, I, 0], [0, 0, E], [0, 0, Omega]],  Omega = diag([[0, 1], [-omega_j^2, 0]]),

and the observer is (7) on it, unscaled (Y here is Delta^-1 Y of (7)), with the output
injection L in place of theta Delta^-1 S-bar^-1 C^T:

    xi'    = A xi + [0; F + G u; 0] - (L + theta Y P Yc^T K) (xh1 - y)
    Y'     = (A - L C) Y + [0; dF/dalpha + dG/dalpha u; 0],    Y(0) = 0
    P'     = theta (P - P Yc^T Yc P),                           P(0) = p0
    alpha' = -theta P Yc^T K (xh1 - y),                         Yc = C Y

With the same gain L in xi' and in Y', eta = x~ - Y alpha~ obeys eta' = (A - L C) eta (the
argument of (7)), for any K. L places the poles of A - L C, with A linearized at rest upright
(the pendulum's d F / d psi included), at -theta (0.6 ... 1.0), evenly spaced, for the x/psi
block and the delta block separately (:func:`observer_gain`); theta = 10 gives -6 ... -10 1/s.
The slope adapts at the rate theta as in (7). F, G go through the Lipschitz prolongation, and
alpha-hat is projected on Theta, as in (7).

One safeguard is not in (7): in the rows of x2 and of the oscillators the output error is
clipped at +-INNOVATION_BOUND (0.02 m or rad). The shipped scenarios start the observer 0.26
rad, 0.1 m and 0.5 rad off (the paper's xh(0)); the fourth-order chains need gains about four
times those of (7) on x2, so unclipped that error makes psi'-hat overshoot to 2 rad/s within
0.1 s (peaking) and the robot falls from most initial leans. Once the error is below the clip
(about 1e-3 in operation) the observer is the linear design above.

The per-sample code is :func:`twsbr_core.kernels.disturbance_observer_integrate`; this class
designs L, builds the record the kernel reads and keeps the state, with the sampled-data
bookkeeping of :class:`~twsbr_core.observer.SampledObserver` (as observer (7)).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import kernels
from .baseline import linearize_at_upright
from .models import MODEL_CONSTANTS, PlantModel
from .observer import Estimate, ObserverConfig, SampledObserver
from .prolongation import PROLONGATION_BOUNDS

#: Channels of d(t), in state order (the ``disturbance[i].channel`` names of a scenario).
CHANNELS = ("x", "psi", "delta")
#: The slowest and fastest pole of A - L C as fractions of -theta.
POLE_SPAN = (0.6, 1.0)
#: |C x~| [m or rad] beyond which the output error is clipped in the x2 and oscillator rows.
INNOVATION_BOUND = 0.02

#: The disturbance-aware observer's record (:attr:`DisturbanceObserver.gains`): the internal
#: model, the prolongation, theta [1/s], K = k I, the cap on P, the innovation clip [m or
#: rad]; per oscillator j its channel (0 x, 1 psi, 2 delta) and omega_j^2 [rad^2/s^2]; L (gain)
#: and A - L C (sensitivity) of the augmented state, zero beyond the used size.
DISTURBANCE_OBSERVER = kernels.struct(
    ("model", MODEL_CONSTANTS),
    ("bounds", PROLONGATION_BOUNDS),
    ("theta", np.float64),
    ("k", np.float64),
    ("p_max", np.float64),
    ("innovation_bound", np.float64),
    ("n_oscillators", np.int64),
    ("channel", np.int64, (kernels.DOB_OSCILLATORS,)),
    ("omega2", np.float64, (kernels.DOB_OSCILLATORS,)),
    ("gain", np.float64, (kernels.DOB_STATES, 3)),
    ("sensitivity", np.float64, (kernels.DOB_STATES, kernels.DOB_STATES)),
)


@dataclass(frozen=True)
class DisturbanceModel:
    """What the observer knows of d(t): the angular frequencies [rad/s] on each channel.

    Attributes:
        x, psi, delta: frequencies of the sinusoids on x'' [m/s^2], psi'' and delta''
            [rad/s^2] (any amplitude and phase: those are estimated). Empty everywhere: no
            model, observer (7).
    """

    x: tuple[float, ...] = ()
    psi: tuple[float, ...] = ()
    delta: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in CHANNELS:
            values = tuple(float(v) for v in getattr(self, name))
            if not all(math.isfinite(v) and v > 0 for v in values):
                raise ValueError(f"'{name}' frequencies must be finite and > 0, got {values}")
            if len(set(values)) != len(values):
                raise ValueError(f"'{name}' frequencies must be distinct, got {values}")
            object.__setattr__(self, name, values)
        if len(self.oscillators) > kernels.DOB_OSCILLATORS:
            raise ValueError(
                f"at most {kernels.DOB_OSCILLATORS} frequencies in all, got "
                f"{len(self.oscillators)}"
            )

    @property
    def oscillators(self) -> tuple[tuple[int, float], ...]:
        """(channel index, omega [rad/s]) of each modelled sinusoid, channels in state order."""
        return tuple((c, w) for c, name in enumerate(CHANNELS) for w in getattr(self, name))

    @property
    def active(self) -> bool:
        """Whether any frequency is given (else the loop uses observer (7))."""
        return bool(self.oscillators)


# --------------------------------------------------------------------------------------------
# Design.
def augmented_system(
    model: PlantModel, oscillators: Sequence[tuple[int, float]]
) -> tuple[np.ndarray, np.ndarray]:
    """(A, C) of the augmented state [x1, x2, (d_j, d_j')...] linearized at rest upright.

    A holds the chain x1' = x2, the pendulum's d F / d x1 (``linearize_at_upright``), each
    oscillator's d_j adding to x2' of its channel and d_j'' = -omega_j^2 d_j; C = [I3, 0].
    """
    n = 6 + 2 * len(oscillators)
    a_upright, _ = linearize_at_upright(model)
    a = np.zeros((n, n))
    a[:6, :6] = a_upright
    for j, (channel, omega) in enumerate(oscillators):
        i = 6 + 2 * j
        a[3 + channel, i] = 1.0
        a[i, i + 1] = 1.0
        a[i + 1, i] = -omega * omega
    c = np.zeros((3, n))
    c[:, :3] = np.eye(3)
    return a, c


def _blocks(oscillators: Sequence[tuple[int, float]]) -> list[tuple[list[int], list[int]]]:
    """(states, outputs) of the two decoupled blocks of A: x/psi with their oscillators, and
    delta with its own."""
    osc = [(6 + 2 * j, channel) for j, (channel, _) in enumerate(oscillators)]
    xpsi = [0, 1, 3, 4] + [i + s for i, c in osc if c < 2 for s in (0, 1)]
    yaw = [2, 5] + [i + s for i, c in osc if c == 2 for s in (0, 1)]
    return [(xpsi, [0, 1]), (yaw, [2])]


def design_poles(count: int, theta: float) -> np.ndarray:
    """``count`` distinct poles -theta (0.6 ... 1.0), evenly spaced [1/s]."""
    return -theta * np.linspace(POLE_SPAN[0], POLE_SPAN[1], count)


def observer_gain(
    model: PlantModel, oscillators: Sequence[tuple[int, float]], theta: float
) -> np.ndarray:
    """L (n x 3) placing the eigenvalues of A - L C at :func:`design_poles`, block by block.

    Dual pole placement (``scipy.signal.place_poles``) on the x/psi block (2 outputs) and on
    the delta block (1 output); L has no entries between the blocks.

    With two outputs the gain is not unique: the method picks one, and the run is only as
    reproducible as that pick. ``KNV0`` moves by a few 1e-9 (relative) for a perturbation of
    A in the last bit, ``YT`` by up to 60 %, so with YT the closed loop differed between CPUs
    (LAPACK's per-CPU kernels: max |x - x_r| 0.048 against 0.044 m on scenario 2); with
    KNV0 the runs agree to far below the printed digits.
    """
    from scipy.signal import place_poles  # slow to import: only when this observer is built

    a, _ = augmented_system(model, oscillators)
    gain = np.zeros((a.shape[0], 3))
    for states, outputs in _blocks(oscillators):
        sub = a[np.ix_(states, states)]
        c_sub = np.zeros((len(outputs), len(states)))
        for row, out in enumerate(outputs):
            c_sub[row, states.index(out)] = 1.0
        with warnings.catch_warnings():
            # KNV0 stops iterating on the robustness of the eigenvectors; the poles are exact.
            warnings.simplefilter("ignore", UserWarning)
            placed = place_poles(sub.T, c_sub.T, design_poles(len(states), theta),
                                 method="KNV0")  # fmt: skip
        gain[np.ix_(states, outputs)] = placed.gain_matrix.T
    return gain


def observability_rank(
    model: PlantModel,
    oscillators: Sequence[tuple[int, float]],
    *,
    channels: Sequence[int] = (0, 1, 2),
) -> tuple[int, int]:
    """(rank, size) of the observability matrix of the augmented state with alpha as a state.

    Linearized at rest upright on flat ground: alpha' = 0 enters x2' through dF/dalpha. Only
    the coordinates ``channels`` (and the oscillators on them) are kept: (0, 1) is the x/psi
    subsystem, the one alpha enters.
    """
    kept = [o for o in oscillators if o[0] in channels]
    a, c = augmented_system(model, kept)
    df1, df2, *_ = model.alpha_terms(0.0, 0.0, 0.0)
    n = a.shape[0]
    full = np.zeros((n + 1, n + 1))
    full[:n, :n] = a
    full[3, n], full[4, n] = df1, df2
    states = [s for c_ in channels for s in (c_, 3 + c_)]
    states += [6 + 2 * j + s for j in range(len(kept)) for s in (0, 1)] + [n]
    sub = full[np.ix_(states, states)]
    c_full = np.zeros((len(channels), n + 1))
    for row, channel in enumerate(channels):
        c_full[row, channel] = 1.0
    c_sub = c_full[:, states]
    size = len(states)
    blocks = [c_sub]
    for _ in range(size - 1):
        blocks.append(blocks[-1] @ sub)
    return int(np.linalg.matrix_rank(np.vstack(blocks))), size


# --------------------------------------------------------------------------------------------
class DisturbanceObserver(SampledObserver):
    """The disturbance-aware observer as a sampled-data estimator, like observer (7).

    Args:
        model: the internal model.
        config: theta (pole scale and adaptation rate), p0, K = output_gain I3, p_max,
            max_substep, the initial estimate and alpha-hat, start_at_measurement.
        disturbance: the frequencies it models (at least one).
    """

    def __init__(
        self,
        model: PlantModel,
        config: ObserverConfig | None = None,
        disturbance: DisturbanceModel | None = None,
    ) -> None:
        self.model = model
        self.config = config or ObserverConfig()
        self.disturbance = disturbance or DisturbanceModel()
        oscillators = self.disturbance.oscillators
        if not oscillators:
            raise ValueError("the disturbance-aware observer needs at least one frequency")
        theta = self.config.theta
        a, c = augmented_system(model, oscillators)
        gain = observer_gain(model, oscillators, theta)
        n, m = a.shape[0], len(oscillators)
        padded_gain = np.zeros((kernels.DOB_STATES, 3))
        padded_gain[:n] = gain
        sensitivity = np.zeros((kernels.DOB_STATES, kernels.DOB_STATES))
        sensitivity[:n, :n] = a - gain @ c

        def per_oscillator(values: Sequence[float], dtype: type) -> np.ndarray:
            out = np.zeros(kernels.DOB_OSCILLATORS, dtype=dtype)
            out[:m] = values
            return out

        self.matrices = (a, c, gain)
        self._gains = kernels.record(
            DISTURBANCE_OBSERVER,
            frozen=True,
            model=model.constants,
            bounds=self.config.bounds.record,
            theta=theta,
            k=self.config.output_gain,
            p_max=self.config.p_max,
            innovation_bound=INNOVATION_BOUND,
            n_oscillators=m,
            channel=per_oscillator([ch for ch, _ in oscillators], np.int64),
            omega2=per_oscillator([w * w for _, w in oscillators], np.float64),
            gain=padded_gain,
            sensitivity=sensitivity,
        )
        self.reset()
        self._load_kernels()

    @property
    def gains(self) -> np.ndarray:
        """The record ``kernels.disturbance_observer_integrate`` reads (DISTURBANCE_OBSERVER)."""
        return self._gains

    def initial_state(self) -> np.ndarray:
        """z(0): xh(0), d = d' = 0, Y(0) = 0, P(0) = p0, alpha-hat(0) (SI)."""
        cfg = self.config
        return kernels.disturbance_observer_state(cfg.initial_estimate, cfg.p0, cfg.initial_alpha)

    def disturbances(self) -> tuple[float, float, float]:
        """d-hat now: (x'' [m/s^2], psi'' [rad/s^2], delta'' [rad/s^2])."""
        return kernels.disturbance_observer_disturbances(self._gains, self._z)

    def _reset_state(self) -> None:
        self._z = self.initial_state()

    def _state_vector(self) -> np.ndarray:
        return self._z

    def estimate(self) -> Estimate:
        state, alpha, gain = kernels.disturbance_observer_estimate(self._z)
        time = self.time
        return Estimate(math.nan if time is None else time, state, alpha, gain)

    def _integrate(self, interval, steps, y_prev, y, control):  # noqa: ANN001, ANN202
        kernels.disturbance_observer_integrate(
            self._gains, self._z, interval, steps, y_prev, y, control
        )
