"""Generate the README's Monte Carlo comparison table from the code (not pasted).

``twsbr-montecarlo-table [--readme README.md] [--out DIR]`` runs one seeded Monte Carlo set
(:data:`SCENARIO`, :data:`N` runs, :data:`SEED`, :data:`DURATION` s, the default ``--vary``
set of :mod:`twsbr_offline.montecarlo`) once per law (robust, coupled, paper, lqr), and, with
``--readme``, rewrites the text between ``<!-- montecarlo:begin -->`` and
``<!-- montecarlo:end -->``. With ``--out`` it also writes each law's ``runs.csv`` and
``summary.json`` to ``DIR/<law>/``.

The whole set takes minutes, so no test re-runs it:
``test/twsbr_offline/test_montecarlo_table.py`` checks the block's structure and its stated
configuration against these constants, and re-runs run 0 of each law to check that the
block's "run 0" line is what the seed gives today.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time as wallclock
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twsbr_core.scenario import Scenario, load_scenario

from .montecarlo import (
    DEFAULT_VARY,
    SUCCESS_X_ERROR_M,
    MonteCarloResult,
    parse_specs,
    percentiles,
    run_draws,
    run_montecarlo,
    sample_draws,
    summarize,
    write_runs_csv,
)
from .readme import replace_section

BEGIN, END = "<!-- montecarlo:begin -->", "<!-- montecarlo:end -->"
SCENARIO = "paper_scenario_1"
#: Runs per law, seed and simulated time [s] of the README set.
N = 500
SEED = 7
DURATION = 60.0
#: The rows: a law, or ("+y0") a law whose observer starts at rest at the first measurement.
LAWS = ("robust", "coupled", "paper", "lqr", "coupled+y0")
LAW_TITLES = {
    "robust": "robust coupled SMC + observer (7) (default)",
    "coupled": "coupled SMC + observer (7)",
    "paper": "paper law (21)+(45) + observer (7)",
    "lqr": "LQR + Luenberger observer (baseline)",
    "coupled+y0": "coupled SMC + observer (7) started at rest at the first measurement",
}
START_AT_MEASUREMENT = "+y0"

#: (column title, runs.csv column, digits, second statistic) of the table, after success/fell.
COLUMNS = (
    ("max \\|x - x_r\\| after 5 s [m]", "x_max_abs_error_m", 3, "p95"),
    ("final x offset [m]", "x_final_offset_m", 3, "p95"),
    ("final \\|alpha-hat - alpha\\| [rad]", "alpha_final_abs_error_rad", 4, "p95"),
    ("peak wheel torque after 5 s [N m]", "wheel_torque_peak_late_Nm", 1, "max"),
    ("torque TV after 5 s [N m/s]", "torque_variation_Nm_per_s", 1, "p95"),
)

#: Quantities shown on the "run 0" line (sampled values, then per-law metrics).
CHECK_METRICS = (
    ("fell", "fell", None),
    ("x err", "x_max_abs_error_m", 4),
    ("x offset", "x_final_offset_m", 4),
    ("alpha err", "alpha_final_abs_error_rad", 5),
    ("TV", "torque_variation_Nm_per_s", 2),
)


def base_scenario(law: str) -> Scenario:
    """The README set's scenario for row ``law`` of :data:`LAWS`."""
    name, measured, _ = law.partition(START_AT_MEASUREMENT)
    scenario = load_scenario(SCENARIO).with_overrides(law=name, duration=DURATION)
    if measured:  # xh(0) = [y(0), 0, 0, 0], alpha-hat(0) as the scenario's
        observer = dataclasses.replace(
            scenario.observer, start_at_measurement=True, initial_estimate=(0.0,) * 6
        )
        scenario = dataclasses.replace(scenario, observer=observer)
    return scenario


def run_law(law: str, n: int = N) -> MonteCarloResult:
    """The first ``n`` runs of the README set with ``law``."""
    return run_montecarlo(base_scenario(law), parse_specs(DEFAULT_VARY), n, SEED)


def _value(value: Any, digits: int | None) -> str:
    if value is None:
        return "-"
    if digits is None:
        return "yes" if value else "no"
    return f"{value:.{digits}f}"


def _pair(stats: Mapping[str, Any], second: str, digits: int, n: int) -> str:
    if not stats["n"]:
        return "-"
    text = f"{stats['p50']:.{digits}f} / {stats[second]:.{digits}f}"
    return text if stats["n"] == n else f"{text} ({stats['n']} runs)"


def check_line(row0: Mapping[str, Mapping[str, Any]]) -> str:
    """The "run 0" line: its sampled values and, per law, a few of its metrics."""
    first = row0[LAWS[0]]
    sampled = ", ".join(f"{s.name} = {first[s.name]:.4g}" for s in parse_specs(DEFAULT_VARY))
    per_law = "; ".join(
        law
        + ": "
        + ", ".join(f"{label} {_value(row0[law][c], d)}" for label, c, d in CHECK_METRICS)
        for law in LAWS
    )
    return f"Run 0 ({sampled}): {per_law}."


