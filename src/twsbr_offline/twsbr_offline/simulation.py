"""Offline runs of the closed loop of :mod:`twsbr_core.loop`: results, :func:`simulate` and
:func:`run_scenarios`."""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from twsbr_core.loop import COLUMNS, COMPILED_LAWS, ClosedLoop
from twsbr_core.scenario import Scenario


@dataclass
class SimulationResult:
    """Time series of one run: ``data[:, COLUMNS.index(name)]``, one row per control sample."""

    scenario: Scenario
    data: np.ndarray
    fell: bool
    wall_seconds: float

    def column(self, name: str) -> np.ndarray:
        return self.data[:, COLUMNS.index(name)]

    @property
    def sim_seconds(self) -> float:
        return float(self.data[-1, 0]) if len(self.data) else 0.0


def simulate(
    scenario: Scenario, progress: Callable[[float], None] | None = None
) -> SimulationResult:
    """Run ``scenario`` offline; ``progress(fraction)`` is called about 100 times.

    The loop of :mod:`twsbr_core.loop`, compiled: a batch of one robot
    (:func:`twsbr_offline.batch.simulate_batch`). A law outside
    :data:`~twsbr_core.loop.COMPILED_LAWS` (``mpc``: a QP solver called from Python, which
    compiled code cannot call) runs on the classes instead, one call per phase and sample as
    the ROS nodes do (:class:`~twsbr_core.loop.ClosedLoop`).
    """
    if scenario.controller.law not in COMPILED_LAWS:
        return _simulate_on_classes(scenario, progress)
    from .batch import simulate_batch  # batch builds on this module

    segments = 100 if progress is not None else 1
    return next(iter(simulate_batch([scenario], progress, chunk_size=1, segments=segments)))


def _simulate_on_classes(
    scenario: Scenario, progress: Callable[[float], None] | None
) -> SimulationResult:
    start = time.perf_counter()
    loop = ClosedLoop.from_scenario(scenario)
    every = max(1, loop.n_samples // 100)
    rows = []
    while not loop.done:
        rows.append(loop.step())
        if progress is not None and loop.k % every == 0 and not loop.done:
            progress(loop.k / loop.n_samples)
    if progress is not None:
        progress(1.0)  # the end of the run, a fall included (as the batch engine reports)
    data = np.array(rows).reshape(-1, len(COLUMNS))
    return SimulationResult(scenario, data, loop.fell, time.perf_counter() - start)


def run_scenarios(scenarios: Sequence[Scenario], processes: int = 2) -> list[SimulationResult]:
    """Every scenario through :func:`simulate`, in ``processes`` worker processes.

    For laws that only run on the classes (``mpc``), which the batch engine cannot spread
    over cores. Results come back in the order of ``scenarios``; each run is the same as
    alone (every run builds its own plant, observer and controller). ``processes`` 1 runs them
    in this process.
    """
    if isinstance(processes, bool) or not isinstance(processes, int) or processes < 1:
        raise ValueError(f"processes must be an integer >= 1, got {processes!r}")
    scenarios = list(scenarios)
    if processes == 1 or len(scenarios) <= 1:
        return [simulate(s) for s in scenarios]
    # spawn, not fork: the parent may hold threads (numba's pool, ROS) that fork would copy
    # in an undefined state.
    context = multiprocessing.get_context("spawn")
    with context.Pool(min(processes, len(scenarios))) as pool:
        return pool.map(simulate, scenarios, chunksize=1)
