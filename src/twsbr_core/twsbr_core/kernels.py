"""The numerical hot path, written once: eq. (1), the prolongation, observer (7), laws, RK4.

Every algorithm that runs per sample is a function here, on floats and float64 arrays, and
everything else calls it: the classes the ROS nodes use (:class:`~twsbr_core.models.PlantModel`,
:class:`~twsbr_core.observer.AdaptiveObserver`, ...) and the offline/batch loop of
:mod:`twsbr_offline.batch`, which runs the same functions for one robot or for thousands. So the
graph, a single offline run and a Monte Carlo batch compute the same numbers.

With numba installed the functions are compiled (nopython, IEEE semantics: no fastmath, so
results do not depend on inlining) and cached on disk; without it, or with
``NUMBA_DISABLE_JIT=1``, the very same code runs as plain Python (slower, identical logic).

Array layouts (constants below) are documented where each array is built: the model constants
in :meth:`twsbr_core.models.PlantModel.constants`, the prolongation bounds in
:meth:`twsbr_core.prolongation.ProlongationBounds.as_array`, the rest in :mod:`twsbr_offline.batch`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

try:  # numba is optional: the kernels are valid Python either way.
    from numba import njit, prange

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    HAVE_NUMBA = False
    prange = range

    def njit(*args: Any, **kwargs: Any) -> Any:
        """Identity decorator standing in for numba.njit."""
        if args and callable(args[0]):
            return args[0]
        return lambda function: function


def jit(function: Callable) -> Callable:
    """Compile ``function`` (nopython, cached); the project's one numba configuration."""
    return njit(cache=True)(function)


# --------------------------------------------------------------------------------------------
# Model constants, one float64 vector per (model, parameters): see PlantModel.constants.
MC_KC2 = 0  # M_p^2 L^2 R^2, coefficient of cos^2 in B-bar [kg^2 m^4]
MC_MW = 1  # R^2 x translational mass [kg m^2]
MC_IB = 2  # body pitch inertia about the axle M_p L^2 + J_p [kg m^2]
MC_A1 = 3  # f1 numerator coefficients
MC_A2 = 4
MC_A3 = 5
MC_B2 = 6  # f2 numerator coefficients
MC_B3 = 7
MC_SIGMA = 8  # sign of f2's slope term (+1 paper, -1 derived)
MC_G11_0 = 9
MC_G11_C = 10
MC_G21_C = 11
MC_G21_SCALE = 12  # 2 (derived) or -2/R (paper)
MC_G32 = 13  # g32 [rad/(s^2 N m)]
MC_EQ_RATIO = 14  # (M_p + 2 M_r) R / (M_p L): sin(psi_eq) / sin(alpha) of the derived model
MC_PHYSICAL = 15  # 1.0 for the derived model (closed-form equilibrium), 0.0 for the paper's
MC_M_R = 16  # Table 1 values used by eq. (18)
MC_R = 17
MC_M_P = 18
MC_L = 19
N_MODEL_CONSTANTS = 20

# Prolongation bounds vector: see ProlongationBounds.as_array.
PB_PSI, PB_PSI_DOT, PB_ALPHA, PB_MARGIN = 0, 1, 2, 3

# Control laws, as integer codes.
LAW_COUPLED, LAW_PAPER, LAW_LQR = 0, 1, 2


# --------------------------------------------------------------------------------------------
# Eq. (1).
@jit
def model_terms(
    mc: np.ndarray, psi: float, psi_dot: float, alpha: float
) -> tuple[float, float, float, float, float]:
    """(f1, f2, g11, g21, g32) of eq. (1); see PlantModel.terms for units."""
    c = math.cos(psi + alpha)
    s = math.sin(psi + alpha)
    sp = math.sin(psi)
    sa = math.sin(alpha)
    kc2 = mc[MC_KC2]
    inv_b = 1.0 / (kc2 * c * c - mc[MC_MW] * mc[MC_IB])
    w2 = psi_dot * psi_dot
    f1 = (mc[MC_A1] * sp * c + mc[MC_A2] * sa - mc[MC_A3] * w2 * s) * inv_b
    f2 = (kc2 * w2 * s * c - mc[MC_B2] * sp + mc[MC_SIGMA] * mc[MC_B3] * sa * c) * inv_b
    g11 = -2.0 * (mc[MC_G11_0] + mc[MC_G11_C] * c) * inv_b
    g21 = mc[MC_G21_SCALE] * (mc[MC_G21_C] * c + mc[MC_MW]) * inv_b
    return f1, f2, g11, g21, mc[MC_G32]