def table_lines(results: Mapping[str, MonteCarloResult]) -> list[str]:
    """Header, separator and one row per law of :data:`LAWS`."""
    specs = parse_specs(DEFAULT_VARY)
    lines = [
        "| law | success | fell | " + " | ".join(c[0] for c in COLUMNS) + " |",
        "|" + "---|" * (3 + len(COLUMNS)),
    ]
    for law in LAWS:
        summary = summarize(results[law], base=base_scenario(law), specs=specs, seed=SEED)
        n = summary["n"]
        cells = [
            LAW_TITLES[law],
            f"{summary['successes']}/{n} ({100 * summary['success_rate']:.0f} %)",
            f"{summary['fell']}/{n}",
        ]
        cells += [_pair(summary["percentiles"][c], s, d, n) for _, c, d, s in COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def notes(n: int) -> list[str]:
    """The fixed text under the table (depends only on the constants and ``n``)."""
    vary = ", ".join(f"`{s}`" for s in parse_specs(DEFAULT_VARY))
    return [
        f"The same {n} runs for every law: `{SCENARIO}` over {DURATION:g} s (the 4 m move",
        "ends at about 27 s; the sampled slope appears at 20 s over 1 s), 200 Hz, seed "
        f"{SEED}, the default `--vary` set: {vary}.",
        f"Success: no fall and max \\|x - x_r\\| after 5 s < {SUCCESS_X_ERROR_M:g} m.",
        "Cells are p50 / p95 (peak torque: p50 / max) over the runs where the metric is",
        "defined (a run that falls before 5 s has no after-transient metric; the count is",
        "given when it is not all runs).",
        "Slope hold: \\|alpha-hat - alpha\\| at the end for the rows with observer (7);",
        "the LQR baseline has no slope estimate (alpha-hat = 0), so its cell is empty. The",
        "law-independent measure is the final x offset, \\|mean(x - x_r)\\| over the last",
        "2 s: any law that comes to rest on a slope rests at the true equilibrium pitch",
        "whatever its pitch reference, so a pitch error would say nothing; a missing or",
        "wrong slope estimate shows up as where the robot rests.",
        "Chattering: total variation of C_psi and C_delta per second after 5 s",
        "(`metrics.torque_total_variation`).",
    ]


#: How the failures of a law are probed: (kind, quantity whose range is shown, use |v|,
#: the changed quantity of the re-run and its value: a number or another quantity's name).
PROBES = (
    ("fall", "initial.psi", False, "estimate.psi", "initial.psi"),
    ("miss", "slope", True, "slope", 0.0),
)


def _failures(rows: Sequence[Mapping[str, Any]], kind: str) -> list[Mapping[str, Any]]:
    if kind == "fall":
        return [r for r in rows if r["fell"]]
    return [r for r in rows if not r["fell"] and not r["success"]]


def probe_failures(results: Mapping[str, MonteCarloResult]) -> dict[tuple[str, str], list]:
    """Re-run each law's failures (of a kind, unless all runs fail) with one change (PROBES).

    Returns (law, kind) -> the runs.csv rows of the re-runs.
    """
    specs = parse_specs(DEFAULT_VARY)
    reruns = {}
    for law in LAWS:
        rows = results[law].rows
        for kind, _shown, _absolute, changed, value in PROBES:
            failed = _failures(rows, kind)
            if not failed or len(failed) == len(rows):
                continue
            draws = []
            for draw in sample_draws(specs, SEED, len(rows)):
                if draw.index in {r["index"] for r in failed}:
                    new = draw.values[value] if isinstance(value, str) else value
                    draws.append(dataclasses.replace(draw, values={**draw.values, changed: new}))
            reruns[law, kind] = run_draws(base_scenario(law), draws)
    return reruns


def _span(group: Sequence[Mapping[str, Any]], name: str, absolute: bool) -> str:
    values = [abs(r[name]) if absolute else r[name] for r in group]
    return f"[{min(values):.2f}, {max(values):.2f}]"


def failure_lines(
    results: Mapping[str, MonteCarloResult], reruns: Mapping[tuple[str, str], list]
) -> list[str]:
    """One bullet per law and kind of failure: when they happen, and what the re-run shows."""
    lines = []
    for law in LAWS:
        rows = results[law].rows
        for kind, shown, absolute, changed, value in PROBES:
            failed = _failures(rows, kind)
            if not failed:
                continue
            if kind == "fall":
                what = f"fall, within {max(r['sim_seconds'] for r in failed):.2f} s"
            else:
                what = f"miss the {SUCCESS_X_ERROR_M:g} m bound without falling"
            if len(failed) == len(rows):
                lines.append(f"- {LAW_TITLES[law]}: all {len(rows)} runs {what}.")
                continue
            label = f"\\|{shown}\\|" if absolute else shown
            others = [r for r in rows if r not in failed]
            rerun = reruns[law, kind]
            setting = f"`{value}`" if isinstance(value, str) else f"{value:g}"
            lines.append(
                f"- {LAW_TITLES[law]}: {len(failed)} run{'s' * (len(failed) > 1)} {what}, "
                f"with {label} in "
                f"{_span(failed, shown, absolute)} (the other runs: "
                f"{_span(others, shown, absolute)}). Re-run with `{changed}` = {setting}: "
                f"{sum(1 for r in rerun if not r['success'])} of them fail "
                f"({sum(1 for r in rerun if r['fell'])} fall)."
            )
    estimate = base_scenario(LAWS[0]).observer.initial_estimate[1]
    lines.append(
        f"- The scenario's initial observer estimate is psi-hat = {estimate:g} rad, "
        "whatever the sampled lean, with x'-hat = psi'-hat = 0.5, except in the last row, "
        "whose observer starts at rest at the first measurement "
        "(`observer.start_at_measurement: true`, velocity estimates 0)."
    )
    return lines


def noise_line(results: Mapping[str, MonteCarloResult]) -> str:
    """p50 of the torque variation per law, without and with measurement noise."""
    parts = []
    for law in LAWS:
        cells = []
        for noisy in (False, True):
            values = [
                r["torque_variation_Nm_per_s"]
                for r in results[law].rows
                if (r["noise_power"] > 0) == noisy and r["torque_variation_Nm_per_s"] is not None
            ]
            cells.append(f"{percentiles(values)['p50']:.1f}" if values else "-")
        parts.append(f"{law} {cells[0]} / {cells[1]}")
    return (
        "Torque TV after 5 s, p50 without / with measurement noise [N m/s]: "
        + ", ".join(parts)
        + "."
    )


def mismatch_line(results: Mapping[str, MonteCarloResult]) -> str:
    """How the final slope-estimate error of the default law follows slope x mass mismatch."""
    rows = [r for r in results[LAWS[0]].rows if r["alpha_final_abs_error_rad"] is not None]
    error = np.array([r["alpha_final_abs_error_rad"] for r in rows])
    cause = np.array([abs(r["slope"] * (r["mismatch.M_p"] - 1.0)) for r in rows])
    ratio = float(cause @ error / (cause @ cause))
    correlation = float(np.corrcoef(error, cause)[0, 1])
    text = (
        f"Slope estimate under mass mismatch ({LAWS[0]}, {len(rows)} runs): final "
        f"\\|alpha-hat - alpha\\| = {ratio:.2f} \\|alpha (M_p factor - 1)\\| (least "
        f"squares; correlation {correlation:.2f})."
    )
    if correlation >= 0.9:
        text += (
            " Observer (7) has the nominal parameters, so on a slope it explains a body-mass"
            " error by a wrong slope; the other sampled quantities explain little of the error."
        )
    return text


def render(results: Mapping[str, MonteCarloResult], reruns: Mapping[tuple[str, str], list]) -> str:
    """The markdown block (markers included) from one result per law of :data:`LAWS`."""
    n = len(results[LAWS[0]].rows)
    lines = [
        BEGIN,
        "",
        "_Generated by `twsbr-montecarlo-table`; every number below is computed._",
        "",
        *table_lines(results),
        "",
        *notes(n),
        "",
        "Failures:",
        "",
        *failure_lines(results, reruns),
        "",
        mismatch_line(results),
        "",
        noise_line(results),
        "",
        check_line({law: results[law].rows[0] for law in LAWS}),
        "",
        END,
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-montecarlo-table``."""
    parser = argparse.ArgumentParser(prog="twsbr-montecarlo-table", description=__doc__)
    parser.add_argument("--readme", type=Path, help="rewrite this README's generated block")
    parser.add_argument("--out", type=Path, help="also write DIR/<law>/runs.csv, summary.json")
    parser.add_argument("--n", type=int, default=N, help=f"runs per law (default {N})")
    args = parser.parse_args(argv)
    start = wallclock.perf_counter()
    results = {law: run_law(law, args.n) for law in LAWS}
    section = render(results, probe_failures(results))
    if args.out is not None:
        from .io import atomic_output_dir, write_json_atomic

        specs = parse_specs(DEFAULT_VARY)
        with atomic_output_dir(args.out) as tmp:
            for law, mc in results.items():
                (tmp / law).mkdir()
                write_runs_csv(tmp / law / "runs.csv", mc)
                summary = summarize(mc, base=base_scenario(law), specs=specs, seed=SEED)
                write_json_atomic(tmp / law / "summary.json", summary)
    if args.readme:
        text = args.readme.read_text(encoding="utf-8")
        args.readme.write_text(replace_section(text, section, BEGIN, END), encoding="utf-8")
    else:
        sys.stdout.write(section + "\n")
    wall = wallclock.perf_counter() - start
    print(
        f"twsbr-montecarlo-table: {args.n} runs x {len(LAWS)} rows in {wall:.0f} s",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
