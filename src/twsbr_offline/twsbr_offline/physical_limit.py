"""The physical limit: the largest lean at rest that any bounded wheel torque can recover.

For a per-wheel limit U [N m] (so |C_psi| <= U) and a delay d [s] during which the torque is
still zero, from rest at psi(0) = psi0 on flat ground:

1. **Linear bound** (:func:`linear_limit`), on the upright linearization
   (:func:`twsbr_core.baseline.linearize_at_upright`: psi'' = a2 psi + b2 C_psi + ...).
   The unstable mode z = psi' + lambda psi, lambda = sqrt(a2), obeys z' = lambda z + b2 C_psi,
   so it can be brought back with |C_psi| <= U iff |z| < |b2| U / lambda. From rest,
   z(d) = lambda psi0 e^{lambda d} after the torque-free delay:

       psi0_max = |b2| U / a2 * exp(-lambda d).

2. **Nonlinear limit** (:func:`balance_limit`), on eq. (1) itself (derived model). The pitch
   row psi'' = f2(psi, psi') + g21(psi) C_psi does not depend on x or x', so (psi, psi') is a
   planar system with one bounded input. The time-optimal recovery is bang-bang: zero torque
   during d, then full torque towards upright (C_psi = +U for psi0 > 0) until the state meets
   the switching curve of -U into the origin, then -U. That curve ends at the origin and lies
   in psi > 0, psi' < 0, so the +U arc meets it iff it comes back towards psi = 0 at all:
   psi0 is recoverable iff psi returns to 0 under +U before |psi| reaches the fall threshold
   (:data:`twsbr_core.loop.FALL_PITCH`, 1 rad; values are capped there). Bisection on psi0
   (:func:`balance_limit`), RK4 at a fixed step.

The nonlinear limit lies below the linear one (gravity's sin(psi) and g21's cos(psi) both grow
less favourable with the lean); both ignore x, so a law that must also stay near x = 0 can get
close to it, not beyond. :func:`physical_limits` gives the table;
:mod:`twsbr_offline.lean_scan` prints it beside each law's largest balanced lean (README).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from twsbr_core import kernels as kn
from twsbr_core.baseline import linearize_at_upright
from twsbr_core.loop import FALL_PITCH
from twsbr_core.models import PlantModel, make_model
from twsbr_core.params import TABLE_1, RobotParameters

#: RK4 step [s] of the pitch integration.
STEP_S = 1e-4
#: Bisection stops when the bracket is this narrow [rad].
TOLERANCE_RAD = 1e-4
#: Longest recovery simulated [s] (a bang-bang recovery from within the limit takes < 1 s).
HORIZON_S = 10.0


def linear_limit(model: PlantModel, torque_limit: float, delay: float) -> tuple[float, float]:
    """(psi0_max [rad], lambda [1/s]) of the linear bound for ``torque_limit`` [N m] per wheel
    and ``delay`` [s] (module docstring, item 1)."""
    a, b = linearize_at_upright(model)
    a2, b2 = a[4, 1], b[4, 0]
    lam = math.sqrt(a2)
    return abs(b2) * torque_limit / a2 * math.exp(-lam * delay), lam


@kn.jit
def _pitch_acceleration(mc: Any, psi: float, psi_dot: float, c_psi: float) -> float:
    """psi'' of eq. (1) on flat ground with C_psi [N m] and no disturbance [rad/s^2]."""
    _, f2, _, g21, _ = kn.model_terms(mc, psi, psi_dot, 0.0)
    return f2 + g21 * c_psi


@kn.jit
def recovers(
    mc: Any, psi0: float, torque_limit: float, delay: float, step: float, horizon: float
) -> bool:
    """Whether zero torque for ``delay`` [s], then C_psi = +``torque_limit`` [N m], brings
    psi from rest at ``psi0`` > 0 [rad] back to 0 before |psi| reaches the fall threshold.

    ``mc``: the model's constants (:attr:`~twsbr_core.models.PlantModel.constants`); RK4 at
    ``step`` [s], for at most ``horizon`` [s] (then: not recovered).
    """
    psi, w, t = psi0, 0.0, 0.0
    while t < horizon:
        c = 0.0 if t < delay else torque_limit
        k1p, k1w = w, _pitch_acceleration(mc, psi, w, c)
        k2p = w + 0.5 * step * k1w
        k2w = _pitch_acceleration(mc, psi + 0.5 * step * k1p, k2p, c)
        k3p = w + 0.5 * step * k2w
        k3w = _pitch_acceleration(mc, psi + 0.5 * step * k2p, k3p, c)
        k4p = w + step * k3w
        k4w = _pitch_acceleration(mc, psi + step * k3p, k4p, c)
        psi += step / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
        w += step / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
        t += step
        if psi <= 0.0:
            return True
        if psi >= FALL_PITCH:
            return False
    return False


def balance_limit(
    model: PlantModel, torque_limit: float, delay: float, tolerance: float = TOLERANCE_RAD
) -> float:
    """The nonlinear limit [rad] (module docstring, item 2): the largest psi0 in
    [0, FALL_PITCH] that :func:`recovers`, to ``tolerance`` (the bracket's lower end)."""
    mc = model.constants
    if recovers(mc, FALL_PITCH * (1 - 1e-9), torque_limit, delay, STEP_S, HORIZON_S):
        return FALL_PITCH
    low, high = 0.0, FALL_PITCH
    while high - low > tolerance:
        mid = 0.5 * (low + high)
        if recovers(mc, mid, torque_limit, delay, STEP_S, HORIZON_S):
            low = mid
        else:
            high = mid
    return low


@dataclass(frozen=True)
class PhysicalLimit:
    """One row: the largest lean at rest [rad] a bounded torque recovers.

    Attributes:
        mass_factor: M_p and J_p of Table 1 scaled by this (the true robot).
        torque_limit: per-wheel limit U [N m].
        delay: torque-free delay d [s].
        unstable_mode: lambda = sqrt(a2) of the upright linearization [1/s].
        linear: the linear bound [rad].
        nonlinear: the nonlinear limit [rad] (at most the fall threshold, 1 rad).
    """

    mass_factor: float
    torque_limit: float
    delay: float
    unstable_mode: float
    linear: float
    nonlinear: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def physical_limits(
    torque_limits: Sequence[float],
    delays: Sequence[float],
    mass_factors: Sequence[float] = (1.0,),
    robot: RobotParameters = TABLE_1,
    model: str = "physical",
) -> list[PhysicalLimit]:
    """The table: one :class:`PhysicalLimit` per (mass factor, torque limit, delay), in that
    nesting order. ``robot``: the nominal parameters; ``model``: eq. (1) derived or printed."""
    rows = []
    for mass in mass_factors:
        plant = make_model(model, robot.scaled(M_p=mass, J_p=mass))
        for limit in torque_limits:
            for delay in delays:
                linear, lam = linear_limit(plant, limit, delay)
                rows.append(PhysicalLimit(
                    mass, limit, delay, lam, linear, balance_limit(plant, limit, delay)
                ))  # fmt: skip
    return rows