@jit
def model_terms_and_alpha_terms(
    mc: np.ndarray, psi: float, psi_dot: float, alpha: float
) -> tuple[float, ...]:
    """(f1, f2, g11, g21, g32, df1, df2, dg11, dg21): eq. (1) and analytic d/dalpha.

    Each entry is N / B-bar, so d/dalpha = (N' - N B-bar' / B-bar) / B-bar.
    """
    c = math.cos(psi + alpha)
    s = math.sin(psi + alpha)
    sp = math.sin(psi)
    sa = math.sin(alpha)
    ca = math.cos(alpha)
    kc2 = mc[MC_KC2]
    a1, a2, a3 = mc[MC_A1], mc[MC_A2], mc[MC_A3]
    b2, b3, sigma = mc[MC_B2], mc[MC_B3], mc[MC_SIGMA]
    inv_b = 1.0 / (kc2 * c * c - mc[MC_MW] * mc[MC_IB])
    rel_db = -2.0 * kc2 * c * s * inv_b  # B-bar' / B-bar
    w2 = psi_dot * psi_dot
    n1 = a1 * sp * c + a2 * sa - a3 * w2 * s
    dn1 = -a1 * sp * s + a2 * ca - a3 * w2 * c
    n2 = kc2 * w2 * s * c - b2 * sp + sigma * b3 * sa * c
    dn2 = kc2 * w2 * (c * c - s * s) + sigma * b3 * (ca * c - sa * s)
    n11 = -2.0 * (mc[MC_G11_0] + mc[MC_G11_C] * c)
    dn11 = 2.0 * mc[MC_G11_C] * s
    scale = mc[MC_G21_SCALE]
    n21 = scale * (mc[MC_G21_C] * c + mc[MC_MW])
    dn21 = -scale * mc[MC_G21_C] * s
    return (
        n1 * inv_b,
        n2 * inv_b,
        n11 * inv_b,
        n21 * inv_b,
        mc[MC_G32],
        (dn1 - n1 * rel_db) * inv_b,
        (dn2 - n2 * rel_db) * inv_b,
        (dn11 - n11 * rel_db) * inv_b,
        (dn21 - n21 * rel_db) * inv_b,
    )


@jit
def static_residual(mc: np.ndarray, psi: float, alpha: float) -> float:
    """f1 g21 - f2 g11 at rest: zero where one C_psi holds both rows of eq. (1)."""
    f1, f2, g11, g21, _ = model_terms(mc, psi, 0.0, alpha)
    return f1 * g21 - f2 * g11


@jit
def derived_equilibrium_pitch(mc: np.ndarray, alpha: float) -> float:
    """Closed form of the derived model: M_p g L sin(psi) = (M_p + 2 M_r) g R sin(alpha)."""
    ratio = mc[MC_EQ_RATIO] * math.sin(alpha)
    return math.asin(max(-1.0, min(1.0, ratio)))


