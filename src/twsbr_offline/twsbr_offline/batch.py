"""The offline closed loop for one robot or many at once (Monte Carlo), compiled.

:func:`simulate_batch` packs each scenario into arrays (the same vectors the classes hand to
:mod:`twsbr_core.kernels`) and runs the loop of :mod:`twsbr_core.loop` for all robots in
one compiled function, in parallel over robots (numba ``prange``). A single offline run is a
batch of one, so there is one implementation of the loop; the ROS nodes call the same kernels
one sample at a time, which is why the lockstep graph equals an offline run bit for bit.

Each robot has its own parameters, slope, disturbance, noise, law, rates and duration. Arrays
of different lengths (slope changes, disturbance terms, moves) are padded with entries that
contribute nothing: a slope change or a move at t = +inf, a disturbance of amplitude 0.
"""

from __future__ import annotations

import functools
import math
import time as wallclock
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from twsbr_core import kernels as kn
from twsbr_core.baseline import LinearObserver, LqrController
from twsbr_core.control import SlidingModeController
from twsbr_core.loop import COLUMNS, FALL_PITCH
from twsbr_core.models import make_model
from twsbr_core.observer import AdaptiveObserver
from twsbr_core.params import ConfigError
from twsbr_core.plant import Disturbance, MeasurementNoise
from twsbr_core.scenario import Scenario
from twsbr_core.timebase import NS_PER_S, period_ns

from .classloop import COMPILED_LAWS
from .simulation import SimulationResult

#: Time-series memory one chunk of robots may take [bytes] (the chunk shrinks to fit).
CHUNK_MEMORY_BYTES = 256 * 2**20
N_COLUMNS = len(COLUMNS)


