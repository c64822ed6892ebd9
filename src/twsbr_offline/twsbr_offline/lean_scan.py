"""How close each law comes to the physical limit: the largest lean at rest it balances from.

The physical limit (:mod:`twsbr_offline.physical_limit`) is the largest lean at rest that any
torque within the per-wheel limit U recovers. A law's counterpart (:func:`law_limit`): the
largest psi0 on a grid of :data:`STEP_RAD` such that the law balances (no fall, |psi| <= 1 rad
at every sample, :func:`twsbr_core.kernels.fallen`) from every grid lean 0 < psi <= psi0, in a
run of :data:`DURATION_S` at rest (:func:`at_rest`: flat ground, no disturbance or noise, hold
x = 0, the observer started at the first measurement with zero velocities, the controller told
U, true parameters = nominal). The scan goes up the grid and stops at the first fall.

``python -m twsbr_offline.lean_scan`` runs the scans (the MPC's runs on the classes, spread
over 2 processes: a few minutes) and writes :data:`RESULTS`; with ``--readme README.md`` it
also rewrites the block between :data:`BEGIN` and :data:`END`, the physical limit computed
afresh beside the committed scans (test/test_readme.py checks the block).

Only without a command delay: the simulator has no actuator delay yet (issue 11 item 1), so
the delayed rows show the physical limit alone.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from twsbr_core.loop import COMPILED_LAWS
from twsbr_core.scenario import Scenario, load_scenario

from .batch import simulate_batch
from .physical_limit import PhysicalLimit, physical_limits
from .readme import write_section
from .simulation import run_scenarios

#: Grid of the scan [rad].
STEP_RAD = 0.01
#: Length of each run [s] (the envelope's).
DURATION_S = 10.0
#: Control rate [Hz].
RATE_HZ = 200.0
#: Per-wheel torque limits [N m] and delays [s] of the table (the envelope's axes).
TORQUE_LIMITS_NM = (10.0, 20.0, 50.0, 100.0)
DELAYS_S = (0.0, 0.005, 0.010, 0.015)
#: M_p and J_p scale factors of the physical-limit columns.
MASS_FACTORS = (0.8, 1.0, 1.2)
#: Laws scanned, in the table's column order.
LAWS = ("paper", "coupled", "lqr", "mpc")
#: Grid leans run together (one compiled batch, or one pool of processes for the MPC; the
#: leans above a fall in the same chunk are run for nothing, and fall fast).
CHUNK = 10
RESULTS = Path(__file__).resolve().parents[3] / "docs" / "lean_scan.json"
BEGIN, END = "<!-- lean-scan:begin -->", "<!-- lean-scan:end -->"


def at_rest(law: str, psi0: float, torque_limit: float, duration: float = DURATION_S) -> Scenario:
    """Paper scenario 1's robot at rest leaning ``psi0`` [rad] with per-wheel limit
    ``torque_limit`` [N m]: no slope, disturbance, noise or moves; observer from the first
    measurement with zero velocity estimates."""
    return load_scenario("paper_scenario_1", {
        "control.law": law, "rate": RATE_HZ, "duration": duration,
        "initial_state": [0.0, psi0, 0.0, 0.0, 0.0, 0.0], "control.torque_limit": torque_limit,
        "observer.initial_estimate": [0.0] * 6, "observer.start_at_measurement": True,
        "slope.changes": [], "disturbance": [], "reference.x.moves": [],
        "reference.delta.moves": [], "noise.power": 0.0,
    })  # fmt: skip


def _falls(scenarios: list[Scenario], processes: int) -> list[bool]:
    if scenarios[0].controller.law in COMPILED_LAWS:
        return [r.fell for r in simulate_batch(scenarios, chunk_size=len(scenarios))]
    return [r.fell for r in run_scenarios(scenarios, processes)]


def law_limit(
    law: str, torque_limit: float, duration: float = DURATION_S, processes: int = 2
) -> float:
    """The largest grid lean [rad] up to which ``law`` balances from every grid lean (module
    docstring); 1.0 when it balances up to the fall threshold, 0.0 when it falls from the
    first grid lean."""
    n = round(1.0 / STEP_RAD)
    for first in range(1, n + 1, CHUNK):
        indices = range(first, min(first + CHUNK, n + 1))
        leans = [round(i * STEP_RAD, 10) for i in indices]
        falls = _falls([at_rest(law, psi, torque_limit, duration) for psi in leans], processes)
        if any(falls):
            return round((first + falls.index(True) - 1) * STEP_RAD, 10)
    return 1.0


def measure(processes: int = 2) -> dict[str, Any]:
    """Every law at every torque limit (no delay): ``{"laws": {law: {U: lean}}, ...}``."""
    laws: dict[str, dict[str, float]] = {}
    for law in LAWS:
        laws[law] = {}
        for limit in TORQUE_LIMITS_NM:
            laws[law][f"{limit:g}"] = law_limit(law, limit, processes=processes)
            print(law, limit, laws[law][f"{limit:g}"], file=sys.stderr, flush=True)
    return {"step_rad": STEP_RAD, "duration_s": DURATION_S, "rate_hz": RATE_HZ, "laws": laws}


def render(scans: dict[str, Any], limits: Sequence[PhysicalLimit] | None = None) -> str:
    """The README block (markers included): the physical limit (computed now unless given)
    beside the scans of ``scans`` (:data:`RESULTS`' content)."""
    if limits is None:
        limits = physical_limits(TORQUE_LIMITS_NM, DELAYS_S, MASS_FACTORS)
    by_key = {(r.mass_factor, r.torque_limit, r.delay): r for r in limits}
    laws = scans["laws"]
    modes = ", ".join(
        f"{by_key[(m, TORQUE_LIMITS_NM[0], 0.0)].unstable_mode:.2f}" for m in MASS_FACTORS
    )
    lines = [
        BEGIN,
        "",
        "_Generated by `python -m twsbr_offline.lean_scan --readme README.md` (physical limit "
        "computed, law columns from `docs/lean_scan.json`)._",
        "",
        "Largest lean at rest [rad] recovered with per-wheel limit U after a torque-free delay "
        "d; M_p, J_p = Table 1 x m. Linear: the null-controllable bound |b2| U / a2 "
        f"exp(-lambda d) (lambda = {modes} 1/s for m = "
        f"{' / '.join(f'{m:g}' for m in MASS_FACTORS)}). Nonlinear: eq. (1), bang-bang "
        "bisection (capped at the fall threshold, 1 rad). Laws (m = 1, d = 0 only: no "
        "actuator delay model yet): the largest lean of a "
        f"{scans['step_rad']:g} rad scan up to which every lean balances "
        f"({scans['duration_s']:g} s runs, observer from the first measurement).",
        "",
        "| U [N m] | d [ms] | linear, m = 1 | nonlinear, m = "
        + " / ".join(f"{m:g}" for m in MASS_FACTORS)
        + " | " + " | ".join(laws) + " |",
        "|---|---|---|---|" + "---|" * len(laws),
    ]
    for limit in TORQUE_LIMITS_NM:
        for delay in DELAYS_S:
            nominal = by_key[(1.0, limit, delay)]
            nonlinear = " / ".join(
                f"{by_key[(m, limit, delay)].nonlinear:.3f}" for m in MASS_FACTORS
            )
            cells = [
                f"{laws[law][f'{limit:g}']:.2f}" if delay == 0.0 else "" for law in laws
            ]
            lines.append(
                f"| {limit:g} | {delay * 1e3:g} | {nominal.linear:.3f} | {nonlinear} | "
                + " | ".join(cells) + " |"
            )
    lines += ["", END]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m twsbr_offline.lean_scan", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--readme", type=Path, help="rewrite this README's lean-scan block")
    parser.add_argument("--render-only", action="store_true",
                        help=f"do not scan: render the committed {RESULTS.name}")
    args = parser.parse_args(argv)
    try:
        if args.render_only:
            scans = json.loads(RESULTS.read_text(encoding="utf-8"))
        else:
            scans = measure()
            RESULTS.write_text(json.dumps(scans, indent=1) + "\n", encoding="utf-8")
        block = render(scans)
        print(block)
        if args.readme:
            write_section(args.readme, block, BEGIN, END)
    except (OSError, ValueError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