@jit
def equilibrium_pitch(mc: np.ndarray, alpha: float) -> float:
    """Exact static equilibrium pitch [rad] on slope ``alpha`` [rad]; NaN if not bracketed.

    The derived model has a closed form; the paper's is found by bisection of
    :func:`static_residual` on +-0.5 rad around the derived one, to 1e-14 rad.
    """
    guess = derived_equilibrium_pitch(mc, alpha)
    if mc[MC_PHYSICAL] > 0.5:
        return guess
    lo, hi = guess - 0.5, guess + 0.5
    f_lo = static_residual(mc, lo, alpha)
    f_hi = static_residual(mc, hi, alpha)
    if f_lo == 0.0:
        return lo
    if f_hi == 0.0:
        return hi
    if (f_lo < 0.0) == (f_hi < 0.0):
        return math.nan
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if hi - lo <= 1e-14:
            return mid
        f_mid = static_residual(mc, mid, alpha)
        if f_mid == 0.0:
            return mid
        if (f_mid < 0.0) == (f_lo < 0.0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@jit
def paper_equilibrium_pitch(mc: np.ndarray, alpha: float) -> float:
    """psi_eq of eq. (18) [rad], as printed (after [31])."""
    r = mc[MC_R]
    sa = math.sin(alpha)
    first = math.acos(-mc[MC_M_R] * r * sa / mc[MC_M_P])
    return first - math.acos(r * sa / math.sqrt(r * r * sa * sa + mc[MC_L] * mc[MC_L]))


# --------------------------------------------------------------------------------------------
# Section 3: Lipschitz prolongation.
@jit
def smooth_saturation(value: float, bound: float, margin: float) -> tuple[float, float]:
    """(sigma(value), d sigma / d value): identity inside bound - margin, tanh knee beyond (C^2)."""
    knee = bound - margin
    magnitude = abs(value)
    if magnitude <= knee:
        return value, 1.0
    t = math.tanh((magnitude - knee) / margin)
    return math.copysign(knee + margin * t, value), 1.0 - t * t


@jit
def saturate(
    bounds: np.ndarray, psi: float, psi_dot: float, alpha: float
) -> tuple[float, float, float, float]:
    """(sigma(psi), sigma(psi_dot), sigma_rho(alpha), d sigma_rho / d alpha)."""
    margin = bounds[PB_MARGIN]
    knee = 1.0 - margin
    b_psi, b_w, b_alpha = bounds[PB_PSI], bounds[PB_PSI_DOT], bounds[PB_ALPHA]
    if abs(psi) <= knee * b_psi and abs(psi_dot) <= knee * b_w and abs(alpha) <= knee * b_alpha:
        return psi, psi_dot, alpha, 1.0  # inside X x Theta: the identity
    psi_s, _ = smooth_saturation(psi, b_psi, margin * b_psi)
    psi_dot_s, _ = smooth_saturation(psi_dot, b_w, margin * b_w)
    alpha_s, d_alpha = smooth_saturation(alpha, b_alpha, margin * b_alpha)
    return psi_s, psi_dot_s, alpha_s, d_alpha


# --------------------------------------------------------------------------------------------
# Time-varying inputs of the plant: alpha(t) and d(t).
@jit
def slope_at(initial: float, changes: np.ndarray, time: float) -> float:
    """alpha(time) [rad]; ``changes`` rows are (time [s], value [rad], duration [s]), sorted."""
    value = initial
    for i in range(changes.shape[0]):
        start, target, duration = changes[i, 0], changes[i, 1], changes[i, 2]
        if time < start:
            break
        if duration > 0 and time < start + duration:
            return value + (target - value) * (time - start) / duration
        value = target
    return value


@jit
def slope_is_constant(changes: np.ndarray, start: float, stop: float) -> bool:
    """True if no change of ``changes`` moves alpha on [start, stop] [s]."""
    for i in range(changes.shape[0]):
        time, duration = changes[i, 0], changes[i, 2]
        if duration == 0.0:
            if start < time <= stop:
                return False
        elif time < stop and time + duration > start:
            return False
    return True


@jit
def disturbance_at(terms: np.ndarray, time: float) -> tuple[float, float, float]:
    """d(t) of eq. (1); ``terms`` rows are (channel, amplitude, frequency [rad/s], phase [rad])."""
    d0 = 0.0
    d1 = 0.0
    d2 = 0.0
    for i in range(terms.shape[0]):
        value = terms[i, 1] * math.sin(terms[i, 2] * time + terms[i, 3])
        channel = int(terms[i, 0])
        if channel == 0:
            d0 += value
        elif channel == 1:
            d1 += value
        else:
            d2 += value
    return d0, d1, d2


# --------------------------------------------------------------------------------------------
# The plant: eq. (1) + d(t), RK4 at a fixed step under held wheel torques.
@jit
def _accelerations(
    mc: np.ndarray,
    psi: float,
    psi_dot: float,
    alpha: float,
    c_psi: float,
    c_delta: float,
    d0: float,
    d1: float,
    d2: float,
) -> tuple[float, float, float]:
    f1, f2, g11, g21, g32 = model_terms(mc, psi, psi_dot, alpha)
    return f1 + g11 * c_psi + d0, f2 + g21 * c_psi + d1, g32 * c_delta + d2


@jit
def plant_advance(
    mc: np.ndarray,
    state: np.ndarray,
    t0: float,
    duration: float,
    c_left: float,
    c_right: float,
    max_step: float,
    slope_initial: float,
    slope_changes: np.ndarray,
    disturbance: np.ndarray,
) -> None:
    """Integrate eq. (1) in place over ``duration`` [s] from ``t0`` with (C_L, C_R) held.

    RK4 with ``ceil(duration / max_step)`` equal steps, written out on the six scalars
    (x1' = x2 makes half of each stage trivial).
    """
    if duration <= 0:
        return
    c_psi = 0.5 * (c_left + c_right)  # merge_torques
    c_delta = 0.5 * (c_right - c_left)
    steps = max(1, math.ceil(duration / max_step - 1e-9))
    h = duration / steps
    constant = slope_is_constant(slope_changes, t0, t0 + duration)
    a_end = slope_at(slope_initial, slope_changes, t0)
    d_end0, d_end1, d_end2 = disturbance_at(disturbance, t0)
    x, p, q, v, w, r = state[0], state[1], state[2], state[3], state[4], state[5]
    hh = 0.5 * h
    h6 = h / 6.0
    for i in range(steps):
        t = t0 + i * h
        a0 = a_end
        d00, d01, d02 = d_end0, d_end1, d_end2
        t_mid = t + hh
        t_end = t + h
        if constant:
            a_mid = a_end
        else:
            a_mid = slope_at(slope_initial, slope_changes, t_mid)
            a_end = slope_at(slope_initial, slope_changes, t_end)
        dm0, dm1, dm2 = disturbance_at(disturbance, t_mid)
        d_end0, d_end1, d_end2 = disturbance_at(disturbance, t_end)
        ax1, ap1, aq1 = _accelerations(mc, p, w, a0, c_psi, c_delta, d00, d01, d02)
        v2, w2, r2 = v + hh * ax1, w + hh * ap1, r + hh * aq1
        ax2, ap2, aq2 = _accelerations(mc, p + hh * w, w2, a_mid, c_psi, c_delta, dm0, dm1, dm2)
        v3, w3, r3 = v + hh * ax2, w + hh * ap2, r + hh * aq2
        ax3, ap3, aq3 = _accelerations(mc, p + hh * w2, w3, a_mid, c_psi, c_delta, dm0, dm1, dm2)
        v4, w4, r4 = v + h * ax3, w + h * ap3, r + h * aq3
        ax4, ap4, aq4 = _accelerations(
            mc, p + h * w3, w4, a_end, c_psi, c_delta, d_end0, d_end1, d_end2
        )
        x += h6 * (v + 2.0 * (v2 + v3) + v4)
        p += h6 * (w + 2.0 * (w2 + w3) + w4)
        q += h6 * (r + 2.0 * (r2 + r3) + r4)
        v += h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4)
        w += h6 * (ap1 + 2.0 * (ap2 + ap3) + ap4)
        r += h6 * (aq1 + 2.0 * (aq2 + aq3) + aq4)
    state[0] = x
    state[1] = p
    state[2] = q
    state[3] = v
    state[4] = w
    state[5] = r


