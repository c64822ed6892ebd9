"""The numerical hot path, written once: eq. (1), the prolongation, observer (7), laws, RK4.

Every algorithm that runs per sample is a function here, on floats, tuples and numpy arrays,
and everything else calls it: the classes the ROS nodes use (:class:`~twsbr_core.models.PlantModel`,
:class:`~twsbr_core.observer.AdaptiveObserver`, ...) and the compiled closed loop of
:mod:`twsbr_core.loop`, which :mod:`twsbr_offline.batch` runs for one robot or for thousands. So
the graph, a single offline run and a Monte Carlo batch compute the same numbers.

With numba installed the functions are compiled (nopython, IEEE semantics: no fastmath, so
results do not depend on inlining) and cached on disk; without it, with
``NUMBA_DISABLE_JIT=1``, or in a process that deferred compilation (a restarted controller:
:mod:`twsbr_core.compilation`) until :func:`compile_kernels`, the very same code runs as
plain Python (slower, identical logic).

Named inputs
------------
Each kernel reads its parameters by name from a numpy structured record (``obs["theta"]``,
``mc["g32"]``), never by position. The record's dtype is declared, and the record built, by
the code that owns the numbers: the model's constants by :class:`~twsbr_core.models.PlantModel`
(``MODEL_CONSTANTS``), the observer's gains by :class:`~twsbr_core.observer.AdaptiveObserver`,
and so on; a kernel only knows the field names it uses. Tables of rows (slope changes,
disturbance terms, moves) are structured arrays the same way. A batch stacks one record per
robot into one array (numba indexes robot r in place), which is why records and not
NamedTuples: compiled, both cost what a float vector did (bench/offline.py), but a NamedTuple
cannot be stored per robot in an array, and from Python numba unboxes a 20-field NamedTuple in
about 2.3 us against 0.4 us for a one-element record array (a record scalar: 3 us; measured
for issue 12). :func:`record`, :func:`table` and :func:`stack` build them; :func:`fields` is
how a kernel takes one. Fields are read by subscript, which numba compiles to a load at a
fixed offset and plain Python (``NUMBA_DISABLE_JIT``) runs as is.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import threading
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from . import compilation

#: numba is optional: the kernels are valid Python either way (without it they run as such).
HAVE_NUMBA = importlib.util.find_spec("numba") is not None
#: numba's parallel range once compiled (:func:`compile_kernels`), ``range`` before.
prange = range
#: Whether :func:`compile_kernels` has run (with numba installed: the kernels are compiled).
_compiled = False
#: Every kernel defined before :func:`compile_kernels` (the plain function it still is) and
#: whether it runs in parallel.
_plain: list[tuple[Callable, bool]] = []
_compile_lock = threading.Lock()


def jit(function: Callable | None = None, *, parallel: bool = False) -> Any:
    """Compile ``function`` (nopython, cached; ``parallel``: numba's ``prange`` runs in
    threads): the project's one numba configuration. ``@jit`` or ``@jit(parallel=True)``.

    Before :func:`compile_kernels` (while a module is being imported, or all along in a
    process that deferred compilation: :mod:`twsbr_core.compilation`) ``function`` is
    returned as is and compiled later.
    """
    if function is None:
        return lambda f: jit(f, parallel=parallel)
    if _compiled:
        return _numba_jit(function, parallel)
    _plain.append((function, parallel))
    return function


def _numba_jit(function: Callable, parallel: bool) -> Callable:
    if not HAVE_NUMBA:
        return function
    from numba import njit

    return njit(cache=True, parallel=parallel)(function)


def compiled() -> bool:
    """Whether the kernels run compiled (numba installed and :func:`compile_kernels` run)."""
    return _compiled and HAVE_NUMBA


def compile_kernels() -> bool:
    """Compile every kernel (numba loads each from its disk cache at its first call).

    At the import of this module unless the process deferred it; idempotent and thread-safe.
    Every module global of a ``twsbr`` module that holds a plain kernel (``kernels.name``,
    ``loop.fallen``, a name imported from here) then holds the compiled one, which is what
    numba resolves when it compiles a caller. Returns :func:`compiled`.
    """
    global _compiled, prange, HAVE_NUMBA
    with _compile_lock:
        if _compiled:
            return compiled()
        if HAVE_NUMBA:
            try:
                import numba
                from numba.core import types
                from numba.extending import overload
            except ImportError:  # pragma: no cover - a broken numba install
                HAVE_NUMBA = False
        if HAVE_NUMBA:

            @overload(fields)
            def _fields(record):  # noqa: ANN001, ANN202 - numba matches the signatures
                if isinstance(record, types.Array):
                    return lambda record: record[0]
                return lambda record: record

            prange = numba.prange
            built = {id(f): (f, _numba_jit(f, parallel)) for f, parallel in _plain}
            held = [m for name, m in list(sys.modules.items())
                    if name.startswith("twsbr") and m is not None]
            for module in held:
                for name, value in list(vars(module).items()):
                    entry = built.get(id(value))
                    if entry is not None and entry[0] is value:
                        setattr(module, name, entry[1])
        _plain.clear()
        _compiled = True
        return compiled()


# --------------------------------------------------------------------------------------------
# Building the named inputs (plain Python: construction time, not per sample).
def struct(*fields: tuple) -> np.dtype:
    """The dtype of a kernel record: ``(name, type)`` or ``(name, type, shape)`` fields, aligned."""
    return np.dtype(list(fields), align=True)


def record(dtype: np.dtype, *, frozen: bool = False, **fields: Any) -> np.ndarray:
    """A kernel record of ``dtype`` with every field given by name: a structured array of one
    element, which numba unboxes about as fast as a float array (0.3-0.5 us a call, where a
    record scalar or an np.recarray takes 2-4 us). A kernel takes it with
    :func:`fields`, and writes a field in place (the observers' sampling bookkeeping).
    ``frozen``: read-only from Python (constants). In Python read a field as
    ``rec[0]["name"]``, as the kernels do.

    Raises:
        ValueError: if a field is missing or unknown.
    """
    names = set(dtype.names or ())
    if set(fields) != names:
        missing, unknown = sorted(names - set(fields)), sorted(set(fields) - names)
        raise ValueError(f"record fields: missing {missing}, unknown {unknown}")
    out = np.zeros(1, dtype)
    for name, value in fields.items():
        out[name] = value
    out.setflags(write=not frozen)
    return out


def table(dtype: np.dtype, rows: Iterable[tuple]) -> np.ndarray:
    """Rows (tuples in the order of ``dtype``'s fields) as a kernel table, shape (n,)."""
    return np.array(list(rows), dtype=dtype)


def stack(records: Iterable[np.ndarray]) -> np.ndarray:
    """Records of one dtype (one per robot) as one array, shape (n,), robot r's at [r]."""
    return np.concatenate(list(records))


def fields(record: Any) -> Any:
    """The record a kernel reads: ``record`` itself, or the one element of a record array.

    The classes hand their records over as one-element arrays (:func:`record`), the compiled
    loop as elements of its per-robot arrays; every kernel that takes a record starts with
    ``x = fields(x)``, so both work.
    """
    return record[0] if isinstance(record, np.ndarray) else record


# --------------------------------------------------------------------------------------------
# Eq. (1). ``mc``: the model's constants (models.MODEL_CONSTANTS).
@jit
def model_terms(mc: Any, psi: float, psi_dot: float, alpha: float) -> tuple[float, ...]:
    """(f1, f2, g11, g21, g32) of eq. (1); see PlantModel.terms for units."""
    mc = fields(mc)
    c = math.cos(psi + alpha)
    s = math.sin(psi + alpha)
    sp = math.sin(psi)
    sa = math.sin(alpha)
    kc2 = mc["kc2"]
    inv_b = 1.0 / (kc2 * c * c - mc["m_w"] * mc["i_b"])
    w2 = psi_dot * psi_dot
    f1 = (mc["a1"] * sp * c + mc["a2"] * sa - mc["a3"] * w2 * s) * inv_b
    f2 = (kc2 * w2 * s * c - mc["b2"] * sp + mc["sigma"] * mc["b3"] * sa * c) * inv_b
    g11 = -2.0 * (mc["g11_0"] + mc["g11_c"] * c) * inv_b
    g21 = mc["g21_scale"] * (mc["g21_c"] * c + mc["m_w"]) * inv_b
    return f1, f2, g11, g21, mc["g32"]


@jit
def model_terms_and_alpha_terms(
    mc: Any, psi: float, psi_dot: float, alpha: float
) -> tuple[float, ...]:
    """(f1, f2, g11, g21, g32, df1, df2, dg11, dg21): eq. (1) and analytic d/dalpha.

    Each entry is N / B-bar, so d/dalpha = (N' - N B-bar' / B-bar) / B-bar.
    """
    mc = fields(mc)
    c = math.cos(psi + alpha)
    s = math.sin(psi + alpha)
    sp = math.sin(psi)
    sa = math.sin(alpha)
    ca = math.cos(alpha)
    kc2 = mc["kc2"]
    a1, a2, a3 = mc["a1"], mc["a2"], mc["a3"]
    b2, b3, sigma = mc["b2"], mc["b3"], mc["sigma"]
    inv_b = 1.0 / (kc2 * c * c - mc["m_w"] * mc["i_b"])
    rel_db = -2.0 * kc2 * c * s * inv_b  # B-bar' / B-bar
    w2 = psi_dot * psi_dot
    n1 = a1 * sp * c + a2 * sa - a3 * w2 * s
    dn1 = -a1 * sp * s + a2 * ca - a3 * w2 * c
    n2 = kc2 * w2 * s * c - b2 * sp + sigma * b3 * sa * c
    dn2 = kc2 * w2 * (c * c - s * s) + sigma * b3 * (ca * c - sa * s)
    n11 = -2.0 * (mc["g11_0"] + mc["g11_c"] * c)
    dn11 = 2.0 * mc["g11_c"] * s
    scale = mc["g21_scale"]
    n21 = scale * (mc["g21_c"] * c + mc["m_w"])
    dn21 = -scale * mc["g21_c"] * s
    return (
        n1 * inv_b,
        n2 * inv_b,
        n11 * inv_b,
        n21 * inv_b,
        mc["g32"],
        (dn1 - n1 * rel_db) * inv_b,
        (dn2 - n2 * rel_db) * inv_b,
        (dn11 - n11 * rel_db) * inv_b,
        (dn21 - n21 * rel_db) * inv_b,
    )


@jit
def static_residual(mc: Any, psi: float, alpha: float) -> float:
    """f1 g21 - f2 g11 at rest: zero where one C_psi holds both rows of eq. (1)."""
    mc = fields(mc)
    f1, f2, g11, g21, _ = model_terms(mc, psi, 0.0, alpha)
    return f1 * g21 - f2 * g11


@jit
def derived_equilibrium_pitch(mc: Any, alpha: float) -> float:
    """Closed form of the derived model: M_p g L sin(psi) = (M_p + 2 M_r) g R sin(alpha)."""
    mc = fields(mc)
    ratio = mc["eq_ratio"] * math.sin(alpha)
    return math.asin(max(-1.0, min(1.0, ratio)))


@jit
def equilibrium_pitch(mc: Any, alpha: float) -> float:
    """Exact static equilibrium pitch [rad] on slope ``alpha`` [rad]; NaN if not bracketed.

    The derived model has a closed form; the paper's is found by bisection of
    :func:`static_residual` on +-0.5 rad around the derived one, to 1e-14 rad.
    """
    mc = fields(mc)
    guess = derived_equilibrium_pitch(mc, alpha)
    if mc["closed_form"]:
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
def paper_equilibrium_pitch(mc: Any, alpha: float) -> float:
    """psi_eq of eq. (18) [rad], as printed (after [31])."""
    mc = fields(mc)
    r = mc["R"]
    sa = math.sin(alpha)
    first = math.acos(-mc["M_r"] * r * sa / mc["M_p"])
    return first - math.acos(r * sa / math.sqrt(r * r * sa * sa + mc["L"] * mc["L"]))


# --------------------------------------------------------------------------------------------
# Section 3: Lipschitz prolongation. ``bounds``: prolongation.PROLONGATION_BOUNDS.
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
    bounds: Any, psi: float, psi_dot: float, alpha: float
) -> tuple[float, float, float, float]:
    """(sigma(psi), sigma(psi_dot), sigma_rho(alpha), d sigma_rho / d alpha)."""
    bounds = fields(bounds)
    margin = bounds["margin"]
    knee = 1.0 - margin
    b_psi, b_w, b_alpha = bounds["psi"], bounds["psi_dot"], bounds["alpha"]
    if abs(psi) <= knee * b_psi and abs(psi_dot) <= knee * b_w and abs(alpha) <= knee * b_alpha:
        return psi, psi_dot, alpha, 1.0  # inside X x Theta: the identity
    psi_s, _ = smooth_saturation(psi, b_psi, margin * b_psi)
    psi_dot_s, _ = smooth_saturation(psi_dot, b_w, margin * b_w)
    alpha_s, d_alpha = smooth_saturation(alpha, b_alpha, margin * b_alpha)
    return psi_s, psi_dot_s, alpha_s, d_alpha


# --------------------------------------------------------------------------------------------
# Time-varying inputs of the plant: alpha(t) and d(t) (tables: plant.SLOPE_CHANGE, SINUSOID).
@jit
def slope_at(initial: float, changes: Any, time: float) -> float:
    """alpha(time) [rad] from ``initial`` and the ``changes`` (sorted by time)."""
    value = initial
    for i in range(changes.shape[0]):
        change = changes[i]
        start, target, duration = change["time"], change["value"], change["duration"]
        if time < start:
            break
        if duration > 0 and time < start + duration:
            return value + (target - value) * (time - start) / duration
        value = target
    return value


@jit
def slope_is_constant(changes: Any, start: float, stop: float) -> bool:
    """True if no change of ``changes`` moves alpha on [start, stop] [s]."""
    for i in range(changes.shape[0]):
        time, duration = changes[i]["time"], changes[i]["duration"]
        if duration == 0.0:
            if start < time <= stop:
                return False
        elif time < stop and time + duration > start:
            return False
    return True


@jit
def disturbance_at(terms: Any, time: float) -> tuple[float, float, float]:
    """d(t) of eq. (1): the sum of the sinusoids ``terms`` on their channels (x, psi, delta)."""
    d0 = 0.0
    d1 = 0.0
    d2 = 0.0
    for i in range(terms.shape[0]):
        term = terms[i]
        value = term["amplitude"] * math.sin(term["frequency"] * time + term["phase"])
        if term["channel"] == 0:
            d0 += value
        elif term["channel"] == 1:
            d1 += value
        else:
            d2 += value
    return d0, d1, d2


# --------------------------------------------------------------------------------------------
# Commands in flight (commands.COMMAND_QUEUE): a ring of commands stamped in integer ns.
#: Instants closer than this [s] are one instant (every stamp is a whole nanosecond).
SNAP = 0.5e-9


@jit
def queue_push(
    queue: Any, stamp_ns: int, c_psi: float, c_delta: float, c_left: float, c_right: float
) -> bool:
    """Append a command [N m] stamped ``stamp_ns``; False (and nothing kept) when the stamp
    is not after the newest one's (a repeat)."""
    queue = fields(queue)
    stamps = queue["stamp_ns"]
    capacity = stamps.shape[0]
    n = queue["pushed"]
    if n > 0 and stamp_ns <= stamps[(n - 1) % capacity]:
        return False
    slot = n % capacity
    stamps[slot] = stamp_ns
    queue["c_psi"][slot] = c_psi
    queue["c_delta"][slot] = c_delta
    queue["c_left"][slot] = c_left
    queue["c_right"][slot] = c_right
    queue["pushed"] = n + 1
    return True


@jit
def command_pieces(queue: Any, delay_ns: int, t0: float, duration: float, out: np.ndarray) -> int:
    """Split [t0, t0 + duration] [s] where the acting command changes; the number of pieces.

    Command j (stamp t_j) acts on [t_j + delay, t_{j+1} + delay); row i of ``out`` (at least
    the queue's capacity + 1 rows of 3) gets (start [s], length [s], slot of the acting
    command, -1 before the first acts). Instants within :data:`SNAP` of a piece's start or end
    do not split (a delay of whole periods gives one piece), and a single piece has length
    ``duration`` exactly. A command older than the ring keeps stands for the ones before it.
    """
    queue = fields(queue)
    stamps = queue["stamp_ns"]
    capacity = stamps.shape[0]
    total = queue["pushed"]
    oldest = max(0, total - capacity)
    t1 = t0 + duration
    j = total - 1  # the newest command that acts at t0
    while j >= oldest and (stamps[j % capacity] + delay_ns) / 1e9 > t0 + SNAP:
        j -= 1
    if j < oldest and oldest > 0:
        j = oldest
    n = 0
    start = t0
    while n < out.shape[0]:
        end = t1
        if j + 1 < total:
            switch = (stamps[(j + 1) % capacity] + delay_ns) / 1e9
            if switch < t1 - SNAP:
                end = switch
        out[n, 0] = start
        out[n, 1] = duration if (start == t0 and end == t1) else end - start
        out[n, 2] = j % capacity if j >= 0 else -1
        n += 1
        if end == t1:
            break
        start = end
        j += 1
    return n


# --------------------------------------------------------------------------------------------
# The plant: eq. (1) + d(t), RK4 at a fixed step. ``plant``: plant.PLANT.
@jit
def _accelerations(
    mc: Any,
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
def clip(value: float, low: float, high: float) -> float:
    """``value`` clamped to [low, high]; NaN stays NaN (a broken command must still show)."""
    if value > high:
        return high
    if value < low:
        return low
    return value


@jit
def motor_torque(
    command: float, motor_speed: float, torque_limit: float, no_load_speed: float
) -> float:
    """Torque [N m] of one wheel motor asked for ``command`` [N m] at ``motor_speed`` [rad/s]
    (the wheel relative to the body, forward > 0): a linear torque-speed curve.

    In the direction the wheel turns the motor gives at most
    ``torque_limit (1 - |speed| / no_load_speed)``, none from the no-load speed on; against
    it (braking) the whole ``torque_limit``. ``no_load_speed`` 0: no curve.
    """
    if no_load_speed <= 0.0:
        return command
    fraction = motor_speed / no_load_speed
    upper = torque_limit * min(1.0, max(0.0, 1.0 - fraction))
    lower = -torque_limit * min(1.0, max(0.0, 1.0 + fraction))
    return clip(command, lower, upper)


@jit
def _stage_torques(
    actuator: Any, left: float, right: float, v: float, w: float, r: float
) -> tuple[float, float]:
    """(C_psi, C_delta) the motors give at one RK4 stage for motor torques (left, right):
    the torque-speed curve at the stage's wheel speeds (x'/R -+ delta' D/(2R) - psi')."""
    no_load = actuator["no_load_speed"]
    if no_load > 0.0:
        limit, radius = actuator["torque_limit"], actuator["wheel_radius"]
        spin = r * actuator["half_track"]
        left = motor_torque(left, (v - spin) / radius - w, limit, no_load)
        right = motor_torque(right, (v + spin) / radius - w, limit, no_load)
    return 0.5 * (left + right), 0.5 * (right - left)


@jit
def model_advance(
    mc: Any,
    actuator: Any,
    state: np.ndarray,
    lag: np.ndarray,
    t0: float,
    duration: float,
    c_left: float,
    c_right: float,
    step: float,
    slope_initial: float,
    slope_changes: Any,
    disturbance: Any,
) -> None:
    """Integrate eq. (1) in place over ``duration`` [s] from ``t0`` with the wheel torques
    (C_L, C_R) [N m] commanded (held) and the motors of ``actuator`` (devices.ACTUATOR).

    RK4 with ``ceil(duration / step)`` equal steps, written out on the six scalars
    (x1' = x2 makes half of each stage trivial). Without motor dynamics (no time constant, no
    torque-speed curve) the torques enter through (C_psi, C_delta) once per interval. With a
    time constant T the motor torques ``lag`` (2,) follow tau' = (C - tau) / T, solved exactly
    (tau = C + (tau_0 - C) exp(-t / T)) at each stage's time, so any T is stable; the
    torque-speed curve then limits each stage's torque at its wheel speeds. ``lag`` ends as
    the motor torques at the end (without a time constant: the commanded ones).
    """
    if duration <= 0:
        return
    tau = actuator["time_constant"]
    dynamic = tau > 0.0 or actuator["no_load_speed"] > 0.0
    c_psi = 0.5 * (c_left + c_right)  # merge_torques
    c_delta = 0.5 * (c_right - c_left)
    cp1 = cp2 = cp3 = cp4 = c_psi  # per stage: the same unless the motors have dynamics
    cd1 = cd2 = cd3 = cd4 = c_delta
    steps = max(1, math.ceil(duration / step - 1e-9))
    h = duration / steps
    constant = slope_is_constant(slope_changes, t0, t0 + duration)
    a_end = slope_at(slope_initial, slope_changes, t0)
    d_end0, d_end1, d_end2 = disturbance_at(disturbance, t0)
    x, p, q, v, w, r = state[0], state[1], state[2], state[3], state[4], state[5]
    hh = 0.5 * h
    h6 = h / 6.0
    # Motor torques at the start, the middle and the end of a step.
    left0 = left1 = left2 = c_left
    right0 = right1 = right2 = c_right
    decay_half = math.exp(-hh / tau) if tau > 0.0 else 0.0
    decay = decay_half * decay_half
    if tau > 0.0:
        left0, right0 = lag[0], lag[1]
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
        if tau > 0.0:
            left1 = c_left + (left0 - c_left) * decay_half
            right1 = c_right + (right0 - c_right) * decay_half
            left2 = c_left + (left0 - c_left) * decay
            right2 = c_right + (right0 - c_right) * decay
        if dynamic:
            cp1, cd1 = _stage_torques(actuator, left0, right0, v, w, r)
        ax1, ap1, aq1 = _accelerations(mc, p, w, a0, cp1, cd1, d00, d01, d02)
        v2, w2, r2 = v + hh * ax1, w + hh * ap1, r + hh * aq1
        if dynamic:
            cp2, cd2 = _stage_torques(actuator, left1, right1, v2, w2, r2)
        ax2, ap2, aq2 = _accelerations(mc, p + hh * w, w2, a_mid, cp2, cd2, dm0, dm1, dm2)
        v3, w3, r3 = v + hh * ax2, w + hh * ap2, r + hh * aq2
        if dynamic:
            cp3, cd3 = _stage_torques(actuator, left1, right1, v3, w3, r3)
        ax3, ap3, aq3 = _accelerations(mc, p + hh * w2, w3, a_mid, cp3, cd3, dm0, dm1, dm2)
        v4, w4, r4 = v + h * ax3, w + h * ap3, r + h * aq3
        if dynamic:
            cp4, cd4 = _stage_torques(actuator, left2, right2, v4, w4, r4)
        ax4, ap4, aq4 = _accelerations(
            mc, p + h * w3, w4, a_end, cp4, cd4, d_end0, d_end1, d_end2
        )
        x += h6 * (v + 2.0 * (v2 + v3) + v4)
        p += h6 * (w + 2.0 * (w2 + w3) + w4)
        q += h6 * (r + 2.0 * (r2 + r3) + r4)
        v += h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4)
        w += h6 * (ap1 + 2.0 * (ap2 + ap3) + ap4)
        r += h6 * (aq1 + 2.0 * (aq2 + aq3) + aq4)
        left0, right0 = left2, right2
    state[0] = x
    state[1] = p
    state[2] = q
    state[3] = v
    state[4] = w
    state[5] = r
    lag[0] = left0
    lag[1] = right0


@jit
def plant_advance(
    plant: Any,
    state: np.ndarray,
    lag: np.ndarray,
    t0: float,
    duration: float,
    c_left: float,
    c_right: float,
    slope_changes: Any,
    disturbance: Any,
) -> None:
    """The true robot over ``duration`` [s] from ``t0`` with (C_L, C_R) [N m] commanded:
    each wheel clamped to the motors' ``torque_limit``, then :func:`model_advance` on the
    plant's model, step and slope (``lag``: the motor torques, see there)."""
    plant = fields(plant)
    actuator = plant["actuator"]
    limit = actuator["torque_limit"]
    model_advance(
        plant["model"], actuator, state, lag, t0, duration, clip(c_left, -limit, limit),
        clip(c_right, -limit, limit), plant["step"], plant["slope_initial"], slope_changes,
        disturbance,
    )  # fmt: skip


@jit
def actuated_advance(
    plant: Any,
    queue: Any,
    state: np.ndarray,
    lag: np.ndarray,
    stamp_ns: int,
    t0: float,
    duration: float,
    c_left: float,
    c_right: float,
    slope_changes: Any,
    disturbance: Any,
) -> None:
    """Phase 6: the true robot over [t0, t0 + duration] [s] after the command (C_L, C_R)
    [N m] computed at ``t0`` (``stamp_ns``), through its actuator (devices.ACTUATOR).

    Without an actuator delay that command acts at once (:func:`plant_advance`). With a delay
    d it joins ``queue`` (commands.COMMAND_QUEUE, the plant's own) and the interval is
    integrated piecewise, split where the acting command changes (:func:`command_pieces`):
    command j acts on [t_j + d, t_{j+1} + d), zero torque before the first acts; each piece
    is integrated on the plant's fine step, so any d works, not only multiples of the period.
    """
    plant = fields(plant)
    delay_ns = plant["actuator"]["delay_ns"]
    if delay_ns == 0:
        plant_advance(plant, state, lag, t0, duration, c_left, c_right, slope_changes,
                      disturbance)
        return
    queue = fields(queue)
    queue_push(queue, stamp_ns, 0.5 * (c_left + c_right), 0.5 * (c_right - c_left), c_left,
               c_right)
    pieces = np.empty((queue["stamp_ns"].shape[0] + 1, 3))
    for i in range(command_pieces(queue, delay_ns, t0, duration, pieces)):
        slot = int(pieces[i, 2])
        left = queue["c_left"][slot] if slot >= 0 else 0.0
        right = queue["c_right"][slot] if slot >= 0 else 0.0
        plant_advance(plant, state, lag, pieces[i, 0], pieces[i, 1], left, right,
                      slope_changes, disturbance)


# --------------------------------------------------------------------------------------------
# Sensors of the true robot (phase 1). ``plant``: plant.PLANT; its ``sensors``: devices.SENSORS.
@jit
def measure(
    plant: Any, state: np.ndarray, noise: np.ndarray, period: float
) -> tuple[float, float, float]:
    """Phase 1: the measurement y = (x [m], psi [rad], delta [rad]) of the true ``state``.

    ``noise``: this sample's draws, (x, psi, delta) of the scenario's white noise [SI] and two
    standard normal draws (IMU pitch noise, sample-time jitter) that the sensors scale.
    Sample-time jitter: the positions are those at t_k + j, j ~ N(0, std^2) clipped to half
    a period, to first order in j (the state's rates), still stamped t_k. Without sensor
    models y is the positions plus the noise. With them, as a real robot's ros2_control
    adapter builds y (:mod:`twsbr_ros2_control.kinematics`): the IMU pitch is psi + bias +
    noise; each wheel encoder reads the wheel angle relative to the body, phi -+ delta D /
    (2 R) - psi with phi = x / R (the true geometry), rounded to its resolution; the rolling
    angles are encoder + IMU pitch, x = R mean(phi), delta = R (phi_R - phi_L) / D with the
    nominal geometry the adapter is configured with; the scenario's noise on top.
    """
    plant = fields(plant)
    sensors = plant["sensors"]
    x, psi, delta = state[0], state[1], state[2]
    jitter_std = sensors["sample_jitter_std"]
    if jitter_std > 0.0:
        half = 0.5 * period
        jitter = clip(jitter_std * noise[4], -half, half)
        x, psi, delta = x + jitter * state[3], psi + jitter * state[4], delta + jitter * state[5]
    if not sensors["enabled"]:
        return x + noise[0], psi + noise[1], delta + noise[2]
    pitch = psi + sensors["pitch_bias"] + sensors["pitch_noise_std"] * noise[3]
    actuator = plant["actuator"]
    rolling = x / actuator["wheel_radius"]
    spin = delta * actuator["half_track"] / actuator["wheel_radius"]
    encoder_left, encoder_right = rolling - spin - psi, rolling + spin - psi
    resolution = sensors["encoder_step"]
    if resolution > 0.0:
        encoder_left = resolution * math.floor(encoder_left / resolution + 0.5)
        encoder_right = resolution * math.floor(encoder_right / resolution + 0.5)
    left, right = encoder_left + pitch, encoder_right + pitch
    radius = sensors["wheel_radius"]
    return (
        0.5 * radius * (left + right) + noise[0],
        pitch + noise[1],
        radius * (right - left) / sensors["track"] + noise[2],
    )


# --------------------------------------------------------------------------------------------
# The sampled observers' bookkeeping. ``sampling``: observer.SAMPLING; y = (x, psi, delta).
@jit
def take_measurement(
    sampling: Any, estimate: np.ndarray, time: float, y: tuple[float, float, float]
) -> tuple[float, int, tuple[float, float, float]]:
    """Take in measurement ``y`` at ``time`` [s]: (interval [s], RK4 steps, previous y).

    The first measurement only sets the time origin (0 steps); with
    ``sampling["start_at_measurement"]`` it also becomes the position estimate (the first three
    entries of ``estimate``, both observers' state order). Later ones return the interval
    since the previous measurement, to integrate in ``ceil(interval / max_substep)`` steps
    (0 steps for a repeated time). The caller checks that time does not go backwards.
    """
    sampling = fields(sampling)
    y_prev = (sampling["y_x"], sampling["y_psi"], sampling["y_delta"])
    first = not sampling["started"]
    interval = time - sampling["time"]
    sampling["started"] = True
    sampling["time"] = time
    sampling["y_x"], sampling["y_psi"], sampling["y_delta"] = y
    if first:
        if sampling["start_at_measurement"]:
            estimate[0], estimate[1], estimate[2] = y
        return 0.0, 0, y
    steps = 0
    if interval > 0:
        steps = substeps(interval, sampling["max_substep"])
    return interval, steps, y_prev


@jit
def measurement_rates(
    interval: float, y_prev: tuple[float, float, float], y: tuple[float, float, float]
) -> tuple[float, float, float]:
    """dy/dt of y linear between two samples ``interval`` [s] apart (first-order hold)."""
    return (
        (y[0] - y_prev[0]) / interval,
        (y[1] - y_prev[1]) / interval,
        (y[2] - y_prev[2]) / interval,
    )


@jit
def substeps(interval: float, max_substep: float) -> int:
    """RK4 substeps of an observer over ``interval`` [s]: ceil(interval / max_substep)."""
    return max(1, math.ceil(interval / max_substep - 1e-9))


@jit
def observer_pieces(
    queue: Any,
    delay_ns: int,
    t0: float,
    interval: float,
    y_prev: tuple[float, float, float],
    y: tuple[float, float, float],
    max_substep: float,
    out: np.ndarray,
) -> int:
    """An observer's inputs over [t0, t0 + interval] with the commands of ``queue`` acting
    ``delay_ns`` after their stamps (the expected delay); the number of pieces.

    Row i of ``out`` (capacity + 1 rows of 10): length [s], RK4 substeps, y at the piece's
    start and end (3 + 3: y linear between the two samples, as without pieces) and the
    command (C_psi, C_delta) [N m] acting on it (zero before the first; :func:`command_pieces`).
    """
    queue = fields(queue)
    pieces = np.empty((queue["stamp_ns"].shape[0] + 1, 3))
    n = command_pieces(queue, delay_ns, t0, interval, pieces)
    start = 0.0  # fraction of the interval
    for i in range(n):
        length = pieces[i, 1]
        end = 1.0 if i == n - 1 else (pieces[i, 0] + length - t0) / interval
        slot = int(pieces[i, 2])
        out[i, 0] = length
        out[i, 1] = substeps(length, max_substep)
        for j in range(3):
            out[i, 2 + j] = y_prev[j] + (y[j] - y_prev[j]) * start
            out[i, 5 + j] = y[j] if i == n - 1 else y_prev[j] + (y[j] - y_prev[j]) * end
        out[i, 8] = queue["c_psi"][slot] if slot >= 0 else 0.0
        out[i, 9] = queue["c_delta"][slot] if slot >= 0 else 0.0
        start = end
    return n


@jit
def predict_state(
    prediction: Any,
    queue: Any,
    state: Any,
    alpha_hat: float,
    time: float,
    no_slope: Any,
    no_disturbance: Any,
) -> tuple[float, float, float, float, float, float]:
    """The estimate ``state`` at ``time`` [s] predicted to ``time`` + the expected delay, when
    the command computed now acts (control.PREDICTION).

    Eq. (1) of the internal model (:func:`model_advance`, RK4 at ``prediction["step"]``, no
    disturbance, alpha = alpha-hat clamped to the prolongation bound) under the commands in
    flight: those of ``queue`` (the controller's own, (C_L, C_R)) acting delay after their
    stamps. ``no_slope``, ``no_disturbance``: empty slope and disturbance tables.
    """
    prediction = fields(prediction)
    queue = fields(queue)
    delay_ns = prediction["delay_ns"]
    x = np.empty(6)
    for i in range(6):
        x[i] = state[i]
    torques = np.zeros(2)
    bound = prediction["alpha_limit"]
    alpha = clip(alpha_hat, -bound, bound)
    pieces = np.empty((queue["stamp_ns"].shape[0] + 1, 3))
    for i in range(command_pieces(queue, delay_ns, time, delay_ns / 1e9, pieces)):
        slot = int(pieces[i, 2])
        left = queue["c_left"][slot] if slot >= 0 else 0.0
        right = queue["c_right"][slot] if slot >= 0 else 0.0
        model_advance(
            prediction["model"], prediction["actuator"], x, torques, pieces[i, 0],
            pieces[i, 1], left, right, prediction["step"], alpha, no_slope, no_disturbance,
        )  # fmt: skip
    return x[0], x[1], x[2], x[3], x[4], x[5]


# --------------------------------------------------------------------------------------------
# Observer (7). ``obs``: observer.ADAPTIVE_OBSERVER (model, bounds, theta, k, l1, l2, p_max).
# Its state z = [xh (6, state order), Y (6), P, rho-hat] is laid out here and only here.
ADAPTIVE_STATE_SIZE = 14


def adaptive_observer_state(
    initial_estimate: tuple[float, ...], p0: float, initial_alpha: float
) -> np.ndarray:
    """z(0) = [xh(0) (6), Y(0) = 0 (6), P(0), rho-hat(0)] (SI)."""
    return np.array([*initial_estimate, *(0.0,) * 6, p0, initial_alpha])


@jit
def adaptive_observer_estimate(z: np.ndarray) -> tuple[tuple[float, ...], float, float]:
    """(xh (x, psi, delta, x', psi', delta'), alpha-hat [rad], P) of observer state ``z``."""
    return (z[0], z[1], z[2], z[3], z[4], z[5]), z[13], z[12]


@jit
def observer_rhs(
    obs: Any,
    z: np.ndarray,
    tau: float,
    y_start: tuple[float, float, float],
    y_rate: tuple[float, float, float],
    u: tuple[float, float],
    out: np.ndarray,
) -> None:
    """Right-hand side of (7) written out for S^-1 C^T = [l1 I; l2 I], K = k I, into ``out``.

    y(tau) = y_start + y_rate tau (the measurement, linear between two samples); u = (C_psi,
    C_delta) held.
    """
    obs = fields(obs)
    theta, k, l1, l2 = obs["theta"], obs["k"], obs["l1"], obs["l2"]
    y0, y1, y2 = y_start
    dy0, dy1, dy2 = y_rate
    u0, u1 = u
    psi_s, w_s, rho_s, d_rho = saturate(obs["bounds"], z[1], z[4], z[13])
    f1, f2, g11, g21, g32, df1, df2, dg11, dg21 = model_terms_and_alpha_terms(
        obs["model"], psi_s, w_s, rho_s
    )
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
    obs: Any,
    z: np.ndarray,
    interval: float,
    steps: int,
    y_prev: tuple[float, float, float],
    y: tuple[float, float, float],
    u: tuple[float, float],
) -> None:
    """Advance observer (7) in place over ``interval`` [s] in ``steps`` RK4 substeps.

    y goes linearly from the previous sample ``y_prev`` to this one ``y``; u = (C_psi,
    C_delta) is held. After each substep P is capped at p_max and alpha-hat projected on Theta.
    """
    obs = fields(obs)
    h = interval / steps
    dy = measurement_rates(interval, y_prev, y)
    alpha_bound = obs["bounds"]["alpha"]
    p_max = obs["p_max"]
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
        observer_rhs(obs, z, tau, y_prev, dy, u, k1)
        for j in range(n):
            stage[j] = z[j] + hh * k1[j]
        observer_rhs(obs, stage, tau + hh, y_prev, dy, u, k2)
        for j in range(n):
            stage[j] = z[j] + hh * k2[j]
        observer_rhs(obs, stage, tau + hh, y_prev, dy, u, k3)
        for j in range(n):
            stage[j] = z[j] + h * k3[j]
        observer_rhs(obs, stage, tau + h, y_prev, dy, u, k4)
        for j in range(n):
            z[j] = z[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        # Safeguards (see ObserverConfig): P in (0, p_max], alpha-hat projected on Theta.
        z[12] = min(z[12], p_max)
        z[13] = max(-alpha_bound, min(alpha_bound, z[13]))


# --------------------------------------------------------------------------------------------
# The baseline's Luenberger observer. ``lin``: baseline.LINEAR_OBSERVER (a_lc, b, l).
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
    lin: Any,
    x: np.ndarray,
    interval: float,
    steps: int,
    y_prev: tuple[float, float, float],
    y: tuple[float, float, float],
    u: tuple[float, float],
) -> None:
    """Advance the Luenberger observer in place, discretized like observer (7)."""
    lin = fields(lin)
    a_lc, b, l_gain = lin["a_lc"], lin["b"], lin["l"]
    h = interval / steps
    yp0, yp1, yp2 = y_prev
    dy0, dy1, dy2 = measurement_rates(interval, y_prev, y)
    u0, u1 = u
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
# The disturbance-aware observer: (7) with d(t) as oscillator states. ``dob``:
# disturbance_observer.DISTURBANCE_OBSERVER (model, bounds, theta, k, p_max, the innovation
# bound, the oscillators, L and A - L C). Its state z = [xi (DOB_STATES), Y (DOB_STATES), P,
# alpha-hat] is laid out here and only here: xi = [xh (6, state order), (d_j, d_j') per
# oscillator j]. A record has room for DOB_OSCILLATORS oscillators; the first n are used.
DOB_OSCILLATORS = 6
DOB_STATES = 6 + 2 * DOB_OSCILLATORS
DOB_Y = DOB_STATES  # Y starts here
DOB_GAIN = 2 * DOB_STATES  # P
DOB_ALPHA = DOB_GAIN + 1  # alpha-hat
DOB_STATE_SIZE = DOB_ALPHA + 1