@kn.njit(cache=True, parallel=True)
def _run_segment(
    k_stop: int,
    step_ns: np.ndarray,
    n_samples: np.ndarray,
    plant_mc: np.ndarray,
    plant_step: np.ndarray,
    slope_initial: np.ndarray,
    slope_changes: np.ndarray,
    disturbance: np.ndarray,
    noise: np.ndarray,
    law: np.ndarray,
    control_mc: np.ndarray,
    control_gains: np.ndarray,
    control_bounds: np.ndarray,
    surface: np.ndarray,
    lqr_gain: np.ndarray,
    observer_gains: np.ndarray,
    observer_bounds: np.ndarray,
    max_substep: np.ndarray,
    start_at_measurement: np.ndarray,
    a_lc: np.ndarray,
    b_lin: np.ndarray,
    l_lin: np.ndarray,
    psi_paper: np.ndarray,
    alpha_limit: np.ndarray,
    x_initial: np.ndarray,
    x_moves: np.ndarray,
    d_initial: np.ndarray,
    d_moves: np.ndarray,
    plant_state: np.ndarray,
    z: np.ndarray,
    x_lin: np.ndarray,
    held: np.ndarray,
    last_y: np.ndarray,
    observer_time: np.ndarray,
    k_next: np.ndarray,
    fell: np.ndarray,
    rows: np.ndarray,
) -> None:
    """Advance every robot to sample ``k_stop`` (or its end, or its fall); fill ``rows``."""
    for r in kn.prange(plant_state.shape[0]):
        ref = np.empty(9)
        k = k_next[r]
        stop = min(k_stop, n_samples[r])
        linear = law[r] == kn.LAW_LQR
        while k < stop and not fell[r]:
            t = (k * step_ns[r]) / NS_PER_S
            state = plant_state[r]
            y0 = state[0] + noise[r, k, 0]
            y1 = state[1] + noise[r, k, 1]
            y2 = state[2] + noise[r, k, 2]
            # Observer: the first sample only sets the time origin (SampledObserver.update).
            if k == 0 and start_at_measurement[r]:
                if linear:
                    x_lin[r, 0] = y0
                    x_lin[r, 1] = y1
                    x_lin[r, 2] = y2
                else:
                    z[r, 0] = y0
                    z[r, 1] = y1
                    z[r, 2] = y2
            if k > 0:
                interval = t - observer_time[r]
                if interval > 0:
                    steps = max(1, math.ceil(interval / max_substep[r] - 1e-9))
                    yp0, yp1, yp2 = last_y[r, 0], last_y[r, 1], last_y[r, 2]
                    u0, u1 = held[r, 0], held[r, 1]
                    if linear:
                        kn.linear_observer_integrate(
                            a_lc[r], b_lin[r], l_lin[r], x_lin[r], interval, steps,
                            yp0, yp1, yp2, y0, y1, y2, u0, u1,
                        )  # fmt: skip
                    else:
                        kn.adaptive_observer_integrate(
                            control_mc[r], observer_gains[r], observer_bounds[r], z[r],
                            interval, steps, yp0, yp1, yp2, y0, y1, y2, u0, u1,
                        )  # fmt: skip
            observer_time[r] = t
            last_y[r, 0] = y0
            last_y[r, 1] = y1
            last_y[r, 2] = y2
            if linear:
                estimate = x_lin[r, :6]
                alpha_hat = 0.0
                gain_p = math.nan
            else:
                estimate = z[r, :6]
                alpha_hat = z[r, 13]
                gain_p = z[r, 12]
            kn.reference_sample(
                control_mc[r], psi_paper[r], alpha_limit[r], x_initial[r], x_moves[r],
                d_initial[r], d_moves[r], t, alpha_hat, ref,
            )  # fmt: skip
            if linear:
                c_psi, c_delta = kn.lqr_command(lqr_gain[r], estimate, ref)
                s0, s1, s2 = math.nan, math.nan, math.nan
            else:
                c_psi, c_delta, s0, s1, s2 = kn.sliding_mode_command(
                    control_mc[r], control_gains[r], control_bounds[r], surface[r], law[r],
                    estimate, alpha_hat, ref,
                )  # fmt: skip
            c_psi, c_delta, c_left, c_right, _ = kn.limit_torques(
                c_psi, c_delta, control_gains[r, kn.CG_LIMIT]
            )
            held[r, 0] = c_psi
            held[r, 1] = c_delta
            row = rows[r, k]
            row[0] = t
            row[1:7] = state
            row[7] = kn.slope_at(slope_initial[r], slope_changes[r], t)
            row[8] = y0
            row[9] = y1
            row[10] = y2
            row[11:17] = estimate
            row[17] = alpha_hat
            row[18] = gain_p
            row[19:23] = ref[0:4]  # x_r, x_r', x_r'', psi_ref
            row[23:26] = ref[6:9]  # delta_r, delta_r', delta_r''
            row[26] = c_psi
            row[27] = c_delta
            row[28] = c_left
            row[29] = c_right
            row[30] = s0
            row[31] = s1
            row[32] = s2
            finite = True
            for i in range(6):
                finite = finite and math.isfinite(state[i])
            k += 1
            if abs(state[1]) > FALL_PITCH or not finite:
                fell[r] = True
                break
            t_next = (k * step_ns[r]) / NS_PER_S
            kn.plant_advance(
                plant_mc[r], state, t, t_next - t, c_left, c_right, plant_step[r],
                slope_initial[r], slope_changes[r], disturbance[r],
            )  # fmt: skip
        k_next[r] = k


# --------------------------------------------------------------------------------------------
# Packing scenarios into arrays.
@dataclass
class _Robot:
    """One scenario as the vectors the kernels take."""

    n_samples: int
    step_ns: int
    scalars: dict[str, float]
    vectors: dict[str, np.ndarray]
    ragged: dict[str, np.ndarray]  # (n, width) tables, padded per batch
    noise: np.ndarray


_RAGGED_PAD = {  # rows that contribute nothing, for padding (see module docstring)
    "slope_changes": (math.inf, 0.0, 0.0),
    "disturbance": (0.0, 0.0, 0.0, 0.0),
    "x_moves": (math.inf, 0.0, 1.0, 1.0),
    "d_moves": (math.inf, 0.0, 1.0, 1.0),
}