# --------------------------------------------------------------------------------------------
# Observer (7): z = [xh (6), Y (6), P, rho-hat]; gains vector og = [theta, k, l1, l2, p_max].
OG_THETA, OG_K, OG_L1, OG_L2, OG_P_MAX = 0, 1, 2, 3, 4


@jit
def measurement_rates(
    interval: float, yp0: float, yp1: float, yp2: float, y0: float, y1: float, y2: float
) -> tuple[float, float, float]:
    """dy/dt of y linear between two samples ``interval`` [s] apart (first-order hold)."""
    return (y0 - yp0) / interval, (y1 - yp1) / interval, (y2 - yp2) / interval


@jit
def observer_rhs(
    mc: np.ndarray,
    og: np.ndarray,
    bounds: np.ndarray,
    z: np.ndarray,
    tau: float,
    y0: float,
    y1: float,
    y2: float,
    dy0: float,
    dy1: float,
    dy2: float,
    u0: float,
    u1: float,
    out: np.ndarray,
) -> None:
    """Right-hand side of (7) written out for S^-1 C^T = [l1 I; l2 I], K = k I, into ``out``."""
    theta, k, l1, l2 = og[OG_THETA], og[OG_K], og[OG_L1], og[OG_L2]
    psi_s, w_s, rho_s, d_rho = saturate(bounds, z[1], z[4], z[13])
    f1, f2, g11, g21, g32, df1, df2, dg11, dg21 = model_terms_and_alpha_terms(mc, psi_s, w_s, rho_s)
    # Output error C x~ = xh1 - y(t), y linear between the two samples; times K.
    e0 = k * (z[0] - (y0 + dy0 * tau))
    e1 = k * (z[1] - (y1 + dy1 * tau))
    e2 = k * (z[2] - (y2 + dy2 * tau))
    ya0, ya1, ya2, yb0, yb1, yb2, p = z[6], z[7], z[8], z[9], z[10], z[11], z[12]
    pq = p * (ya0 * e0 + ya1 * e1 + ya2 * e2)  # P Y^T C^T K C x~
    theta2 = theta * theta
    out[0] = z[3] - theta * (l1 * e0 + ya0 * pq)
    out[1] = z[4] - theta * (l1 * e1 + ya1 * pq)
    out[2] = z[5] - theta * (l1 * e2 + ya2 * pq)
    out[3] = f1 + g11 * u0 - theta2 * (l2 * e0 + yb0 * pq)
    out[4] = f2 + g21 * u0 - theta2 * (l2 * e1 + yb1 * pq)
    out[5] = g32 * u1 - theta2 * (l2 * e2 + yb2 * pq)
    out[6] = theta * (yb0 - l1 * ya0)
    out[7] = theta * (yb1 - l1 * ya1)
    out[8] = theta * (yb2 - l1 * ya2)
    out[9] = -theta * l2 * ya0 + (df1 + dg11 * u0) * d_rho / theta
    out[10] = -theta * l2 * ya1 + (df2 + dg21 * u0) * d_rho / theta
    out[11] = -theta * l2 * ya2
    out[12] = theta * p * (1.0 - p * (ya0 * ya0 + ya1 * ya1 + ya2 * ya2))
    out[13] = -theta * pq


