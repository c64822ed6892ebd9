"""MPC benchmark: ProxQP solve times and iterations on representative runs, OSQP beside it.

Run from the repository root, under the machine's real-time lock::

    flock /tmp/twsbr-rt.lock .venv/bin/python bench/mpc.py --readme README.md

Runs (10 s each, 200 Hz, on the classes: twsbr_core.loop.ClosedLoop): start at rest leaning
0.3 rad, per-wheel limit 10 and 20 N m, command delay 0 and 15 ms (3 samples; a plant here
applies each command 3 samples late, the simulator has no delay model yet), a 0.2 rad slope
ramped in from 5 s to 6 s, measurement noise of 1e-3 rad std per sample on every channel.
Solvers, on the same condensed QP (twsbr_mpc.controller), warm-started:

* ProxQP (proxsuite's baseline build, dense, box constraints): what ships;
* ProxQP started from zero (no warm start): what the warm start saves;
* OSQP (A = I, no polishing, same tolerance), when ``osqp`` is installed (it is not a
  requirement: ``pip install osqp``).

Writes ``bench/mpc.json`` and, with ``--readme``, the block between ``<!-- bench-mpc:begin -->``
and ``<!-- bench-mpc:end -->`` (test/test_readme.py checks that it renders that JSON).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from twsbr_core.loop import (
    ClosedLoop,
    build_controller,
    build_observer,
    build_plant,
    build_reference,
)
from twsbr_core.plant import PlantSimulator
from twsbr_core.scenario import Scenario, load_scenario
from twsbr_mpc.controller import MpcController
from twsbr_offline.readme import write_section

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "mpc.json"
BEGIN, END = "<!-- bench-mpc:begin -->", "<!-- bench-mpc:end -->"
RATE_HZ = 200.0
DURATION_S = 10.0
#: Measurement noise power [SI^2 s]: variance power x rate = (1e-3)^2 per sample.
NOISE_POWER = 1e-6 / RATE_HZ
LIMITS_NM = (10.0, 20.0)
DELAYS_SAMPLES = (0, 3)


def representative(limit: float) -> Scenario:
    """0.3 rad at rest, ``limit`` N m per wheel, slope 0.2 rad from 5 s, noise (no moves)."""
    return load_scenario("paper_scenario_1", {
        "control.law": "mpc", "rate": RATE_HZ, "duration": DURATION_S,
        "initial_state": [0.0, 0.3, 0.0, 0.0, 0.0, 0.0], "control.torque_limit": limit,
        "observer.initial_estimate": [0.0] * 6, "observer.start_at_measurement": True,
        "slope.changes": [{"time": 5.0, "value": 0.2, "duration": 1.0}],
        "disturbance": [], "reference.x.moves": [], "reference.delta.moves": [],
        "noise.power": NOISE_POWER, "noise.seed": 3,
    })  # fmt: skip


class DelayedPlant(PlantSimulator):
    """The scenario's plant, each command applied ``samples`` control periods late (zero
    torque before the first one arrives)."""

    def __init__(self, plant: PlantSimulator, samples: int) -> None:
        self.__dict__.update(plant.__dict__)
        self._queue: deque[tuple[float, float]] = deque([(0.0, 0.0)] * samples)

    def advance(self, duration: float, c_left: float, c_right: float) -> None:
        self._queue.append((c_left, c_right))
        super().advance(duration, *self._queue.popleft())


class ColdMpc(MpcController):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, warm_start=False, **kwargs)


class OsqpMpc(MpcController):
    """The same QP solved by OSQP (A = I for the box), warm-started the same way."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        import osqp
        from scipy import sparse

        super().__init__(*args, **kwargs)
        n = self.problem.hessian.shape[0]
        limit = np.full(n, self.torque_limit)
        self._osqp = osqp.OSQP()
        self._osqp.setup(
            P=sparse.csc_matrix(np.triu(self.problem.hessian)), q=np.zeros(n),
            A=sparse.identity(n, format="csc"), l=-limit, u=limit, verbose=False,
            eps_abs=1e-6, eps_rel=0.0, warm_starting=True, polishing=False, max_iter=4000,
        )  # fmt: skip
        self.version = osqp.__version__

    def _solve(self, g: np.ndarray, warm: np.ndarray) -> tuple[np.ndarray, int, bool]:
        self._osqp.update(q=g)
        self._osqp.warm_start(x=warm)
        result = self._osqp.solve()
        return result.x, int(result.info.iter), result.info.status == "solved"