def disturbance_observer_state(
    initial_estimate: tuple[float, ...], p0: float, initial_alpha: float
) -> np.ndarray:
    """z(0) = [xh(0), d = d' = 0, Y(0) = 0, P(0), alpha-hat(0)] (SI)."""
    z = np.zeros(DOB_STATE_SIZE)
    z[:6] = initial_estimate
    z[DOB_GAIN] = p0
    z[DOB_ALPHA] = initial_alpha
    return z


@jit
def disturbance_observer_estimate(z: np.ndarray) -> tuple[tuple[float, ...], float, float]:
    """(xh (x, psi, delta, x', psi', delta'), alpha-hat [rad], P) of observer state ``z``."""
    return (z[0], z[1], z[2], z[3], z[4], z[5]), z[DOB_ALPHA], z[DOB_GAIN]


@jit
def disturbance_observer_disturbances(dob: Any, z: np.ndarray) -> tuple[float, float, float]:
    """d-hat (x'' [m/s^2], psi'' [rad/s^2], delta'' [rad/s^2]): the oscillators by channel."""
    dob = fields(dob)
    d = np.zeros(3)
    for j in range(dob["n_oscillators"]):
        d[dob["channel"][j]] += z[6 + 2 * j]
    return d[0], d[1], d[2]


@jit
def disturbance_observer_rhs(
    dob: Any,
    z: np.ndarray,
    tau: float,
    y_start: tuple[float, float, float],
    y_rate: tuple[float, float, float],
    u: tuple[float, float],
    out: np.ndarray,
) -> None:
    """Right-hand side of the disturbance-aware observer into ``out`` (unscaled (7))::

        xi'     = A xi + [0; F + G u + E d; 0] - L sat(C x~) - theta Y P Y^T C^T K C x~
        Y'      = (A - L C) Y + [0; (dF/dalpha + dG/dalpha u) sigma'; 0]
        P'      = theta P (1 - P Y^T C^T C Y)
        alpha'  = -theta P Y^T C^T K C x~

    with C x~ = xh1 - y(tau), y(tau) = y_start + y_rate tau, u = (C_psi, C_delta) held; F, G
    through the prolongation at (xh, alpha-hat); oscillator j adds d_j to x2' of its channel
    (E) and d_j'' = -omega_j^2 d_j. sat clips C x~ at +-innovation_bound in the rows of x2 and
    of the oscillators (the positions take it whole).
    """
    dob = fields(dob)
    theta, k, bound = dob["theta"], dob["k"], dob["innovation_bound"]
    n_osc = dob["n_oscillators"]
    n = 6 + 2 * n_osc
    gain, sens = dob["gain"], dob["sensitivity"]
    psi_s, w_s, rho_s, d_rho = saturate(dob["bounds"], z[1], z[4], z[DOB_ALPHA])
    f1, f2, g11, g21, g32, df1, df2, dg11, dg21 = model_terms_and_alpha_terms(
        dob["model"], psi_s, w_s, rho_s
    )
    u0, u1 = u
    e0 = z[0] - (y_start[0] + y_rate[0] * tau)
    e1 = z[1] - (y_start[1] + y_rate[1] * tau)
    e2 = z[2] - (y_start[2] + y_rate[2] * tau)
    s0 = max(-bound, min(bound, e0))
    s1 = max(-bound, min(bound, e1))
    s2 = max(-bound, min(bound, e2))
    p = z[DOB_GAIN]
    y0, y1, y2 = z[DOB_Y], z[DOB_Y + 1], z[DOB_Y + 2]
    pq = p * k * (y0 * e0 + y1 * e1 + y2 * e2)  # P Y^T C^T K C x~
    # xi' = A xi + [0; F + G u + E d; 0]
    out[0], out[1], out[2] = z[3], z[4], z[5]
    out[3] = f1 + g11 * u0
    out[4] = f2 + g21 * u0
    out[5] = g32 * u1
    for j in range(n_osc):
        i = 6 + 2 * j
        out[3 + dob["channel"][j]] += z[i]
        out[i] = z[i + 1]
        out[i + 1] = -dob["omega2"][j] * z[i]
    for i in range(n):
        if i < 3:
            injection = gain[i, 0] * e0 + gain[i, 1] * e1 + gain[i, 2] * e2
        else:
            injection = gain[i, 0] * s0 + gain[i, 1] * s1 + gain[i, 2] * s2
        out[i] -= injection + theta * z[DOB_Y + i] * pq
    # Y' = (A - L C) Y + Phi
    for i in range(n):
        acc = 0.0
        for m in range(n):
            acc += sens[i, m] * z[DOB_Y + m]
        out[DOB_Y + i] = acc
    out[DOB_Y + 3] += (df1 + dg11 * u0) * d_rho
    out[DOB_Y + 4] += (df2 + dg21 * u0) * d_rho
    for i in range(n, DOB_STATES):  # unused oscillators stay put
        out[i] = 0.0
        out[DOB_Y + i] = 0.0
    out[DOB_GAIN] = theta * p * (1.0 - p * (y0 * y0 + y1 * y1 + y2 * y2))
    out[DOB_ALPHA] = -theta * pq


