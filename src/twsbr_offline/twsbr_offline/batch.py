"""The offline closed loop for one robot or many at once (Monte Carlo), compiled.

:func:`simulate_batch` builds each scenario's parts with the builders of :mod:`twsbr_core.loop`
(the classes the ROS nodes run), packs their records into one :data:`~twsbr_core.loop.ROBOT`
record per robot, and runs the loop's compiled step (:func:`twsbr_core.loop.run_compiled`) for
all robots in one compiled function, in parallel over robots (numba ``prange``). A single
offline run is a batch of one, so there is one implementation of the loop; the ROS nodes call
the same kernels one sample at a time, which is why the lockstep graph equals an offline run
bit for bit.

Each robot has its own parameters, slope, disturbance, noise, law, rates and duration. Tables
of different lengths (slope changes, disturbance terms, moves) are padded with rows that
contribute nothing: a slope change or a move at t = +inf, a disturbance of amplitude 0.
"""

from __future__ import annotations

import functools
import math
import time as wallclock
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from twsbr_core import kernels as kn
from twsbr_core.devices import NOISE_COLUMNS
from twsbr_core.loop import (
    COLUMNS,
    COMPILED_LAWS,
    ClosedLoop,
    CompiledRobot,
    RobotTables,
    build_controller,
    build_observer,
    build_plant,
    build_reference,
    run_compiled,
)
from twsbr_core.params import ConfigError
from twsbr_core.plant import SINUSOID, SLOPE_CHANGE
from twsbr_core.reference import MOVE
from twsbr_core.scenario import Scenario
from twsbr_core.timebase import sample_count

from .simulation import SimulationResult

#: Time-series memory one chunk of robots may take [bytes] (the chunk shrinks to fit).
CHUNK_MEMORY_BYTES = 256 * 2**20
N_COLUMNS = len(COLUMNS)


@kn.jit(parallel=True)
def _run_segment(
    k_stop: int, robots: Any, tables: RobotTables, noise: np.ndarray, rows: np.ndarray
) -> None:
    """Advance every robot to sample ``k_stop`` (or its end, or its fall); fill ``rows``."""
    for r in kn.prange(robots.shape[0]):
        robot_tables = RobotTables(
            tables.slope_changes[r], tables.disturbance[r], tables.x_moves[r], tables.delta_moves[r]
        )
        run_compiled(k_stop, robots[r], robot_tables, noise[r], rows[r])


# --------------------------------------------------------------------------------------------
# Packing scenarios into records.
#: Rows that contribute nothing, to pad each table to the longest of the batch.
_INERT_ROWS = RobotTables(
    slope_changes=kn.record(SLOPE_CHANGE, time=math.inf, value=0.0, duration=0.0),
    disturbance=kn.record(SINUSOID, channel=0, amplitude=0.0, frequency=0.0, phase=0.0),
    x_moves=kn.record(MOVE, start=math.inf, distance=0.0, max_speed=1.0, max_acceleration=1.0),
    delta_moves=kn.record(MOVE, start=math.inf, distance=0.0, max_speed=1.0, max_acceleration=1.0),
)


@functools.lru_cache(maxsize=64)
def _design(
    control_model: str, robot: Any, controller: Any, observer: Any, disturbance_model: Any
) -> tuple[Any, Any]:
    """(observer, controller) of every scenario with these fields, designed once (a Monte
    Carlo set shares one design); the batch only reads their initial records."""
    scenario = Scenario(
        name="design",
        duration=0.0,
        control_model=control_model,
        robot=robot,
        controller=controller,
        observer=observer,
        disturbance_model=disturbance_model,
    )
    return build_observer(scenario), build_controller(scenario)


def _pack(scenario: Scenario) -> CompiledRobot:
    """``scenario``'s loop (its own plant and reference, the shared design), compiled."""
    observer, controller = _design(
        scenario.control_model,
        scenario.robot,
        scenario.controller,
        scenario.observer,
        scenario.disturbance_model,
    )
    loop = ClosedLoop(
        build_plant(scenario),
        observer,
        build_reference(scenario),
        controller,
        scenario.control_rate,
        scenario.duration,
    )
    return loop.compiled()


def _padded(tables: Sequence[np.ndarray], inert: np.ndarray) -> np.ndarray:
    """Tables of one kind stacked (robots, rows), each padded with ``inert`` rows."""
    out = np.full((len(tables), max(1, max(len(t) for t in tables))), inert, dtype=inert.dtype)
    for i, table in enumerate(tables):
        out[i, : len(table)] = table
    return out


class _Batch:
    """Robots stacked along axis 0: their ROBOT records (the loop's state lives there between
    segments), padded tables, noise draws and time series."""

    def __init__(self, robots: Sequence[CompiledRobot]) -> None:
        n = len(robots)
        self.robots = kn.stack(r.record for r in robots)
        k_max = int(self.robots["n_samples"].max())
        self.tables = RobotTables(
            *(
                _padded([getattr(r.tables, name) for r in robots], getattr(_INERT_ROWS, name))
                for name in RobotTables._fields
            )
        )
        self.noise = np.zeros((n, k_max, NOISE_COLUMNS))
        for i, robot in enumerate(robots):
            self.noise[i, : len(robot.noise)] = robot.noise
        self.rows = np.full((n, k_max, N_COLUMNS), np.nan)

    @property
    def k_max(self) -> int:
        return self.rows.shape[1]

    def run(self, k_stop: int) -> None:
        """Every robot up to sample ``k_stop`` (exclusive)."""
        _run_segment(k_stop, self.robots, self.tables, self.noise, self.rows)

    def result(self, i: int, scenario: Scenario, wall_seconds: float) -> SimulationResult:
        """Robot ``i``'s time series (rows up to its last sample, or its fall)."""
        robot = self.robots[i]
        data = self.rows[i, : robot["k"]].copy()
        return SimulationResult(scenario, data, bool(robot["fell"]), wall_seconds)


def _chunk_length(scenarios: Sequence[Scenario], chunk_size: int) -> int:
    """Robots per chunk: at most ``chunk_size``, and the time series within the memory cap."""
    longest = max(sample_count(s.duration, s.control_rate) for s in scenarios)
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
                          "engine: use twsbr_offline.simulation.run_scenarios")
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
