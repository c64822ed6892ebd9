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

import os
import platform
import sys
import time
from dataclasses import dataclass

import numpy as np
import scipy
from scipy.integrate import solve_ivp

from twsbr_core import kernels
from twsbr_core.loop import COLUMNS, ClosedLoop, build_controller, build_plant, build_reference
from twsbr_core.models import make_model, merge_torques
from twsbr_core.observer import AdaptiveObserver
from twsbr_core.plant import PlantSimulator
from twsbr_core.scenario import Scenario, load_scenario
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


class SolveIvpPlant(PlantSimulator):
    """The scenario's plant (model, slope, disturbance, noise), integrated by solve_ivp from
    one sample to the next instead of fixed-step RK4 (``PlantModel.accelerations``: eq. (1))."""

    rhs_calls = 0

    def advance(self, duration: float, c_left: float, c_right: float) -> None:
        if duration <= 0:
            return  # (the constructor's kernel load)
        accelerations, slope, disturbance = self.model.accelerations, self.slope, self.disturbance
        c_psi, c_delta = merge_torques(c_left, c_right)

        def rhs(tt: float, s: np.ndarray) -> list:
            acc = accelerations(s.tolist(), slope(tt), c_psi, c_delta, disturbance(tt))
            return [s[3], s[4], s[5], acc[0], acc[1], acc[2]]

        t0 = self.time
        sol = solve_ivp(rhs, (t0, t0 + duration), self.state, rtol=RTOL, atol=ATOL)
        self.rhs_calls += sol.nfev
        self.state = sol.y[:, -1]
        self.time = t0 + duration


class SolveIvpObserver(AdaptiveObserver):
    """Observer (7) with its right-hand side (``kernels.observer_rhs``) integrated by solve_ivp
    over each interval (no P cap, no projection: the bare ODE)."""

    rhs_calls = 0

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)
        self.rhs_calls = 0  # the solves of the kernel load in the constructor do not count

    def _integrate(self, interval, steps, y_prev, y, control):  # noqa: ANN001, ANN202
        del steps
        y_rate = kernels.measurement_rates(interval, y_prev, y)
        gains = self.gains

        def rhs(tau: float, z: np.ndarray) -> np.ndarray:
            out = np.empty(z.shape[0])
            kernels.observer_rhs(gains, z, tau, y_prev, y_rate, control, out)
            return out

        sol = solve_ivp(rhs, (0.0, interval), self._z, method="RK45", rtol=RTOL, atol=ATOL)
        self.rhs_calls += sol.nfev
        self._z = np.ascontiguousarray(sol.y[:, -1])


def solve_ivp_loop(scenario: Scenario, duration: float) -> BaselineRun:
    """The closed loop of ``simulate`` with solve_ivp for plant and observer, up to ``duration``.

    :class:`twsbr_core.loop.ClosedLoop` itself (same phases, same integer-nanosecond sample
    times, the same reference generator and controller), on the two solve_ivp parts above.
    """
    start = time.perf_counter()
    scenario = scenario.with_overrides(duration=duration)
    plant = build_plant(scenario, SolveIvpPlant)
    observer = SolveIvpObserver(
        make_model(scenario.control_model, scenario.robot), scenario.observer
    )
    loop = ClosedLoop(
        plant,
        observer,
        build_reference(scenario),
        build_controller(scenario),
        scenario.control_rate,
        scenario.duration,
    )
    rows = loop.run()
    states = rows[
        :, [COLUMNS.index(c) for c in ("x", "psi", "delta", "x_dot", "psi_dot", "delta_dot")]
    ]
    return BaselineRun(
        rows[:, COLUMNS.index("t")],
        states,
        time.perf_counter() - start,
        loop.fell,
        plant.rhs_calls + observer.rhs_calls,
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