@jit
def disturbance_observer_integrate(
    dob: Any,
    z: np.ndarray,
    interval: float,
    steps: int,
    y_prev: tuple[float, float, float],
    y: tuple[float, float, float],
    u: tuple[float, float],
) -> None:
    """Advance the disturbance-aware observer in place, discretized like observer (7).

    y goes linearly from ``y_prev`` to ``y``; u is held. After each RK4 substep P is capped at
    p_max and alpha-hat projected on Theta, as in :func:`adaptive_observer_integrate`.
    """
    dob = fields(dob)
    h = interval / steps
    dy = measurement_rates(interval, y_prev, y)
    alpha_bound = dob["bounds"]["alpha"]
    p_max = dob["p_max"]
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
        disturbance_observer_rhs(dob, z, tau, y_prev, dy, u, k1)
        for j in range(n):
            stage[j] = z[j] + hh * k1[j]
        disturbance_observer_rhs(dob, stage, tau + hh, y_prev, dy, u, k2)
        for j in range(n):
            stage[j] = z[j] + hh * k2[j]
        disturbance_observer_rhs(dob, stage, tau + hh, y_prev, dy, u, k3)
        for j in range(n):
            stage[j] = z[j] + h * k3[j]
        disturbance_observer_rhs(dob, stage, tau + h, y_prev, dy, u, k4)
        for j in range(n):
            z[j] = z[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        z[DOB_GAIN] = min(z[DOB_GAIN], p_max)
        z[DOB_ALPHA] = max(-alpha_bound, min(alpha_bound, z[DOB_ALPHA]))


# --------------------------------------------------------------------------------------------
# References: trapezoidal moves (table: reference.MOVE). ``ref``: reference.REFERENCE.
# A reference sample is three (value, rate, acceleration) triples: x_r, psi_ref, delta_r.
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
def profile_sample(initial: float, moves: Any, time: float) -> tuple[float, float, float]:
    """(value, rate, acceleration) of ``initial`` plus the sum of ``moves`` at ``time`` [s]."""
    position, velocity, acceleration = initial, 0.0, 0.0
    for i in range(moves.shape[0]):
        move = moves[i]
        p, v, a = move_sample(
            move["start"], move["distance"], move["max_speed"], move["max_acceleration"], time
        )
        position += p
        velocity += v
        acceleration += a
    return position, velocity, acceleration


@jit
def psi_reference(ref: Any, alpha_hat: float) -> float:
    """psi_ref [rad]: equilibrium at alpha-hat clamped to +-alpha_limit, exact or eq. (18)."""
    ref = fields(ref)
    alpha = max(-ref["alpha_limit"], min(ref["alpha_limit"], alpha_hat))
    if ref["paper_mode"]:
        return paper_equilibrium_pitch(ref["model"], alpha)
    return equilibrium_pitch(ref["model"], alpha)


@jit
def reference_sample(
    ref: Any, x_moves: Any, delta_moves: Any, time: float, alpha_hat: float
) -> tuple[tuple[float, float, float], ...]:
    """((x_r, x_r', x_r''), (psi_ref, 0, 0), (delta_r, delta_r', delta_r'')) for the sample at
    ``time`` [s]: at ``time + ref["lead"]``, when the command computed now acts (the expected
    delay; 0: now)."""
    ref = fields(ref)
    time = time + ref["lead"]
    return (
        profile_sample(ref["x_initial"], x_moves, time),
        (psi_reference(ref, alpha_hat), 0.0, 0.0),
        profile_sample(ref["delta_initial"], delta_moves, time),
    )


# --------------------------------------------------------------------------------------------
# Control laws. ``ctrl``: control.SLIDING_MODE; ``lqr``: baseline.LQR; ``state`` in state
# order; ``ref`` a reference sample (three triples, above).
@jit
def reaching(s: float, k: float, epsilon: float, beta: float) -> float:
    """Boundary-layer reaching term k s / (|s| + eps) + beta s of (21)."""
    return k * s / (abs(s) + epsilon) + beta * s


@jit
def saturation_or_identity(value: float, bound: float, margin: float) -> tuple[float, float]:
    """(sigma(value), sigma') of :func:`smooth_saturation` with its knee ``margin`` x
    ``bound`` wide; the identity (1) when ``bound`` is 0 (that saturation is off)."""
    if bound <= 0.0:
        return value, 1.0
    return smooth_saturation(value, bound, margin * bound)


@jit
def robust_surface(
    ctrl: Any,
    e_x: float,
    e_v: float,
    e_psi: float,
    e_w: float,
    psi_ref: float,
    alpha: float,
    f1_error: float,
    f2_error: float,
    g11: float,
    g21: float,
) -> tuple[float, float, float, float]:
    """(s, D, den, -rho) of the robust coupled law: C_psi = -(reach(s) + D) / den.

    The coupled surface with its outer loop saturated twice (nested, smooth saturations
    sigma_B of :func:`saturation_or_identity`)::

        q   = sigma_V((c1/c2) e_x)                 V = speed_max [m/s]
        rho = sigma_L((c2/c3) (e_v + q))           L = lean bound [rad]
        s   = e_w + c3 (e_psi + rho)

    identical to the coupled s while both are inside their knees. L = min(lean_max,
    lean_fraction x lean_per_torque x U_spare), at least 1 mrad: U_spare = U - |f1 / g11| at
    (psi_ref, 0, alpha) is the torque left per wheel once the slope is held, and
    lean_per_torque = |b2| / a2 the lean one N m holds at rest (upright linearization); so
    the robot never leans further than the torque it has can bring back. s' = -reach(s) with
    s' = f2 + g21 C_psi - psi_ref'' + c3 e_w + rho' (c2 (f1 + g11 C_psi - x_r'') + c1 q' e_v)
    (the saturations' derivatives in the equivalent control) gives D and den = g21 +
    rho' c2 g11, kept at least ``gain_floor`` x |g21| with g21's sign: the coupled gain
    c2 g11 + g21 crosses zero at large lean (0.69 rad for poles -6, -7, -8), where the
    equivalent control would push the robot over. ``f1_error`` = f1 - x_r'', ``f2_error`` =
    f2 - psi_ref''.
    """
    c1, c2, c3 = ctrl["c1"], ctrl["c2"], ctrl["c3"]
    lean = 0.0  # off
    if ctrl["lean_fraction"] > 0.0:
        f1_rest, _, g11_rest, _, _ = model_terms(ctrl["model"], psi_ref, 0.0, alpha)
        spare = max(0.0, ctrl["torque_limit"] - abs(f1_rest / g11_rest))
        held = ctrl["lean_fraction"] * ctrl["lean_per_torque"] * spare
        lean = max(1e-3, min(ctrl["lean_max"], held))
    margin = ctrl["saturation_margin"]
    q, dq = saturation_or_identity((c1 / c2) * e_x, ctrl["speed_max"], margin)
    rho, drho = saturation_or_identity((c2 / c3) * (e_v + q), lean, margin)
    s = e_w + c3 * (e_psi + rho)
    drift = f2_error + c3 * e_w + drho * (c2 * f1_error + c1 * dq * e_v)
    gain = g21 + drho * c2 * g11
    if ctrl["gain_floor"] > 0.0:  # 0: no floor
        floor = ctrl["gain_floor"] * g21
        gain = min(gain, floor) if g21 < 0.0 else max(gain, floor)
    return s, drift, gain, -rho


@jit
def sliding_mode_command(
    ctrl: Any, state: Any, alpha_hat: float, ref: Any
) -> tuple[float, float, float, float, float]:
    """(C_psi, C_delta, s0, s1, s2) of the paper law (21)+(45), the coupled law or the robust
    coupled law (:func:`robust_surface`), unlimited.

    Sliding values: paper (S_x, S_psi, S_delta) of (19); coupled (s, S_delta, NaN); robust
    (s, S_delta, the lean it asks for, -rho [rad]).
    """
    ctrl = fields(ctrl)
    k, eps, beta, lam = ctrl["k"], ctrl["epsilon"], ctrl["beta"], ctrl["lam"]
    x, psi, delta = state[0], state[1], state[2]
    x_dot, psi_dot, delta_dot = state[3], state[4], state[5]
    (x_r, x_r_dot, x_r_ddot), (psi_r, psi_r_dot, psi_r_ddot), (d_r, d_r_dot, d_r_ddot) = ref
    psi_s, w_s, alpha_s, _ = saturate(ctrl["bounds"], psi, psi_dot, alpha_hat)
    f1, f2, g11, g21, g32 = model_terms(ctrl["model"], psi_s, w_s, alpha_s)
    # Yaw channel, eq. (19)-(21) row 3 (F3 = 0): both laws.
    e_d = d_r - delta
    e_d_dot = d_r_dot - delta_dot
    s_delta = lam * e_d + e_d_dot
    c_delta = (d_r_ddot + lam * e_d_dot + reaching(s_delta, k, eps, beta)) / g32
    if ctrl["paper"]:
        # Rows 1-2 of (21) through the generalized inverse (45): one torque, two channels.
        e_x = x_r - x
        e_x_dot = x_r_dot - x_dot
        s_x = lam * e_x + e_x_dot  # (19)
        v_x = x_r_ddot - f1 + lam * e_x_dot + reaching(s_x, k, eps, beta)
        e_p = psi_r - psi
        e_p_dot = psi_r_dot - psi_dot
        s_p = lam * e_p + e_p_dot
        v_p = psi_r_ddot - f2 + lam * e_p_dot + reaching(s_p, k, eps, beta)
        return v_x / (2.0 * g11) + v_p / (2.0 * g21), c_delta, s_x, s_p, s_delta
    # Coupled: s = c1 e_x + c2 e_x' + c3 e_psi + e_psi'; s' = -(reaching) solved for C_psi.
    c1, c2, c3 = ctrl["c1"], ctrl["c2"], ctrl["c3"]
    e_x = x - x_r
    e_v = x_dot - x_r_dot
    e_psi = psi - psi_r
    e_w = psi_dot - psi_r_dot
    if ctrl["robust"]:
        s, drift, gain, lean = robust_surface(
            ctrl, e_x, e_v, e_psi, e_w, psi_r, alpha_s, f1 - x_r_ddot, f2 - psi_r_ddot, g11, g21
        )
        return -(reaching(s, k, eps, beta) + drift) / gain, c_delta, s, s_delta, lean
    s = c1 * e_x + c2 * e_v + c3 * e_psi + e_w
    drift = c1 * e_v + c2 * (f1 - x_r_ddot) + c3 * e_w + f2 - psi_r_ddot
    c_psi = -(reaching(s, k, eps, beta) + drift) / (c2 * g11 + g21)
    return c_psi, c_delta, s, s_delta, math.nan


@jit
def lqr_command(lqr: Any, state: Any, ref: Any) -> tuple[float, float]:
    """(C_psi, C_delta) = -K (x-hat - x_ref), x_ref = (x_r, psi_ref, delta_r, their rates)."""
    lqr = fields(lqr)
    (x_r, x_r_dot, _), (psi_r, psi_r_dot, _), (d_r, d_r_dot, _) = ref
    target = (x_r, psi_r, d_r, x_r_dot, psi_r_dot, d_r_dot)  # state order
    gain = lqr["gain"]
    c_psi = 0.0
    c_delta = 0.0
    for j in range(6):
        e = state[j] - target[j]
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


@jit
def allocate_torques(
    c_psi: float, c_delta: float, torque_limit: float, balance_first: bool
) -> tuple[float, float, float, float, bool]:
    """(C_psi, C_delta, C_L, C_R, saturated) within +-limit [N m] per wheel.

    ``balance_first``: C_psi is clipped to +-limit first and C_delta to what is left,
    +-(limit - |C_psi|), so when both wheels saturate the pitch loop keeps its torque and only
    the yaw gives way; otherwise the per-wheel clip of :func:`limit_torques` (which drops
    pitch and yaw torque alike).
    """
    if not balance_first:
        return limit_torques(c_psi, c_delta, torque_limit)
    pitch = clip(c_psi, -torque_limit, torque_limit)
    room = torque_limit - abs(pitch)
    yaw = clip(c_delta, -room, room)
    saturated = (pitch != c_psi) or (yaw != c_delta)
    return pitch, yaw, pitch - yaw, pitch + yaw, saturated


# --------------------------------------------------------------------------------------------
# The fall rule of every simulation (the loop, the batch, sim_node, the metrics).
#: |psi| above this [rad] counts as a fall (the simulation stops there).
FALL_PITCH = 1.0


@jit
def fallen(pitch: float) -> bool:
    """True if the robot has fallen: |pitch| > FALL_PITCH [rad], or the pitch is not finite.

    The pitch alone decides: every other channel of eq. (1) reaches psi within one RK4 step
    (a non-finite torque enters psi'' through C_psi), so a broken state shows in psi.
    """
    return not abs(pitch) <= FALL_PITCH


@jit
def first_fall(pitches: np.ndarray) -> int:
    """Index of the first sample of ``pitches`` [rad] at which :func:`fallen`, or -1."""
    for i in range(pitches.shape[0]):
        if fallen(pitches[i]):
            return i
    return -1


# Last, once every kernel above is defined: compiled now unless the process deferred it.
if not compilation.deferred():
    compile_kernels()
