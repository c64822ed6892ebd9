"""Batch (Monte Carlo) throughput: N robots of 60 s each, N = 1, 100, 1000.

Run from the repository root::

    .venv/bin/python bench/batch.py [--sizes 1 100 1000]

Each robot is paper_scenario_1 (60 s, control 200 Hz, plant RK4 step 0.5 ms) with its own
body mass and inertia (+-20 %, seeded), so no two robots are alike. Prints, per N, the wall
time, robots per second, the speed-up per robot against N = 1 measured in the same run, and
whether the target (1000 robots x 60 s in <= 60 s wall on this machine) is met. numba's
one-off compilation is done (or loaded from its disk cache) before timing and printed apart.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time

import numpy as np

from twsbr_core import kernels
from twsbr_core.scenario import Scenario, load_scenario
from twsbr_offline.batch import simulate_batch

SCENARIO = "paper_scenario_1"
DURATION_S = 60.0
TARGET_N, TARGET_WALL_S = 1000, 60.0
SEED = 7


def robots(n: int) -> list[Scenario]:
    """``n`` copies of the scenario, each with its own body mass and inertia (+-20 %)."""
    base = load_scenario(SCENARIO).with_overrides(duration=DURATION_S)
    rng = np.random.default_rng(SEED)
    factors = rng.uniform(0.8, 1.2, (n, 2))
    return [
        dataclasses.replace(base, mismatch={"M_p": float(a), "J_p": float(b)}) for a, b in factors
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 100, 1000])
    args = parser.parse_args(argv)
    print(
        f"machine: {platform.platform()}; cpu count {os.cpu_count()}; load average "
        f"{', '.join(f'{v:.2f}' for v in os.getloadavg())}\n"
        f"python {platform.python_version()}; numpy {np.__version__}; numba "
        f"{'yes' if kernels.HAVE_NUMBA else 'no (plain Python)'}; threads "
        f"{_threads()}",
        flush=True,
    )
    wall = time.perf_counter()
    list(simulate_batch(robots(2)[:2], chunk_size=2))  # compile, or load the disk cache
    print(f"kernels ready in {time.perf_counter() - wall:.2f} s", flush=True)
    per_robot_single = None
    fell_total = 0
    for n in args.sizes:
        scenarios = robots(n)
        start = time.perf_counter()
        fell = sum(result.fell for result in simulate_batch(scenarios))
        wall = time.perf_counter() - start
        per_robot = wall / n
        per_robot_single = per_robot_single or (per_robot if n == 1 else None)
        speedup = f"{per_robot_single / per_robot:.2f}x" if per_robot_single else "n/a"
        fell_total += fell
        print(
            f"N = {n:5d}: {n * DURATION_S:8.0f} s simulated in {wall:7.2f} s wall, "
            f"{n / wall:7.1f} robots/s, {per_robot * 1e3:7.1f} ms per robot, "
            f"per-robot speed-up vs N = 1: {speedup}; fell: {fell}",
            flush=True,
        )
        if n == TARGET_N:
            verdict = "MET" if wall <= TARGET_WALL_S else "NOT MET"
            print(
                f"target: {TARGET_N} x {DURATION_S:g} s in <= {TARGET_WALL_S:g} s wall: "
                f"{verdict} ({wall:.1f} s)"
            )
    return 0


def _threads() -> str:
    try:
        import numba

        return str(numba.get_num_threads())
    except ImportError:
        return "1"


if __name__ == "__main__":
    sys.exit(main())
