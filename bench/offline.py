"""Offline-simulator benchmark: the core loop against a straightforward solve_ivp loop.

Run from the repository root::

    .venv/bin/python bench/offline.py

1. ``simulation.simulate`` on paper_scenario_1, 60 s simulated, control at 1 kHz.
2. The same closed loop written the obvious way: per control period, ``scipy.integrate.
   solve_ivp`` (RK45, rtol 1e-8, atol 1e-10) of the plant from t_k to t_{k+1} with the torques
   held, and of observer (7) over the same interval (the core's own right-hand sides:
   ``PlantModel.accelerations`` with the scenario's slope and disturbance, and
   ``kernels.observer_rhs``; the same reference generator and controller). If that would
   take more than ``BASELINE_BUDGET_S`` it runs the first ``BASELINE_SHORT_S`` only and
   extrapolates.
3. Prints the machine, both wall times, their ratio, the largest |x| difference between the
   two trajectories, and whether the targets (60 s simulated in <= 2 s wall, issue 2; in
   <= 1 s, issue 7) are met. The core time excludes numba's one-off compilation (cached on
   disk; the first run of a fresh checkout compiles for ~15 s), which is printed apart.
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
from dataclasses import dataclass

import numpy as np
import scipy
from scipy.integrate import solve_ivp

from twsbr_core import kernels
from twsbr_core.loop import (
    FALL_PITCH,
    build_controller,
    build_observer,
    build_plant,
    build_reference,
)
from twsbr_core.scenario import Scenario, load_scenario
from twsbr_core.timebase import period_ns, time_from_ns
from twsbr_offline.simulation import simulate

SCENARIO = "paper_scenario_1"
DURATION_S = 60.0
CONTROL_RATE_HZ = 1000.0
#: Targets of the core simulator [s wall] for DURATION_S simulated (issues 2 and 7).
TARGETS_WALL_S = (2.0, 1.0)
#: Longest the full baseline may take [s wall]; beyond, run BASELINE_SHORT_S and extrapolate.
BASELINE_BUDGET_S = 120.0
BASELINE_SHORT_S = 10.0
#: Simulated time [s] of the probe that estimates the baseline's cost.
PROBE_S = 0.5
RTOL, ATOL = 1e-8, 1e-10
#: The core run is repeated and the best wall time kept (less sensitive to other load).
CORE_REPEATS = 3


@dataclass
class BaselineRun:
    """Samples of the solve_ivp loop: times t [s] and true states (rows: x, psi, ...)."""

    t: np.ndarray
    states: np.ndarray
    wall_seconds: float
    fell: bool
    rhs_calls: int


def solve_ivp_loop(scenario: Scenario, duration: float) -> BaselineRun:
    """The closed loop of ``simulate`` with solve_ivp for plant and observer, up to ``duration``.

    Same order per sample as the core (measure, observer over the last interval, reference,
    control, plant over the next interval), same integer-nanosecond sample times.
    """
    start = time.perf_counter()
    plant = build_plant(scenario)
    observer = build_observer(scenario)
    reference = build_reference(scenario)
    controller = build_controller(scenario)
    step_ns = period_ns(scenario.control_rate)
    period = time_from_ns(step_ns)
    n_samples = int(math.floor(duration / period + 1e-9)) + 1
    accelerations = plant.model.accelerations  # eq. (1): F + G u + d
    slope, disturbance = plant.slope, plant.disturbance

    z = observer.initial_state()  # [xh (6), Y (6), P, alpha-hat]
    mc, gains, bounds = observer.model.constants, observer.gains, observer.config.bounds.as_array()
    state = np.array(plant.state, dtype=float)
    times = np.full(n_samples, np.nan)
    states = np.full((n_samples, 6), np.nan)
    control = (0.0, 0.0)
    y_prev: tuple[float, float, float] | None = None
    fell = False
    rhs_calls = 0
    k = 0
    for k in range(n_samples):
        t = time_from_ns(k * step_ns)
        plant.time, plant.state = t, state.tolist()
        y = plant.measure(period)
        if y_prev is not None:
            interval = t - time_from_ns((k - 1) * step_ns)
            dy = tuple((b - a) / interval for a, b in zip(y_prev, y))
            u0, u1 = control
            y0 = y_prev

            def observer_rhs(tau: float, zz: np.ndarray, y0=y0, dy=dy, u0=u0, u1=u1) -> list:
                out = np.empty(14)
                kernels.observer_rhs(mc, gains, bounds, zz, tau, *y0, *dy, u0, u1, out)
                return out

            sol = solve_ivp(observer_rhs, (0.0, interval), z, method="RK45", rtol=RTOL, atol=ATOL)
            rhs_calls += sol.nfev
            z = sol.y[:, -1]
        y_prev = y
        ref = reference.sample(t, float(z[13]))
        command = controller.compute(tuple(z[:6].tolist()), float(z[13]), ref)
        control = (command.c_psi, command.c_delta)
        times[k], states[k] = t, state
        if abs(state[1]) > FALL_PITCH or not np.isfinite(state).all():
            fell = True
            break
        t_next = time_from_ns((k + 1) * step_ns)
        c_psi, c_delta = command.c_psi, command.c_delta

        def plant_rhs(tt: float, s: np.ndarray, c_psi=c_psi, c_delta=c_delta) -> list:
            acc = accelerations(s.tolist(), slope(tt), c_psi, c_delta, disturbance(tt))
            return [s[3], s[4], s[5], acc[0], acc[1], acc[2]]

        sol = solve_ivp(plant_rhs, (t, t_next), state, method="RK45", rtol=RTOL, atol=ATOL)
        rhs_calls += sol.nfev
        state = sol.y[:, -1]
    return BaselineRun(
        times[: k + 1], states[: k + 1], time.perf_counter() - start, fell, rhs_calls
    )


def main() -> int:
    scenario = load_scenario(SCENARIO).with_overrides(
        control_rate=CONTROL_RATE_HZ, duration=DURATION_S
    )
    lines = [
        f"machine: {platform.platform()}; {platform.machine()}; "
        f"{platform.processor() or 'cpu n/a'}; cpu count {os.cpu_count()}; "
        f"load average {', '.join(f'{v:.2f}' for v in os.getloadavg())}",
        f"python {platform.python_version()} ({sys.executable}); numpy {np.__version__}; "
        f"scipy {scipy.__version__}",
        f"scenario {scenario.name}: {DURATION_S:g} s simulated, control {CONTROL_RATE_HZ:g} Hz, "
        f"plant RK4 step {scenario.plant_step:g} s, observer RK4 substep "
        f"<= {scenario.observer.max_substep:g} s",
    ]
    print("\n".join(lines), flush=True)

    wall = time.perf_counter()
    simulate(scenario.with_overrides(duration=0.01))  # compiles, or loads numba's disk cache
    print(
        f"kernels ready in {time.perf_counter() - wall:.2f} s (numba: "
        f"{'yes' if kernels.HAVE_NUMBA else 'no, plain Python'})",
        flush=True,
    )
    walls = []
    for _ in range(CORE_REPEATS):
        wall = time.perf_counter()
        core = simulate(scenario)
        walls.append(time.perf_counter() - wall)
    core_wall = min(walls)
    print(
        f"core simulate(): {core.sim_seconds:.3f} s simulated in {core_wall:.3f} s wall "
        f"(best of {CORE_REPEATS}: {', '.join(f'{w:.2f}' for w in walls)} s; "
        f"fell: {core.fell})",
        flush=True,
    )

    probe = solve_ivp_loop(scenario, PROBE_S)
    estimate = probe.wall_seconds * DURATION_S / PROBE_S
    if estimate <= BASELINE_BUDGET_S:
        baseline_duration, note = DURATION_S, "full run"
    else:
        baseline_duration = BASELINE_SHORT_S
        note = (
            f"probe of {PROBE_S:g} s predicts {estimate:.0f} s wall > "
            f"{BASELINE_BUDGET_S:g} s budget: ran the first {BASELINE_SHORT_S:g} s and "
            f"extrapolated x{DURATION_S / BASELINE_SHORT_S:g}"
        )
    baseline = solve_ivp_loop(scenario, baseline_duration)
    simulated = float(baseline.t[-1]) if len(baseline.t) else 0.0
    baseline_60 = baseline.wall_seconds * DURATION_S / max(simulated, 1e-9)

    # Same sample times by construction (integer ns); compare on the common window.
    n = min(len(baseline.t), len(core.data))
    if not np.array_equal(baseline.t[:n], core.column("t")[:n]):
        raise RuntimeError("sample times of the two loops differ")
    x_diff = np.abs(baseline.states[:n, 0] - core.column("x")[:n])
    psi_diff = np.abs(baseline.states[:n, 1] - core.column("psi")[:n])
    close = bool(np.nanmax(x_diff) < 1e-3)
    print(
        "\n".join(
            [
                f"solve_ivp baseline (RK45 rtol {RTOL:g} atol {ATOL:g}, plant + observer "
                "per period): "
                f"{simulated:.3f} s simulated in {baseline.wall_seconds:.2f} s wall, "
                f"{baseline.rhs_calls} RHS calls (fell: {baseline.fell}) [{note}]",
                f"baseline for {DURATION_S:g} s: {baseline_60:.1f} s wall"
                f"{' (extrapolated)' if baseline_duration < DURATION_S else ''}",
                f"trajectories over the first {float(core.column('t')[n - 1]):.3f} s: max |x diff| "
                f"{np.nanmax(x_diff):.3e} m, max |psi diff| {np.nanmax(psi_diff):.3e} rad "
                f"({'close' if close else 'NOT close'}, tolerance 1e-3 m)",
                f"ratio baseline / core: {baseline_60 / core_wall:.1f}x",
                *(
                    f"target: {DURATION_S:g} s simulated in <= {target:g} s wall: "
                    f"{'MET' if core_wall <= target else 'NOT MET'} ({core_wall:.3f} s)"
                    for target in TARGETS_WALL_S
                ),
            ]
        )
    )
    return 0 if close else 1


if __name__ == "__main__":
    sys.exit(main())