@functools.lru_cache(maxsize=64)
def _controller_vectors(scenario_key: tuple) -> dict[str, np.ndarray]:
    """Controller and observer design of one (model, parameters, configs): computed once."""
    control_model, robot, controller_cfg, observer_cfg = scenario_key
    model = make_model(control_model, robot)
    out: dict[str, np.ndarray] = {
        "control_mc": model.constants,
        "control_bounds": controller_cfg.bounds.as_array(),
        "observer_bounds": observer_cfg.bounds.as_array(),
        "surface": np.zeros(3),
        "lqr_gain": np.zeros((2, 6)),
        "a_lc": np.zeros((6, 6)),
        "b_lin": np.zeros((6, 2)),
        "l_lin": np.zeros((6, 3)),
        "observer_gains": np.zeros(5),
        "z": np.zeros(14),
        "x_lin": np.zeros(6),
    }
    if controller_cfg.law == "lqr":
        controller = LqrController(model, controller_cfg)
        observer = LinearObserver(model, observer_cfg)
        out["lqr_gain"] = controller.gain
        out["a_lc"], out["b_lin"], out["l_lin"] = observer.matrices
        out["x_lin"] = np.array(observer_cfg.initial_estimate)
        out["control_gains"] = np.array([0, 0, 0, 0, controller_cfg.torque_limit], dtype=float)
    else:
        controller = SlidingModeController(model, controller_cfg)
        observer = AdaptiveObserver(model, observer_cfg)
        out["surface"] = np.array(controller.surface)
        out["observer_gains"] = observer.gains
        out["z"] = observer.initial_state()
        out["control_gains"] = controller.gains
    return out


def _pack(scenario: Scenario) -> _Robot:
    step_ns = period_ns(scenario.control_rate)
    period = step_ns / NS_PER_S
    n_samples = int(math.floor(scenario.duration / period + 1e-9)) + 1
    key = (scenario.control_model, scenario.robot, scenario.controller, scenario.observer)
    design = _controller_vectors(key)
    plant_model = make_model(scenario.plant_model, scenario.true_robot)
    law = {"coupled": kn.LAW_COUPLED, "paper": kn.LAW_PAPER, "lqr": kn.LAW_LQR}
    noise = MeasurementNoise(scenario.noise_power, scenario.noise_seed).block(n_samples, period)
    return _Robot(
        n_samples=n_samples,
        step_ns=step_ns,
        scalars={
            "plant_step": scenario.plant_step,
            "slope_initial": scenario.slope.initial,
            "law": law[scenario.controller.law],
            "max_substep": scenario.observer.max_substep,
            "start_at_measurement": scenario.observer.start_at_measurement,
            "psi_paper": scenario.psi_reference == "paper",
            "alpha_limit": scenario.alpha_limit,
            "x_initial": scenario.x_reference.initial,
            "d_initial": scenario.delta_reference.initial,
        },
        vectors={
            "plant_mc": plant_model.constants,
            "plant_state": np.array(scenario.initial_state, dtype=float),
            **design,
        },
        ragged={
            "slope_changes": scenario.slope.changes_array(),
            "disturbance": Disturbance(scenario.disturbance).as_array(),
            "x_moves": scenario.x_reference.moves_array(),
            "d_moves": scenario.delta_reference.moves_array(),
        },
        noise=noise,
    )


_INT_SCALARS = ("law",)
_BOOL_SCALARS = ("psi_paper", "start_at_measurement")


