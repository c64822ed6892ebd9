"""Offline runs on the classes the ROS nodes run, for the laws the compiled loop cannot run.

The compiled loop (:mod:`twsbr_offline.batch`) runs the laws that are kernels
(:data:`COMPILED_LAWS`). The constrained MPC (``control.law: mpc``, package ``twsbr_mpc``)
solves a QP per sample in C++ (ProxQP) called from Python, which numba cannot call from
compiled code, so its runs take the loop of :mod:`twsbr_core.loop`'s docstring on the classes
(:func:`~twsbr_core.loop.build_plant`, ``build_observer``, ``build_reference``,
``build_controller``), one Python call per phase and sample, exactly as the ROS nodes do in
lockstep. :func:`run_scenarios` spreads many such runs over processes.

Note: this is the smallest class-level loop the MPC needs on ``next`` before the ``kernels``
branch lands ``twsbr_core.loop.ClosedLoop``; then :func:`class_loop` becomes
``ClosedLoop.from_scenario(scenario).run()`` (the same phases, same floats: that loop's own
test checks it against the compiled one).
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from twsbr_core.loop import (
    COLUMNS,
    FALL_PITCH,
    build_controller,
    build_observer,
    build_plant,
    build_reference,
    sample_row,
)
from twsbr_core.plant import PlantSimulator
from twsbr_core.scenario import Scenario
from twsbr_core.timebase import period_ns, time_from_ns

from .simulation import SimulationResult

#: Laws the compiled loop runs (kernels); any other law runs here.
COMPILED_LAWS = ("coupled", "paper", "lqr")


def class_loop(
    scenario: Scenario,
    progress: Callable[[float], None] | None = None,
    plant: PlantSimulator | None = None,
    controller: Any = None,
) -> tuple[np.ndarray, bool]:
    """(rows in :data:`~twsbr_core.loop.COLUMNS` order, fell) of ``scenario`` on the classes.

    ``progress(fraction)`` is called about 100 times. ``plant`` replaces the scenario's
    simulated robot (anything with ``time``, ``state``, ``alpha``, ``measure(period)`` and
    ``advance(duration, c_left, c_right)``, e.g. one with an actuator delay), ``controller``
    its law (anything with ``compute(state, alpha_hat, reference) -> Command``).
    """
    plant = plant if plant is not None else build_plant(scenario)
    observer = build_observer(scenario)
    reference = build_reference(scenario)
    controller = controller if controller is not None else build_controller(scenario)
    step_ns = period_ns(scenario.control_rate)
    period = time_from_ns(step_ns)
    n_samples = int(math.floor(scenario.duration / period + 1e-9)) + 1
    every = max(1, n_samples // 100)
    rows = np.full((n_samples, len(COLUMNS)), np.nan)
    control = (0.0, 0.0)  # u_{k-1} = (C_psi, C_delta), zero before the first sample
    fell = False
    k = 0
    for k in range(n_samples):
        t = time_from_ns(k * step_ns)
        plant.time = t
        y = plant.measure(period)
        estimate = observer.update(t, y, control)
        ref = reference.sample(t, estimate.alpha)
        command = controller.compute(estimate.state, estimate.alpha, ref)
        control = (command.c_psi, command.c_delta)
        state = plant.state
        rows[k] = sample_row(t, state, plant.alpha, y, estimate, ref, command)
        if abs(state[1]) > FALL_PITCH or not all(math.isfinite(v) for v in state):
            fell = True
            break
        plant.advance(time_from_ns((k + 1) * step_ns) - t, command.c_left, command.c_right)
        if progress is not None and (k + 1) % every == 0:
            progress((k + 1) / n_samples)
    return rows[: k + 1], fell


def simulate_classes(
    scenario: Scenario, progress: Callable[[float], None] | None = None
) -> SimulationResult:
    """One run of ``scenario`` through :func:`class_loop`, as :func:`~.simulation.simulate`
    returns it (``simulate`` calls this for a law outside :data:`COMPILED_LAWS`)."""
    start = time.perf_counter()
    rows, fell = class_loop(scenario, progress)
    return SimulationResult(scenario, rows, fell, time.perf_counter() - start)


def run_scenarios(scenarios: Sequence[Scenario], processes: int = 2) -> list[SimulationResult]:
    """Every scenario through :func:`simulate_classes`, in ``processes`` worker processes.

    Results come back in the order of ``scenarios``; each run is the same as alone (no state
    is shared between runs: every run builds its own plant, observer and controller).
    ``processes`` 1 runs them in this process.
    """
    if processes < 1:
        raise ValueError(f"processes must be >= 1, got {processes!r}")
    scenarios = list(scenarios)
    if processes == 1 or len(scenarios) <= 1:
        return [simulate_classes(s) for s in scenarios]
    # spawn, not fork: the parent may hold threads (numba's pool, ROS) that fork would copy
    # in an undefined state.
    context = multiprocessing.get_context("spawn")
    with context.Pool(min(processes, len(scenarios))) as pool:
        return pool.map(simulate_classes, scenarios, chunksize=1)
