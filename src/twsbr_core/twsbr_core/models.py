"""Plant models of the robot on a slope: eq. (1) as printed, and a Lagrange derivation.

Convention (both models, REP 103 body frame: x forward, y left, z up)
---------------------------------------------------------------------
State ``x = [x, psi, delta, x_dot, psi_dot, delta_dot]`` (the paper's x1, x2):

- ``x`` [m]: travel of the wheel axle along the slope, forward positive.
- ``psi`` [rad]: body pitch measured from the *gravity vertical*, positive when the body leans
  forward (a positive rotation about the body y axis, which points left).
- ``delta`` [rad]: yaw (heading), counter-clockwise seen from above positive (about +z).
- ``alpha`` [rad]: terrain inclination, positive when driving forward goes uphill.

Inputs ``u = [C_psi, C_delta]`` [N m]. The factor 2 in g11 and the 2D in g32 say what they are:
``C_psi = (C_L + C_R) / 2`` is the mean wheel torque and ``C_delta = (C_R - C_L) / 2`` half the
difference (see :func:`split_torques`). A positive wheel torque drives the wheel forward and
pitches the body backward (reaction on the body).

Eq. (1) reads ``x1' = x2, x2' = F(x, alpha) + G(x, alpha) u + d(t)`` with
``F = [f1, f2, 0]``, ``G = [[g11, 0], [g21, 0], [0, g32]]``.

Derivation of the ``physical`` model (Lagrange, no slip, body as a rigid pendulum of mass M_p at
distance L above the axle, wheels of mass M_r and inertia J_r; yaw decoupled as in the paper)::

    T = 1/2 (2 M_r + 2 J_r / R^2 + M_p) x'^2 + M_p L cos(psi + alpha) x' psi'
        + 1/2 (M_p L^2 + J_p) psi'^2 + 1/2 J_yaw delta'^2
    V = (M_p + 2 M_r) g x sin(alpha) + M_p g L cos(psi)
    Q_x = (C_L + C_R) / R,  Q_psi = -(C_L + C_R),  Q_delta = D (C_R - C_L) / (2 R)

with ``J_yaw = J_delta + (M_r + J_r / R^2) D^2 / 2``. Solving the 2x2 mass matrix gives f1, g11
and B-bar exactly as printed in the paper; f2 differs in the sign of its slope term and g21 is
``-R`` times the printed one (the printed g21 has the wrong sign and an extra 1/R).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from . import kernels
from .params import TABLE_1, RobotParameters

#: Names of the three generalized coordinates, in state order.
COORDINATES = ("x", "psi", "delta")

Terms = tuple[float, float, float, float, float]
"""(f1, f2, g11, g21, g32): the nonzero entries of F and G at one point."""

#: The constants of eq. (1) the kernels read (:attr:`PlantModel.constants`), SI units.
MODEL_CONSTANTS = kernels.struct(
    ("kc2", np.float64),  # M_p^2 L^2 R^2, coefficient of cos^2 in B-bar [kg^2 m^4]
    ("m_w", np.float64),  # R^2 x translational mass [kg m^2]
    ("i_b", np.float64),  # body pitch inertia about the axle M_p L^2 + J_p [kg m^2]
    ("a1", np.float64),  # f1 numerator: a1 sin(psi) cos(psi + alpha) + a2 sin(alpha) - a3 ...
    ("a2", np.float64),
    ("a3", np.float64),
    ("b2", np.float64),  # f2 numerator: ... - b2 sin(psi) + sigma b3 sin(alpha) cos(psi + alpha)
    ("b3", np.float64),
    ("sigma", np.float64),  # sign of f2's slope term (+1 paper, -1 derived)
    ("g11_0", np.float64),  # g11 = -2 (g11_0 + g11_c cos(psi + alpha)) / B-bar
    ("g11_c", np.float64),
    ("g21_c", np.float64),  # g21 = g21_scale (g21_c cos(psi + alpha) + m_w) / B-bar
    ("g21_scale", np.float64),  # 2 (derived) or -2/R (paper)
    ("g32", np.float64),  # g32 [rad/(s^2 N m)]
    ("eq_ratio", np.float64),  # (M_p + 2 M_r) R / (M_p L): sin(psi_eq) / sin(alpha), derived
    ("closed_form", np.bool_),  # the static equilibrium has the derived model's closed form
    ("M_r", np.float64),  # Table 1 values used by eq. (18)
    ("R", np.float64),
    ("M_p", np.float64),
    ("L", np.float64),
)


class PlantModel:
    """F, G of eq. (1) and their analytic derivatives with respect to alpha.

    Subclasses choose the sign of f2's slope term and the scale of g21; everything else is
    shared, so the two models differ exactly where the paper's eq. (1) is wrong.
    """

    name = "abstract"
    #: +1 for the paper's f2 slope term, -1 for the derived one.
    _f2_slope_sign = 0.0
    #: True when the static equilibrium has the derived model's closed form.
    _closed_form_equilibrium = False

    def __init__(self, params: RobotParameters = TABLE_1) -> None:
        self.params = params
        p = params
        self._I_b = p.M_p * p.L**2 + p.J_p  # body pitch inertia about the axle [kg m^2]
        self._m_w = 2 * p.M_r * p.R**2 + p.M_p * p.R**2 + 2 * p.J_r  # R^2 x translational mass
        self._M_t = p.M_p + 2 * p.M_r  # total mass [kg]
        self._k_c2 = p.M_p**2 * p.L**2 * p.R**2  # coefficient of cos^2 in B-bar
        self._a1 = self._k_c2 * p.g
        self._a2 = self._I_b * self._M_t * p.g * p.R**2
        self._a3 = self._I_b * p.M_p * p.L * p.R**2
        self._b2 = self._m_w * p.M_p * p.g * p.L
        self._b3 = p.M_p * self._M_t * p.L * p.R**2 * p.g
        self._g11_0 = self._I_b * p.R
        self._g11_c = p.M_p * p.L * p.R**2
        self._g21_c = p.M_p * p.L * p.R
        self._g21_scale = self._g21_scale_factor()
        self.g32 = 2 * p.D / ((p.M_r * p.R + p.J_r / p.R) * p.D**2 + 2 * p.J_delta * p.R)
        self.yaw_inertia = p.J_delta + (p.M_r + p.J_r / p.R**2) * p.D**2 / 2  # [kg m^2]
        self._constants = self._build_constants()

    def _g21_scale_factor(self) -> float:
        raise NotImplementedError

    # ----------------------------------------------------------------------------------------
    # eq. (1)
    @property
    def constants(self) -> np.ndarray:
        """This model's constants as the record the kernels take (:data:`MODEL_CONSTANTS`).

        Read-only; built once. Everything numeric per sample goes through it, so the classes,
        the offline loop and a batch of robots evaluate eq. (1) with the same code.
        """
        return self._constants

    def _build_constants(self) -> np.ndarray:
        p = self.params
        return kernels.record(
            MODEL_CONSTANTS,
            frozen=True,
            kc2=self._k_c2,
            m_w=self._m_w,
            i_b=self._I_b,
            a1=self._a1,
            a2=self._a2,
            a3=self._a3,
            b2=self._b2,
            b3=self._b3,
            sigma=self._f2_slope_sign,
            g11_0=self._g11_0,
            g11_c=self._g11_c,
            g21_c=self._g21_c,
            g21_scale=self._g21_scale,
            g32=self.g32,
            eq_ratio=(p.M_p + 2 * p.M_r) * p.R / (p.M_p * p.L),
            closed_form=self._closed_form_equilibrium,
            M_r=p.M_r,
            R=p.R,
            M_p=p.M_p,
            L=p.L,
        )

    def B_bar(self, psi: float, alpha: float) -> float:
        """B-bar of eq. (1) [kg^2 m^4]; always negative (it is -R^2 det M)."""
        c = math.cos(psi + alpha)
        return self._k_c2 * c * c - self._m_w * self._I_b

    def terms(self, psi: float, psi_dot: float, alpha: float) -> Terms:
        """(f1, f2, g11, g21, g32) of eq. (1) at pitch psi [rad], rate psi_dot [rad/s], slope alpha.

        Units: f1 [m/s^2], f2 [rad/s^2], g11 [m/(s^2 N m)], g21 and g32 [rad/(s^2 N m)].
        """
        return kernels.model_terms(self._constants, float(psi), float(psi_dot), float(alpha))

    def alpha_terms(self, psi: float, psi_dot: float, alpha: float) -> tuple[float, ...]:
        """Analytic d/dalpha of (f1, f2, g11, g21) (g32 does not depend on alpha)."""
        return self.terms_and_alpha_terms(psi, psi_dot, alpha)[5:]

    def terms_and_alpha_terms(self, psi: float, psi_dot: float, alpha: float) -> tuple[float, ...]:
        """(f1, f2, g11, g21, g32, df1, df2, dg11, dg21): :meth:`terms` and their d/dalpha.

        One evaluation of the shared trigonometry (the observer's hot loop). Each entry is
        N / B-bar, so d/dalpha = (N' - N B-bar' / B-bar) / B-bar.
        """
        return kernels.model_terms_and_alpha_terms(
            self._constants, float(psi), float(psi_dot), float(alpha)
        )

    # ----------------------------------------------------------------------------------------
    # Matrix views, for readability next to the paper and for tests.
    def F(self, state: Sequence[float], alpha: float) -> np.ndarray:
        """F(x, alpha) of eq. (1), shape (3,)."""
        f1, f2, *_ = self.terms(state[1], state[4], alpha)
        return np.array([f1, f2, 0.0])

    def G(self, state: Sequence[float], alpha: float) -> np.ndarray:
        """G(x, alpha) of eq. (1), shape (3, 2)."""
        _, _, g11, g21, g32 = self.terms(state[1], state[4], alpha)
        return np.array([[g11, 0.0], [g21, 0.0], [0.0, g32]])

    def dF_dalpha(self, state: Sequence[float], alpha: float) -> np.ndarray:
        df1, df2, _, _ = self.alpha_terms(state[1], state[4], alpha)
        return np.array([df1, df2, 0.0])

    def dG_dalpha(self, state: Sequence[float], alpha: float) -> np.ndarray:
        _, _, dg11, dg21 = self.alpha_terms(state[1], state[4], alpha)
        return np.array([[dg11, 0.0], [dg21, 0.0], [0.0, 0.0]])

    def accelerations(
        self,
        state: Sequence[float],
        alpha: float,
        c_psi: float,
        c_delta: float,
        disturbance: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> tuple[float, float, float]:
        """x2' = F + G u + d of eq. (1): (x'' [m/s^2], psi'' [rad/s^2], delta'' [rad/s^2])."""
        f1, f2, g11, g21, g32 = self.terms(state[1], state[4], alpha)
        return (
            f1 + g11 * c_psi + disturbance[0],
            f2 + g21 * c_psi + disturbance[1],
            g32 * c_delta + disturbance[2],
        )

    # ----------------------------------------------------------------------------------------
    def energy(self, state: Sequence[float], alpha: float) -> float:
        """Mechanical energy T + V [J] of the physical robot (see module docstring), V(x=0)=0.

        The same function is used for both models: it is the robot's energy, so a model that
        does not conserve it with zero input is not the robot's model.
        """
        p = self.params
        _x, psi, _delta, v, w, r = state
        m11 = 2 * p.M_r + 2 * p.J_r / p.R**2 + p.M_p
        m12 = p.M_p * p.L * math.cos(psi + alpha)
        kinetic = 0.5 * m11 * v * v + m12 * v * w + 0.5 * self._I_b * w * w
        kinetic += 0.5 * self.yaw_inertia * r * r
        potential = self._M_t * p.g * state[0] * math.sin(alpha) + p.M_p * p.g * p.L * math.cos(psi)
        return kinetic + potential

    def wheel_power(self, state: Sequence[float], c_psi: float, c_delta: float) -> float:
        """Mechanical power [W] the motors put in: sum of torque times wheel-vs-body rate."""
        p = self.params
        _x, _psi, _delta, v, w, r = state
        # Wheel angle relative to the body: x/R - psi for the mean, +-D delta/(2R) for yaw.
        return 2.0 * c_psi * (v / p.R - w) + 2.0 * c_delta * (p.D * r / (2 * p.R))

    def static_residual(self, psi: float, alpha: float) -> float:
        """f1 g21 - f2 g11 at rest: zero where one C_psi holds both rows of eq. (1) at rest."""
        return kernels.static_residual(self._constants, float(psi), float(alpha))

    def equilibrium_pitch(self, alpha: float) -> float:
        """Exact static equilibrium pitch psi_eq [rad] of this model on slope alpha [rad].

        At rest (x'' = psi'' = 0, psi' = 0) one torque must cancel both rows of eq. (1): the
        derived model has a closed form, the paper's a root of :meth:`static_residual`.

        Raises:
            ValueError: if no equilibrium lies within 0.5 rad of the derived model's.
        """
        psi = kernels.equilibrium_pitch(self._constants, float(alpha))
        if math.isnan(psi):
            raise ValueError(f"no static equilibrium of the {self.name} model at alpha = {alpha}")
        return psi

    def equilibrium_torque(self, psi: float, alpha: float) -> float:
        """C_psi [N m] that holds the robot at rest at pitch psi on slope alpha (row 1)."""
        f1, _f2, g11, _g21, _ = self.terms(psi, 0.0, alpha)
        return -f1 / g11


class PhysicalModel(PlantModel):
    """Eq. (1) re-derived by Lagrange (module docstring): energy-consistent, the default."""

    name = "physical"
    _f2_slope_sign = -1.0
    _closed_form_equilibrium = True

    def _g21_scale_factor(self) -> float:
        return 2.0


class PaperModel(PlantModel):
    """Eq. (1) exactly as printed (f2 slope sign and g21 as in the paper). Not energy-consistent."""

    name = "paper"
    _f2_slope_sign = 1.0
    _closed_form_equilibrium = False

    def _g21_scale_factor(self) -> float:
        return -2.0 / self.params.R


def physical_equilibrium_pitch(params: RobotParameters, alpha: float) -> float:
    """Closed-form static equilibrium of the derived model [rad].

    Moments about the axle: M_p g L sin(psi) = wheel torque = (M_p + 2 M_r) g R sin(alpha).
    """
    return kernels.derived_equilibrium_pitch(PhysicalModel(params).constants, float(alpha))


def paper_equilibrium_pitch(params: RobotParameters, alpha: float) -> float:
    """psi_eq of eq. (18) [rad], as printed (after [31])."""
    return kernels.paper_equilibrium_pitch(PhysicalModel(params).constants, float(alpha))


MODELS: dict[str, type[PlantModel]] = {"physical": PhysicalModel, "paper": PaperModel}


def make_model(name: str, params: RobotParameters = TABLE_1) -> PlantModel:
    """Model by name: 'physical' (default, derived) or 'paper' (eq. (1) as printed)."""
    try:
        return MODELS[name](params)
    except KeyError:
        raise ValueError(f"unknown plant model {name!r}; choose one of {sorted(MODELS)}") from None


# --------------------------------------------------------------------------------------------
# Torque split between (C_psi, C_delta) and the wheels (C_L, C_R).
def split_torques(c_psi: float, c_delta: float) -> tuple[float, float]:
    """(C_L, C_R) [N m] from (C_psi, C_delta): C_L = C_psi - C_delta, C_R = C_psi + C_delta."""
    return c_psi - c_delta, c_psi + c_delta


def merge_torques(c_left: float, c_right: float) -> tuple[float, float]:
    """(C_psi, C_delta) [N m] from wheel torques; the exact inverse of :func:`split_torques`."""
    return 0.5 * (c_left + c_right), 0.5 * (c_right - c_left)