class _Batch:
    """Robots stacked along axis 0, plus the loop state the kernel carries between segments."""

    def __init__(self, robots: Sequence[_Robot]) -> None:
        n = len(robots)
        self.n_samples = np.array([r.n_samples for r in robots], dtype=np.int64)
        self.step_ns = np.array([r.step_ns for r in robots], dtype=np.int64)
        k_max = int(self.n_samples.max())
        self.arrays: dict[str, np.ndarray] = {}
        for name in robots[0].scalars:
            dtype = np.int64 if name in _INT_SCALARS else bool if name in _BOOL_SCALARS else float
            self.arrays[name] = np.array([r.scalars[name] for r in robots], dtype=dtype)
        for name in robots[0].vectors:
            self.arrays[name] = np.ascontiguousarray(np.stack([r.vectors[name] for r in robots]))
        for name, pad in _RAGGED_PAD.items():
            width = max(1, max(r.ragged[name].shape[0] for r in robots))
            table = np.tile(np.array(pad, dtype=float), (n, width, 1))
            for i, robot in enumerate(robots):
                rows = robot.ragged[name]
                table[i, : rows.shape[0]] = rows
            self.arrays[name] = table
        self.noise = np.zeros((n, k_max, 3))
        for i, robot in enumerate(robots):
            self.noise[i, : robot.n_samples] = robot.noise
        self.held = np.zeros((n, 2))
        self.last_y = np.zeros((n, 3))
        self.observer_time = np.zeros(n)
        self.k_next = np.zeros(n, dtype=np.int64)
        self.fell = np.zeros(n, dtype=bool)
        self.rows = np.full((n, k_max, N_COLUMNS), np.nan)

    @property
    def k_max(self) -> int:
        return self.rows.shape[1]

    def run(self, k_stop: int) -> None:
        """Every robot up to sample ``k_stop`` (exclusive)."""
        a = self.arrays
        _run_segment(
            k_stop, self.step_ns, self.n_samples,
            a["plant_mc"], a["plant_step"], a["slope_initial"], a["slope_changes"],
            a["disturbance"], self.noise,
            a["law"], a["control_mc"], a["control_gains"], a["control_bounds"], a["surface"],
            a["lqr_gain"],
            a["observer_gains"], a["observer_bounds"], a["max_substep"],
            a["start_at_measurement"], a["a_lc"], a["b_lin"], a["l_lin"],
            a["psi_paper"], a["alpha_limit"], a["x_initial"], a["x_moves"], a["d_initial"],
            a["d_moves"],
            a["plant_state"], a["z"], a["x_lin"], self.held, self.last_y, self.observer_time,
            self.k_next, self.fell, self.rows,
        )  # fmt: skip

    def result(self, i: int, scenario: Scenario, wall_seconds: float) -> SimulationResult:
        """Robot ``i``'s time series (rows up to its last sample, or its fall)."""
        data = self.rows[i, : self.k_next[i]].copy()
        return SimulationResult(scenario, data, bool(self.fell[i]), wall_seconds)


def _chunk_length(scenarios: Sequence[Scenario], chunk_size: int) -> int:
    """Robots per chunk: at most ``chunk_size``, and the time series within the memory cap."""
    longest = max(s.duration * s.control_rate for s in scenarios) + 1
    per_robot = longest * N_COLUMNS * 8
    return max(1, min(chunk_size, int(CHUNK_MEMORY_BYTES // per_robot)))


def simulate_batch(
    scenarios: Sequence[Scenario],
    progress: Callable[[float], None] | None = None,
    chunk_size: int = 64,
    segments: int = 1,
) -> Iterator[SimulationResult]:
    """Run every scenario; yield their results in order.

    Robots are simulated together in chunks of up to ``chunk_size`` (in parallel over the
    machine's cores); each chunk runs in ``segments`` pieces so ``progress(fraction)`` can be
    called between them. A result's ``wall_seconds`` is its chunk's wall time divided by the
    chunk's size (the cost per robot).
    """
    laws = {s.controller.law for s in scenarios} - set(COMPILED_LAWS)
    if laws:
        raise ConfigError(f"control law(s) {sorted(laws)} cannot run in the compiled batch "
                          "engine: use twsbr_offline.classloop.run_scenarios")
    total = len(scenarios)
    if total == 0:
        return
    length = _chunk_length(scenarios, chunk_size)
    for first in range(0, total, length):
        chunk = scenarios[first : first + length]
        start = wallclock.perf_counter()
        batch = _Batch([_pack(s) for s in chunk])
        for j in range(1, segments + 1):
            batch.run(-(-batch.k_max * j // segments))
            if progress is not None:
                progress((first + len(chunk) * j / segments) / total)
        wall = (wallclock.perf_counter() - start) / len(chunk)
        for i, scenario in enumerate(chunk):
            yield batch.result(i, scenario, wall)