def run_solver(kind: type[MpcController]) -> dict[str, Any]:
    """Every representative run with controller class ``kind``: timings and outcome."""
    times, iterations, fell, samples, loop_wall = [], [], [], 0, 0.0
    fallbacks = 0
    for limit in LIMITS_NM:
        scenario = representative(limit)
        for delay in DELAYS_SAMPLES:
            base = build_controller(scenario)
            mpc = kind(base.model, base.config, base.period)
            plant = DelayedPlant(build_plant(scenario), delay)
            loop = ClosedLoop(plant, build_observer(scenario), build_reference(scenario), mpc,
                              scenario.control_rate, scenario.duration)
            start = time.perf_counter()
            rows = loop.run()
            loop_wall += time.perf_counter() - start
            did_fall = loop.fell
            stats = mpc.take_statistics()
            times.append(stats.solve_times)
            iterations.append(stats.iterations)
            fallbacks += stats.failures + stats.overruns
            fell.append(bool(did_fall))
            samples += len(rows)
    us = np.concatenate(times) * 1e6
    its = np.concatenate(iterations)
    return {
        "solves": int(len(us)), "solve_us_p50": float(np.percentile(us, 50)),
        "solve_us_p99": float(np.percentile(us, 99)), "solve_us_max": float(us.max()),
        "iterations_p50": float(np.median(its)), "iterations_max": int(its.max()),
        "loop_us_per_sample": loop_wall / samples * 1e6, "fell": fell, "fallbacks": fallbacks,
    }  # fmt: skip


def measure() -> dict[str, Any]:
    import proxsuite

    solvers: list[tuple[str, type[MpcController]]] = [
        (f"ProxQP {proxsuite.__version__} (baseline build, dense, box), warm-started",
         MpcController),
        (f"ProxQP {proxsuite.__version__}, started from zero", ColdMpc),
    ]  # fmt: skip
    try:
        import osqp

        solvers.append((f"OSQP {osqp.__version__} (A = I, no polishing), warm-started", OsqpMpc))
    except ImportError:
        print("osqp is not installed: no OSQP row", file=sys.stderr)
    run_solver(MpcController)  # load the kernels and the solver once
    out = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.1f} before",
        "runs": len(LIMITS_NM) * len(DELAYS_SAMPLES), "duration_s": DURATION_S,
        "rate_hz": RATE_HZ,
        "solvers": {},
    }
    for label, kind in solvers:
        out["solvers"][label] = run_solver(kind)
        print(label, json.dumps(out["solvers"][label]), flush=True)
    out["machine"] += f", {os.getloadavg()[0]:.1f} after"
    return out


def render(results: dict[str, Any]) -> str:
    """The README block (markers included) from ``bench/mpc.json``'s content."""
    lines = [
        BEGIN,
        "",
        "_Generated by `bench/mpc.py` (`flock /tmp/twsbr-rt.lock .venv/bin/python bench/mpc.py "
        "--readme README.md`); numbers from `bench/mpc.json`._",
        "",
        f"{results['runs']} runs of {results['duration_s']:g} s at {results['rate_hz']:g} Hz "
        "(ClosedLoop, on the classes): 0.3 rad at rest, "
        "10 and 20 N m per wheel, commands 0 and 15 ms late, a 0.2 rad slope from 5 s, "
        f"1e-3 rad noise; horizon 50; {results['machine']} (shared VM: other engineers' jobs "
        "ran, so the tail is preemption as much as the solver).",
        "",
        "| solver | solve p50 [us] | p99 [us] | max [us] | iterations p50 / max "
        "| whole loop per sample [us] | fell | LQR fallbacks |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, r in results["solvers"].items():
        fell = sum(r["fell"])
        lines.append(
            f"| {label} | {r['solve_us_p50']:.0f} | {r['solve_us_p99']:.0f} | "
            f"{r['solve_us_max']:.0f} | {r['iterations_p50']:.0f} / {r['iterations_max']} | "
            f"{r['loop_us_per_sample']:.0f} | {fell} of {len(r['fell'])} | {r['fallbacks']} |"
        )
    lines += ["", END]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--readme", type=Path, help="rewrite this README's bench-mpc block")
    args = parser.parse_args(argv)
    results = measure()
    RESULTS.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    block = render(results)
    print(block)
    if args.readme:
        write_section(args.readme, block, BEGIN, END)
    return 0


if __name__ == "__main__":
    sys.exit(main())
