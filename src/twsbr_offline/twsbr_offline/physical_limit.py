"""The physical limit of the envelope: the largest lean at rest a bounded torque can recover.

1. Linear bound (upright linearization psi'' = a2 psi + b2 C_psi, unstable mode
   lambda = sqrt(a2)): z = psi' + lambda psi obeys z' = lambda z + b2 C_psi, null-controllable
   with |C_psi| <= U iff |z| < |b2| U / lambda. From rest, with zero torque during the delay
   tau, z(tau) = lambda psi0 exp(lambda tau): psi0_max = |b2| U / a2 exp(-lambda tau).
2. Nonlinear balance bound (eq. (1), :func:`twsbr_core.kernels.model_terms` of the physical
   model, flat ground): the pitch row does not depend on x or x', so (psi, psi') is a planar
   system psi'' = f2 + g21 C_psi with a scalar bounded input. From rest at psi0 > 0: zero
   torque for tau, then the full torque towards upright until the switching curve of the
   opposite torque into the origin (time-optimal bang-bang, one switch); that curve lies in
   psi > 0, psi' < 0 and ends at the origin, so psi0 is recoverable iff psi returns to 0
   under the full torque before |psi| reaches :data:`~twsbr_core.kernels.FALL_PITCH` (so the
   bound is at most that). Bisection on psi0 to :data:`TOLERANCE`; RK4 at :data:`STEP`.
"""

from __future__ import annotations

import math

import numpy as np

from twsbr_core import kernels
from twsbr_core.baseline import linearize_at_upright
from twsbr_core.models import make_model
from twsbr_core.params import TABLE_1

#: RK4 step [s] of the pitch integration and the bisection's tolerance [rad].
STEP = 1e-4
TOLERANCE = 1e-4
#: Longest recovery [s] integrated before a lean counts as not recovered.
HORIZON = 10.0


@kernels.jit
def _pitch_acceleration(mc: np.ndarray, psi: float, w: float, c_psi: float) -> float:
    _, f2, _, g21, _ = kernels.model_terms(mc, psi, w, 0.0)
    return f2 + g21 * c_psi


@kernels.jit
def recovers(mc: np.ndarray, psi0: float, limit: float, delay: float, fall: float) -> bool:
    """Whether zero torque for ``delay`` [s], then C_psi = +``limit`` [N m] brings psi from
    ``psi0`` > 0 [rad] at rest back to 0 before it reaches ``fall`` [rad]."""
    psi, w, t, h = psi0, 0.0, 0.0, STEP
    while t < HORIZON:
        c = 0.0 if t < delay else limit
        k1p, k1w = w, _pitch_acceleration(mc, psi, w, c)
        k2p = w + 0.5 * h * k1w
        k2w = _pitch_acceleration(mc, psi + 0.5 * h * k1p, w + 0.5 * h * k1w, c)
        k3p = w + 0.5 * h * k2w
        k3w = _pitch_acceleration(mc, psi + 0.5 * h * k2p, w + 0.5 * h * k2w, c)
        k4p = w + h * k3w
        k4w = _pitch_acceleration(mc, psi + h * k3p, w + h * k3w, c)
        psi += h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
        w += h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
        t += h
        if psi <= 0.0:
            return True
        if psi >= fall:
            return False
    return False


def _constants(mass: float) -> np.ndarray:
    robot = TABLE_1.scaled(M_p=mass, J_p=mass) if mass != 1.0 else TABLE_1
    return np.array(make_model("physical", robot).constants)


def balance_limit(limit: float, delay: float, mass: float = 1.0) -> float:
    """Largest psi0 [rad] at rest that |C_psi| <= ``limit`` [N m] recovers after ``delay`` [s]
    of zero torque, body mass and pitch inertia Table 1's times ``mass`` (nonlinear)."""
    mc, fall = _constants(mass), kernels.FALL_PITCH
    lo, hi = 0.0, fall
    if recovers(mc, hi - 1e-9, limit, delay, fall):
        return fall
    while hi - lo > TOLERANCE:
        mid = 0.5 * (lo + hi)
        if recovers(mc, mid, limit, delay, fall):
            lo = mid
        else:
            hi = mid
    return lo


def linear_limit(limit: float, delay: float, mass: float = 1.0) -> float:
    """|b2| U / a2 exp(-sqrt(a2) delay) [rad] of the upright linearization (see above)."""
    robot = TABLE_1.scaled(M_p=mass, J_p=mass) if mass != 1.0 else TABLE_1
    a, b = linearize_at_upright(make_model("physical", robot))
    a2, b2 = float(a[4, 1]), float(b[4, 0])
    return abs(b2) * limit / a2 * math.exp(-math.sqrt(a2) * delay)