@jit
def adaptive_observer_integrate(
    mc: np.ndarray,
    og: np.ndarray,
    bounds: np.ndarray,
    z: np.ndarray,
    interval: float,
    steps: int,
    yp0: float,
    yp1: float,
    yp2: float,
    y0: float,
    y1: float,
    y2: float,
    u0: float,
    u1: float,
) -> None:
    """Advance observer (7) in place over ``interval`` [s] in ``steps`` RK4 substeps.

    y goes linearly from the previous sample (yp*) to this one (y*); u = (C_psi, C_delta) is
    held. After each substep P is capped at p_max and alpha-hat projected on Theta.
    """
    h = interval / steps
    dy0, dy1, dy2 = measurement_rates(interval, yp0, yp1, yp2, y0, y1, y2)
    alpha_bound = bounds[PB_ALPHA]
    p_max = og[OG_P_MAX]
    n = z.shape[0]
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    stage = np.empty(n)
    hh = 0.5 * h
    h6 = h / 6.0
    for i in range(steps):
        tau = i * h
        observer_rhs(mc, og, bounds, z, tau, yp0, yp1, yp2, dy0, dy1, dy2, u0, u1, k1)
        for j in range(n):
            stage[j] = z[j] + hh * k1[j]
        observer_rhs(mc, og, bounds, stage, tau + hh, yp0, yp1, yp2, dy0, dy1, dy2, u0, u1, k2)
        for j in range(n):
            stage[j] = z[j] + hh * k2[j]
        observer_rhs(mc, og, bounds, stage, tau + hh, yp0, yp1, yp2, dy0, dy1, dy2, u0, u1, k3)
        for j in range(n):
            stage[j] = z[j] + h * k3[j]
        observer_rhs(mc, og, bounds, stage, tau + h, yp0, yp1, yp2, dy0, dy1, dy2, u0, u1, k4)
        for j in range(n):
            z[j] = z[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        # Safeguards (see ObserverConfig): P in (0, p_max], alpha-hat projected on Theta.
        z[12] = min(z[12], p_max)
        z[13] = max(-alpha_bound, min(alpha_bound, z[13]))


@jit
def _linear_rhs(
    a_lc: np.ndarray,
    bu: np.ndarray,
    l_gain: np.ndarray,
    x: np.ndarray,
    ya: float,
    yb: float,
    yc: float,
    out: np.ndarray,
) -> None:
    """x' = (A - L C) x + B u + L y into ``out``."""
    for i in range(6):
        acc = bu[i] + l_gain[i, 0] * ya + l_gain[i, 1] * yb + l_gain[i, 2] * yc
        for j in range(6):
            acc += a_lc[i, j] * x[j]
        out[i] = acc


@jit
def linear_observer_integrate(
    a_lc: np.ndarray,
    b: np.ndarray,
    l_gain: np.ndarray,
    x: np.ndarray,
    interval: float,
    steps: int,
    yp0: float,
    yp1: float,
    yp2: float,
    y0: float,
    y1: float,
    y2: float,
    u0: float,
    u1: float,
) -> None:
    """Advance the Luenberger observer in place, discretized like observer (7)."""
    h = interval / steps
    dy0, dy1, dy2 = measurement_rates(interval, yp0, yp1, yp2, y0, y1, y2)
    bu = np.empty(6)
    for i in range(6):
        bu[i] = b[i, 0] * u0 + b[i, 1] * u1
    k1 = np.empty(6)
    k2 = np.empty(6)
    k3 = np.empty(6)
    k4 = np.empty(6)
    stage = np.empty(6)
    hh = 0.5 * h
    for i in range(steps):
        tau = i * h
        t_mid = tau + hh
        t_end = tau + h
        _linear_rhs(a_lc, bu, l_gain, x, yp0 + dy0 * tau, yp1 + dy1 * tau, yp2 + dy2 * tau, k1)
        for j in range(6):
            stage[j] = x[j] + hh * k1[j]
        ym0, ym1, ym2 = yp0 + dy0 * t_mid, yp1 + dy1 * t_mid, yp2 + dy2 * t_mid
        _linear_rhs(a_lc, bu, l_gain, stage, ym0, ym1, ym2, k2)
        for j in range(6):
            stage[j] = x[j] + hh * k2[j]
        _linear_rhs(a_lc, bu, l_gain, stage, ym0, ym1, ym2, k3)
        for j in range(6):
            stage[j] = x[j] + h * k3[j]
        ye0, ye1, ye2 = yp0 + dy0 * t_end, yp1 + dy1 * t_end, yp2 + dy2 * t_end
        _linear_rhs(a_lc, bu, l_gain, stage, ye0, ye1, ye2, k4)
        for j in range(6):
            x[j] = x[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


# --------------------------------------------------------------------------------------------
# References: trapezoidal moves (rows: start [s], distance, max speed, max acceleration).
@jit
def move_shape(
    distance: float, max_speed: float, max_acceleration: float
) -> tuple[float, float, float]:
    """(ramp time [s], cruise time [s], peak speed) of a rest-to-rest trapezoidal move."""
    d = abs(distance)
    a = max_acceleration
    ramp = max_speed / a
    if a * ramp * ramp >= d:  # never reaches cruise speed: triangular profile
        ramp = math.sqrt(d / a)
        return ramp, 0.0, a * ramp
    return ramp, (d - a * ramp * ramp) / max_speed, max_speed


@jit
def move_sample(
    start: float, distance: float, max_speed: float, max_acceleration: float, time: float
) -> tuple[float, float, float]:
    """(position, velocity, acceleration) of one rest-to-rest trapezoidal move, from its start."""
    ramp, cruise, peak = move_shape(distance, max_speed, max_acceleration)
    a = max_acceleration
    sign = 1.0 if distance >= 0 else -1.0
    t = time - start
    if t <= 0:
        return 0.0, 0.0, 0.0
    if t < ramp:
        return sign * 0.5 * a * t * t, sign * a * t, sign * a
    d_ramp = 0.5 * a * ramp * ramp
    if t < ramp + cruise:
        return sign * (d_ramp + peak * (t - ramp)), sign * peak, 0.0
    t_down = t - ramp - cruise
    if t_down < ramp:
        position = d_ramp + peak * cruise + peak * t_down - 0.5 * a * t_down * t_down
        return sign * position, sign * (peak - a * t_down), -sign * a
    return distance, 0.0, 0.0


@jit
def profile_sample(initial: float, moves: np.ndarray, time: float) -> tuple[float, float, float]:
    """(value, rate, acceleration) of ``initial`` plus the sum of ``moves`` at ``time`` [s]."""
    position, velocity, acceleration = initial, 0.0, 0.0
    for i in range(moves.shape[0]):
        p, v, a = move_sample(moves[i, 0], moves[i, 1], moves[i, 2], moves[i, 3], time)
        position += p
        velocity += v
        acceleration += a
    return position, velocity, acceleration


@jit
def psi_reference(mc: np.ndarray, paper_mode: bool, alpha_limit: float, alpha_hat: float) -> float:
    """psi_ref [rad]: equilibrium at alpha-hat clamped to +-alpha_limit, exact or eq. (18)."""
    alpha = max(-alpha_limit, min(alpha_limit, alpha_hat))
    if paper_mode:
        return paper_equilibrium_pitch(mc, alpha)
    return equilibrium_pitch(mc, alpha)


@jit
def reference_sample(
    mc: np.ndarray,
    paper_mode: bool,
    alpha_limit: float,
    x_initial: np.ndarray,
    x_moves: np.ndarray,
    d_initial: np.ndarray,
    d_moves: np.ndarray,
    time: float,
    alpha_hat: float,
    out: np.ndarray,
) -> None:
    """Fill ``out`` (9) with (x_r, x_r', x_r'', psi_ref, 0, 0, delta_r, delta_r', delta_r'')."""
    out[0], out[1], out[2] = profile_sample(x_initial, x_moves, time)
    out[3] = psi_reference(mc, paper_mode, alpha_limit, alpha_hat)
    out[4] = 0.0
    out[5] = 0.0
    out[6], out[7], out[8] = profile_sample(d_initial, d_moves, time)


# --------------------------------------------------------------------------------------------
# Control laws. Gains vector cg = [k, epsilon, beta, lambda, torque_limit].
CG_K, CG_EPS, CG_BETA, CG_LAM, CG_LIMIT = 0, 1, 2, 3, 4


@jit
def reaching(s: float, k: float, epsilon: float, beta: float) -> float:
    """Boundary-layer reaching term k s / (|s| + eps) + beta s of (21)."""
    return k * s / (abs(s) + epsilon) + beta * s


@jit
def sliding_mode_command(
    mc: np.ndarray,
    cg: np.ndarray,
    bounds: np.ndarray,
    surface: np.ndarray,
    law: int,
    state: np.ndarray,
    alpha_hat: float,
    ref: np.ndarray,
) -> tuple[float, float, float, float, float]:
    """(C_psi, C_delta, s0, s1, s2) of the paper law (21)+(45) or the coupled law, unlimited.

    Sliding values: paper (S_x, S_psi, S_delta) of (19); coupled (s, S_delta, NaN).
    """
    k, eps, beta, lam = cg[CG_K], cg[CG_EPS], cg[CG_BETA], cg[CG_LAM]
    psi_s, w_s, alpha_s, _ = saturate(bounds, state[1], state[4], alpha_hat)
    f1, f2, g11, g21, g32 = model_terms(mc, psi_s, w_s, alpha_s)
    # Yaw channel, eq. (19)-(21) row 3 (F3 = 0): both laws.
    e_d = ref[6] - state[2]
    e_d_dot = ref[7] - state[5]
    s_delta = lam * e_d + e_d_dot
    c_delta = (ref[8] + lam * e_d_dot + reaching(s_delta, k, eps, beta)) / g32
    if law == LAW_PAPER:
        # Rows 1-2 of (21) through the generalized inverse (45): one torque, two channels.
        e_x = ref[0] - state[0]
        e_x_dot = ref[1] - state[3]
        s_x = lam * e_x + e_x_dot  # (19)
        v_x = ref[2] - f1 + lam * e_x_dot + reaching(s_x, k, eps, beta)
        e_p = ref[3] - state[1]
        e_p_dot = ref[4] - state[4]
        s_p = lam * e_p + e_p_dot
        v_p = ref[5] - f2 + lam * e_p_dot + reaching(s_p, k, eps, beta)
        return v_x / (2.0 * g11) + v_p / (2.0 * g21), c_delta, s_x, s_p, s_delta
    # Coupled: s = c1 e_x + c2 e_x' + c3 e_psi + e_psi'; s' = -(reaching) solved for C_psi.
    c1, c2, c3 = surface[0], surface[1], surface[2]
    e_x = state[0] - ref[0]
    e_v = state[3] - ref[1]
    e_psi = state[1] - ref[3]
    e_w = state[4] - ref[4]
    s = c1 * e_x + c2 * e_v + c3 * e_psi + e_w
    drift = c1 * e_v + c2 * (f1 - ref[2]) + c3 * e_w + f2 - ref[5]
    c_psi = -(reaching(s, k, eps, beta) + drift) / (c2 * g11 + g21)
    return c_psi, c_delta, s, s_delta, math.nan


@jit
def lqr_command(gain: np.ndarray, state: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """(C_psi, C_delta) = -K (x-hat - x_ref), x_ref = (x_r, psi_ref, delta_r, rates)."""
    c_psi = 0.0
    c_delta = 0.0
    for j in range(6):
        e = state[j] - ref[3 * (j % 3) + j // 3]
        c_psi += gain[0, j] * e
        c_delta += gain[1, j] * e
    return -c_psi, -c_delta


@jit
def limit_torques(
    c_psi: float, c_delta: float, torque_limit: float
) -> tuple[float, float, float, float, bool]:
    """Split onto the wheels, clamp each to +-limit [N m], merge back.

    Returns (C_psi, C_delta, C_L, C_R, saturated) with C_L = C_psi - C_delta, C_R = C_psi + C_delta.
    """
    c_left = c_psi - c_delta
    c_right = c_psi + c_delta
    left = max(-torque_limit, min(torque_limit, c_left))
    right = max(-torque_limit, min(torque_limit, c_right))
    saturated = (left != c_left) or (right != c_right)
    return 0.5 * (left + right), 0.5 * (right - left), left, right, saturated


# --------------------------------------------------------------------------------------------
_warmed_up = False


def warm_up() -> None:
    """Compile (or load from numba's disk cache) every per-sample kernel, once per process.

    The classes call this on construction, so a real-time node pays the load before its
    first sample instead of missing that sample's deadline.
    """
    global _warmed_up  # noqa: PLW0603 - one flag per process
    if _warmed_up or not HAVE_NUMBA:
        return
    from .models import PhysicalModel  # the kernels take a model's constants

    mc = PhysicalModel().constants
    bounds = np.array([1.3, 20.0, 0.6, 0.2])
    z = np.zeros(14)
    z[12] = 1.0
    adaptive_observer_integrate(
        mc, np.array([10.0, 1.0, 2.0, 1.0, 1e3]), bounds, z, 1e-3, 1, 0.0, 0.0, 0.0,
        0.0, 0.0, 0.0, 0.0, 0.0,
    )  # fmt: skip
    linear_observer_integrate(
        np.zeros((6, 6)), np.zeros((6, 2)), np.zeros((6, 3)), np.zeros(6), 1e-3, 1,
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    )  # fmt: skip
    no_rows = np.zeros((0, 3))
    plant_advance(mc, np.zeros(6), 0.0, 1e-3, 0.0, 0.0, 5e-4, 0.0, no_rows, np.zeros((0, 4)))
    ref = np.zeros(9)
    moves = np.zeros((0, 4))
    reference_sample(mc, False, 0.5, 0.0, moves, 0.0, moves, 0.0, 0.0, ref)
    sliding_mode_command(mc, np.ones(5), bounds, np.ones(3), LAW_COUPLED, np.zeros(6), 0.0, ref)
    lqr_command(np.zeros((2, 6)), np.zeros(6), ref)
    limit_torques(0.0, 0.0, 1.0)
    model_terms(mc, 0.0, 0.0, 0.0)
    model_terms_and_alpha_terms(mc, 0.0, 0.0, 0.0)
    equilibrium_pitch(mc, 0.0)
    slope_at(0.0, no_rows, 0.0)
    disturbance_at(np.zeros((0, 4)), 0.0)
    _warmed_up = True
