"""The robustness envelope (issue 11): a fixed grid of real-robot conditions, any law.

``twsbr-envelope --law robust|coupled|lqr|mpc|paper [--grid quick|full] --out DIR`` runs every
cell of the grid on the batch engine (:func:`twsbr_offline.batch.simulate_batch`, the loop the
ROS nodes run; ``mpc``, which calls a QP solver from Python, on the classes in one worker process
per core, :func:`twsbr_offline.simulation.run_scenarios`) and writes, all or nothing,
``DIR/summary.json`` (``law``, ``grid``, ``cells``: each cell's coordinates, ``success``,
``fell``, ``x_max_abs_error_m``; ``success_count``, ``cell_count``; ``wall_time_s``,
``processes``, ``load_average``: how the run went) and ``DIR/heatmap.png`` (successes per
initial lean x torque limit, one panel per delay). ``--readme README.md`` runs every law on
both grids and rewrites the block between ``<!-- envelope:begin -->`` and
``<!-- envelope:end -->``; with ``--results DIR`` it takes a law's grid from
``DIR/<law>_<grid>.json`` (such a summary.json, checked: law, grid, every cell's coordinates
in order) instead of running it: the MPC's full grid takes tens of minutes.

A cell (:class:`Cell`, :func:`cell_scenario`): the robot starts at rest leaning psi0 [rad]
(x = 0, all rates 0) and holds x_r = 0, delta_r = 0 for :data:`DURATION` s at 200 Hz (plant
RK4 at 0.5 ms, physical model). The motors give at most U [N m] per wheel and the controller
is told U (``control.torque_limit`` = ``actuator.torque_limit``); a command acts ``delay`` [s]
after its sample (``actuator.delay``; the controller is not told: ``control.expected_delay``
0). The true body mass M_p and pitch inertia J_p are Table 1's times ``mass`` (the controller
and observer keep Table 1). The slope is 0 until :data:`SLOPE_TIME`, then ramps over
:data:`SLOPE_RAMP` s to the final ``slope`` [rad]. ``noise``: an IMU-like pitch noise of
:data:`PITCH_NOISE_STD` rad std per sample (``sensors.pitch_noise_std``; x from encoder angle +
pitch, as the ros2_control adapter builds it), seeded by the cell's coordinates, the same
draws for every law. Observers start at rest at the first measurement (the defaults).
Success: no fall (|psi| <= 1 rad) and max |x - x_r| < :data:`X_BOUND` m after
:data:`SETTLE_TIME` s.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import os
import sys
import time as wallclock
import zlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twsbr_core.control import ControllerConfig
from twsbr_core.devices import ActuatorConfig, SensorConfig
from twsbr_core.kernels import FALL_PITCH
from twsbr_core.loop import COMPILED_LAWS
from twsbr_core.models import make_model
from twsbr_core.plant import SlopeChange, SlopeProfile
from twsbr_core.scenario import Scenario

from . import physical_limit
from .batch import simulate_batch
from .readme import replace_section
from .simulation import SimulationResult, run_scenarios

BEGIN, END = "<!-- envelope:begin -->", "<!-- envelope:end -->"

#: Simulated time [s], control rate [Hz] and plant step [s] of every cell.
DURATION = 10.0
RATE = 200.0
PLANT_STEP = 5e-4
#: The slope ramps from 0 to the cell's final value over [SLOPE_TIME, SLOPE_TIME + SLOPE_RAMP] s.
SLOPE_TIME, SLOPE_RAMP = 5.0, 1.0
#: IMU pitch noise std [rad] of a noisy cell.
PITCH_NOISE_STD = 1e-3
#: Success: no fall and max |x - x_r| < X_BOUND [m] over the samples after SETTLE_TIME [s].
SETTLE_TIME, X_BOUND = 3.0, 0.1

#: The grid axes, in :class:`Cell` order: initial lean [rad], per-wheel torque limit [N m],
#: actuator delay [s], factor on M_p and J_p, final slope [rad], IMU noise (0/1).
AXES = ("psi0", "torque_limit", "delay", "mass", "slope", "noise")
GRIDS: dict[str, dict[str, tuple[float, ...]]] = {
    # Issue 11's grid: 9 x 4 x 4 x 3 x 3 x 2 = 2592 cells.
    "full": {
        "psi0": (0.0, 0.1, -0.1, 0.2, -0.2, 0.3, -0.3, 0.4, -0.4),
        "torque_limit": (10.0, 20.0, 50.0, 100.0),
        "delay": (0.0, 0.005, 0.010, 0.015),
        "mass": (0.8, 1.0, 1.2),
        "slope": (-0.2, 0.0, 0.2),
        "noise": (0, 1),
    },
    # Its hard corners (120 cells): small and large limits, no and the longest delay, light
    # and heavy bodies, steep slopes both ways, noise.
    "quick": {
        "psi0": (0.0, 0.2, -0.3, 0.4, -0.4),
        "torque_limit": (10.0, 20.0, 100.0),
        "delay": (0.0, 0.015),
        "mass": (0.8, 1.2),
        "slope": (-0.2, 0.2),
        "noise": (1,),
    },
}
#: The laws the envelope runs, and their titles in the README.
LAWS = ("robust", "coupled", "lqr", "mpc", "paper")
LAW_TITLES = {
    "robust": "robust coupled SMC + observer (7) (default)",
    "coupled": "coupled SMC + observer (7)",
    "lqr": "LQR + Luenberger observer (baseline)",
    "mpc": "constrained MPC + Luenberger observer (baseline)",
    "paper": "paper law (21)+(45) + observer (7)",
}

#: Cells per call of run_scenarios for a law that runs on the classes (bounds the memory).
CLASS_CHUNK = 128


@dataclasses.dataclass(frozen=True)
class Cell:
    """One envelope condition (units: see :data:`AXES`)."""

    psi0: float
    torque_limit: float
    delay: float
    mass: float
    slope: float
    noise: int

    def coordinates(self) -> dict[str, Any]:
        """The cell's coordinates as summary.json writes them (SI units in the names)."""
        return {
            "psi0_rad": self.psi0,
            "torque_limit_Nm": self.torque_limit,
            "delay_s": self.delay,
            "mass_factor": self.mass,
            "slope_rad": self.slope,
            "noise": bool(self.noise),
        }

    def seed(self) -> int:
        """Noise seed from the coordinates: the same draws for every law and every grid."""
        return zlib.crc32(repr(dataclasses.astuple(self)).encode())


def grid_cells(name: str) -> list[Cell]:
    """Every cell of grid ``name`` (:data:`GRIDS`), in axis order."""
    axes = GRIDS[name]
    return [Cell(*values) for values in itertools.product(*(axes[a] for a in AXES))]


def cell_scenario(cell: Cell, law: str, expected_delay: float = 0.0) -> Scenario:
    """The closed loop of ``cell`` under ``law`` (see the module docstring), the controller
    and observer told ``expected_delay`` [s] (``control.expected_delay``; not the cell's)."""
    return Scenario(
        name=f"envelope/{law}",
        duration=DURATION,
        initial_state=(0.0, cell.psi0, 0.0, 0.0, 0.0, 0.0),
        plant_step=PLANT_STEP,
        mismatch={"M_p": cell.mass, "J_p": cell.mass} if cell.mass != 1.0 else {},
        control_rate=RATE,
        controller=ControllerConfig(
            law=law, torque_limit=cell.torque_limit, expected_delay=expected_delay
        ),
        slope=SlopeProfile(0.0, (SlopeChange(SLOPE_TIME, cell.slope, SLOPE_RAMP),)),
        noise_seed=cell.seed(),
        actuator=ActuatorConfig(delay=cell.delay),
        sensors=SensorConfig(pitch_noise_std=PITCH_NOISE_STD if cell.noise else 0.0),
    )


@dataclasses.dataclass(frozen=True)
class Outcome:
    """A cell's verdict: ``fell``, max |x - x_r| [m] after SETTLE_TIME (None: fell), success."""

    cell: Cell
    fell: bool
    x_max_abs_error_m: float | None

    @property
    def success(self) -> bool:
        return not self.fell and self.x_max_abs_error_m is not None and (
            self.x_max_abs_error_m < X_BOUND
        )


def judge(cell: Cell, result: SimulationResult) -> Outcome:
    """The success rule on one run."""
    if result.fell:
        return Outcome(cell, True, None)
    late = result.column("t") > SETTLE_TIME
    error = np.abs(result.column("x")[late] - result.column("x_r")[late])
    return Outcome(cell, False, float(error.max()))


def run_envelope(
    law: str,
    cells: Sequence[Cell],
    expected_delay: float = 0.0,
    chunk_size: int = 64,
    processes: int | None = None,
) -> list[Outcome]:
    """Every cell under ``law`` (told ``expected_delay`` [s]), in order.

    A law of :data:`~twsbr_core.loop.COMPILED_LAWS` runs on the batch engine in chunks of
    ``chunk_size`` robots; another (``mpc``) on the classes
    (:func:`~twsbr_offline.simulation.run_scenarios`) in ``processes`` worker processes
    (default: the machine's cores), :data:`CLASS_CHUNK` cells at a time so that only that
    many time series are held at once (about 0.6 MB each).
    """
    scenarios = [cell_scenario(c, law, expected_delay) for c in cells]
    if law in COMPILED_LAWS:
        results = simulate_batch(scenarios, chunk_size=chunk_size)
        return [judge(c, r) for c, r in zip(cells, results)]
    processes = processes or os.cpu_count() or 1
    outcomes: list[Outcome] = []
    for first in range(0, len(cells), CLASS_CHUNK):
        chunk = slice(first, first + CLASS_CHUNK)
        results = run_scenarios(scenarios[chunk], processes)
        outcomes += [judge(c, r) for c, r in zip(cells[chunk], results)]
    return outcomes


def summary(
    law: str, grid: str, outcomes: Sequence[Outcome], wall_time_s: float | None = None
) -> dict[str, Any]:
    """What summary.json holds (``wall_time_s``: the run's measured wall time [s], with the
    processes it ran in and the 1-minute load average at its end)."""
    cells = [
        {
            **o.cell.coordinates(),
            "success": o.success,
            "fell": o.fell,
            "x_max_abs_error_m": o.x_max_abs_error_m,
        }
        for o in outcomes
    ]
    return {
        "law": law,
        "grid": grid,
        "cells": cells,
        "success_count": sum(o.success for o in outcomes),
        "cell_count": len(outcomes),
        **run_facts(law, wall_time_s),
    }


def run_facts(law: str, wall_time_s: float | None) -> dict[str, Any]:
    """How a run of ``law`` went: its wall time [s], the worker processes of a law that runs
    on the classes (None: the batch engine) and the 1-minute load average at its end."""
    return {
        "wall_time_s": wall_time_s,
        "processes": None if law in COMPILED_LAWS else os.cpu_count() or 1,
        "load_average": round(os.getloadavg()[0], 2),
    }


def load_summary(path: Path, law: str, grid: str) -> tuple[list[Outcome], dict[str, Any]]:
    """The outcomes of a summary.json that ``--out`` wrote for ``law`` on ``grid``, and its
    timing (``wall_time_s``, ``processes``, ``load_average``).

    Raises:
        ValueError: (one line, naming ``path``) unreadable, another law or grid, cells missing,
            extra or out of order, or a verdict that contradicts its own fields.
    """
    import json

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable summary.json ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a summary.json (a JSON object expected)")
    for key, expected in (("law", law), ("grid", grid)):
        if data.get(key) != expected:
            raise ValueError(f"{path}: {key} is {data.get(key)!r}, expected {expected!r}")
    cells, rows = grid_cells(grid), data.get("cells")
    if not isinstance(rows, list) or len(rows) != len(cells):
        count = len(rows) if isinstance(rows, list) else "no"
        raise ValueError(f"{path}: {count} cells, the {grid} grid has {len(cells)}")
    outcomes = []
    for i, (cell, row) in enumerate(zip(cells, rows)):
        where = f"{path}: cell {i}"
        if not isinstance(row, dict):
            raise ValueError(f"{where} is not an object")
        coordinates = {key: row.get(key) for key in cell.coordinates()}
        if coordinates != cell.coordinates():
            raise ValueError(f"{where} is {coordinates}, the {grid} grid's is "
                             f"{cell.coordinates()}")  # fmt: skip
        fell, error = row.get("fell"), row.get("x_max_abs_error_m")
        valid_error = error is None if fell is True else (
            isinstance(error, (int, float)) and not isinstance(error, bool) and error >= 0
        )  # fmt: skip
        if not isinstance(fell, bool) or not valid_error:
            raise ValueError(f"{where}: fell {fell!r} with x_max_abs_error_m {error!r}")
        outcome = Outcome(cell, fell, None if error is None else float(error))
        if row.get("success") is not outcome.success:
            raise ValueError(f"{where}: success {row.get('success')!r} contradicts fell and "
                             "x_max_abs_error_m")  # fmt: skip
        outcomes.append(outcome)
    if data.get("success_count") != sum(o.success for o in outcomes):
        raise ValueError(f"{path}: success_count {data.get('success_count')!r} is not the "
                         "cells' count")  # fmt: skip
    facts = {key: data.get(key) for key in ("wall_time_s", "processes", "load_average")}
    for key, kind in (("wall_time_s", "a measured time [s]"), ("load_average", "a load")):
        value = facts[key]
        if not isinstance(value, (int, float)) or isinstance(value, bool) or value < 0:
            raise ValueError(f"{path}: {key} {value!r} is not {kind}")
    processes = facts["processes"]
    if law in COMPILED_LAWS and processes is not None or law not in COMPILED_LAWS and (
        not isinstance(processes, int) or isinstance(processes, bool) or processes < 1
    ):  # fmt: skip
        raise ValueError(f"{path}: processes {processes!r} is not how {law} runs")
    return outcomes, facts


def load_results(directory: Path) -> dict[tuple[str, str], tuple[list[Outcome], dict[str, Any]]]:
    """Every ``<law>_<grid>.json`` of ``directory`` (:func:`load_summary`), by (law, grid).

    Raises:
        ValueError: not a directory, none of those files in it, or a file that is not valid.
    """
    if not directory.is_dir():
        raise ValueError(f"--results {directory}: not a directory")
    found = {
        (law, grid): load_summary(directory / f"{law}_{grid}.json", law, grid)
        for law, grid in itertools.product(LAWS, GRIDS)
        if (directory / f"{law}_{grid}.json").exists()
    }
    if not found:
        raise ValueError(f"--results {directory}: holds no <law>_<grid>.json (law: "
                         f"{'|'.join(LAWS)}, grid: {'|'.join(GRIDS)})")  # fmt: skip
    return found


# --------------------------------------------------------------------------------------------
# The README block.
def dominance_failures(
    law: Sequence[Outcome], others: Iterable[Sequence[Outcome]]
) -> list[Outcome]:
    """Cells where some law of ``others`` succeeds and ``law`` does not (same cell order)."""
    others = [list(o) for o in others]
    return [
        mine
        for i, mine in enumerate(law)
        if not mine.success and any(other[i].success for other in others)
    ]


#: The baselines the default law must dominate (issue 11 item 4's floor), as the README names them.
BASELINES = {"lqr": "LQR", "mpc": "MPC"}


def table_lines(results: Mapping[str, Sequence[Outcome]]) -> list[str]:
    """One row per law: successes, falls, x misses, and cells where a baseline of
    :data:`BASELINES` in ``results`` (LQR or MPC) succeeds and it fails."""
    baselines = [law for law in BASELINES if law in results]
    names = " or ".join(BASELINES[law] for law in baselines) or "a baseline"
    lines = [
        f"| law | success | fell | x miss (no fall) | fails where {names} succeeds |",
        "|---|---|---|---|---|",
    ]
    for law, outcomes in results.items():
        n = len(outcomes)
        ok = sum(o.success for o in outcomes)
        fell = sum(o.fell for o in outcomes)
        others = [results[b] for b in baselines]
        below = len(dominance_failures(outcomes, others)) if others else "-"
        lines.append(
            f"| {LAW_TITLES[law]} | {ok}/{n} ({100 * ok / n:.0f} %) | {fell} | "
            f"{n - ok - fell} | {below} |"
        )
    return lines


def grid_description(name: str) -> str:
    """The grid's axes in words, from :data:`GRIDS`."""
    axes = GRIDS[name]

    def values(axis: str, scale: float = 1.0) -> str:
        return ", ".join(f"{v * scale:g}" for v in axes[axis])

    noise = {0: "none", 1: f"IMU pitch {PITCH_NOISE_STD:g} rad std"}
    return (
        f"initial lean {{{values('psi0')}}} rad x per-wheel limit {{{values('torque_limit')}}} "
        f"N m x delay {{{values('delay', 1e3)}}} ms x M_p, J_p factor {{{values('mass')}}} x "
        f"final slope {{{values('slope')}}} rad x noise "
        f"{{{', '.join(noise[int(v)] for v in axes['noise'])}}} = {len(grid_cells(name))} cells"
    )


def largest_lean(outcomes: Sequence[Outcome], torque_limit: float, delay: float) -> float | None:
    """The largest |psi0| [rad] of the grid such that every cell of the nominal body on flat
    ground with that torque limit and delay and a lean no larger succeeds (both signs, with
    and without noise; None: not even upright)."""
    cells = [
        o for o in outcomes
        if o.cell.torque_limit == torque_limit and o.cell.delay == delay
        and o.cell.mass == 1.0 and o.cell.slope == 0.0
    ]  # fmt: skip
    best = None
    for lean in sorted({abs(o.cell.psi0) for o in cells}):
        if not all(o.success for o in cells if abs(o.cell.psi0) <= lean):
            break
        best = lean
    return best


def limit_prefix(torque_limit: float, delay: float) -> str:
    """A row's start in the limit table: U, delay and the physical bounds (nonlinear, linear)."""
    plant = make_model("physical")
    balance = physical_limit.balance_limit(plant, torque_limit, delay)
    bound = f"{balance:.3f}" if balance < FALL_PITCH else f">= {FALL_PITCH:g} (fall threshold)"
    linear, _ = physical_limit.linear_limit(plant, torque_limit, delay)
    return f"| {torque_limit:g} | {delay * 1e3:g} | {bound} | {linear:.3f} |"


def limit_lines(per_law: Mapping[str, Sequence[Outcome]]) -> list[str]:
    """Per torque limit and delay of the full grid: the physical limit (nominal body) and how
    far each law gets (:func:`largest_lean`)."""
    laws = list(per_law)
    lines = [
        "| limit [N m] | delay [ms] | physical limit, nonlinear [rad] | linear bound [rad] | "
        + " | ".join(laws) + " |",
        "|---" * (4 + len(laws)) + "|",
    ]
    axes = GRIDS["full"]
    for torque_limit, delay in itertools.product(axes["torque_limit"], axes["delay"]):
        leans = [largest_lean(per_law[law], torque_limit, delay) for law in laws]
        lines.append(
            limit_prefix(torque_limit, delay) + " "
            + " | ".join("-" if v is None else f"{v:g}" for v in leans) + " |"
        )
    return lines


def grid_section(grid: str, per_law: Mapping[str, Sequence[Outcome]]) -> list[str]:
    """The README lines of one grid: what it is, then :func:`table_lines`."""
    return [f"{grid.capitalize()} grid: {grid_description(grid)}.", "", *table_lines(per_law)]


def timing_lines(timings: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The measured wall time of each law's full grid (``timings[law]``: :func:`run_facts`)."""
    lines = [
        f"Wall time of each law's full grid, measured on this machine ({os.cpu_count()} cores "
        "shared with other users: the load average says how busy it was). The compiled laws "
        "run on the batch engine; the MPC runs on the classes, one QP solve per sample from "
        "Python (compiled code cannot call the solver), in worker processes, so "
        "`twsbr-envelope --readme README.md --results DIR` reuses a `summary.json` that "
        "`twsbr-envelope --law mpc --grid full --out ...` wrote, copied to `DIR/mpc_full.json`:",
        "",
        "| law | engine | wall time | load average at the end |",
        "|---|---|---|---|",
    ]
    for law, facts in timings.items():
        wall, processes = facts["wall_time_s"], facts["processes"]
        engine = "batch (compiled)" if processes is None else f"classes, {processes} processes"
        lines.append(f"| {LAW_TITLES[law]} | {engine} | {wall:.0f} s ({wall / 60:.1f} min) | "
                     f"{facts['load_average']:g} |")  # fmt: skip
    return lines


def skipped_line(law: str, quick_facts: Mapping[str, Any]) -> str:
    """The README's line for a law left out of the full grid (``--skip-full``), with the
    measured wall time of its quick grid (``quick_facts``: :func:`run_facts`)."""
    quick, full = len(grid_cells("quick")), len(grid_cells("full"))
    wall = quick_facts.get("wall_time_s")
    took = "" if wall is None else (
        f"; its quick grid of {quick} cells took {wall:.0f} s here (load average "
        f"{quick_facts['load_average']:g}), and the full grid has {full} cells"
    )
    return (f"`{law}` not run on the full grid for this README (`--skip-full {law}`){took}: "
            f"run `twsbr-envelope --law {law} --grid full --out DIR` and regenerate with "
            "`--results`.")


def render(
    results: Mapping[str, Mapping[str, Sequence[Outcome]]],
    figures: Sequence[str] = (),
    timings: Mapping[str, Mapping[str, Any]] | None = None,
    skipped: Mapping[str, Mapping[str, Any]] | None = None,
) -> str:
    """The README block from ``results[grid][law]`` (and links to ``figures``; ``timings``:
    the full grid's, :func:`timing_lines`; ``skipped``: laws left out of the full grid, with
    their quick grid's :func:`run_facts`, :func:`skipped_line`)."""
    lines = [BEGIN, "", "_Generated by `twsbr-envelope --readme README.md`; every number below "
             "is computed._", ""]  # fmt: skip
    for grid, per_law in results.items():
        lines += [*grid_section(grid, per_law), ""]
    if "full" in results:
        lines += [
            "How close each law comes to the physical limit: the largest initial lean of the "
            "full grid up to which every cell of the nominal body on flat ground with that "
            f"torque limit and delay succeeds (both signs, with and without noise; "
            f"{max(GRIDS['full']['psi0']):g} is the grid's largest), beside the largest lean "
            "at rest that any torque within the limit recovers after the delay (nominal body, "
            "flat; "
            "`twsbr_offline.physical_limit`: bang-bang bisection on eq. (1)'s pitch row, and "
            "the upright linearization's bound |b2| U / a2 exp(-sqrt(a2) delay)):",
            "",
            *limit_lines(results["full"]),
            "",
        ]
    if timings:
        lines += [*timing_lines(timings), ""]
    for law, facts in (skipped or {}).items():
        lines += [skipped_line(law, facts), ""]
    lines += [f"![{Path(f).name}]({f})" for f in figures]
    if figures:
        lines.append("")
    lines += [
        f"Every cell: {DURATION:g} s at {RATE:g} Hz from rest at the initial lean, x_r = 0; "
        f"the slope ramps from 0 at {SLOPE_TIME:g} s over {SLOPE_RAMP:g} s; the controller is "
        "told the torque limit, not the delay; observers start at rest at the first "
        f"measurement. Success: no fall and max \\|x - x_r\\| < {X_BOUND:g} m after "
        f"{SETTLE_TIME:g} s.",
        "",
        END,
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Figures.
def heatmap(outcomes: Sequence[Outcome], law: str, path: Path) -> None:
    """Successes per (initial lean, torque limit), one panel per delay, out of the cells that
    share those three coordinates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    leans = sorted({o.cell.psi0 for o in outcomes})
    limits = sorted({o.cell.torque_limit for o in outcomes})
    delays = sorted({o.cell.delay for o in outcomes})
    fig, axes = plt.subplots(1, len(delays), figsize=(3.2 * len(delays), 3.4), dpi=100,
                             sharey=True, squeeze=False)  # fmt: skip
    for ax, delay in zip(axes[0], delays):
        ok = np.zeros((len(leans), len(limits)))
        total = np.zeros_like(ok)
        for o in outcomes:
            if o.cell.delay == delay:
                i, j = leans.index(o.cell.psi0), limits.index(o.cell.torque_limit)
                total[i, j] += 1
                ok[i, j] += o.success
        image = ax.imshow(ok / np.maximum(total, 1), vmin=0, vmax=1, cmap="RdYlGn",
                          origin="lower", aspect="auto")  # fmt: skip
        for i, j in itertools.product(range(len(leans)), range(len(limits))):
            ax.text(j, i, f"{ok[i, j]:.0f}/{total[i, j]:.0f}", ha="center", va="center",
                    fontsize=6)  # fmt: skip
        ax.set_xticks(range(len(limits)), [f"{v:g}" for v in limits])
        ax.set_yticks(range(len(leans)), [f"{v:+.1f}" for v in leans])
        ax.set(title=f"delay {delay * 1e3:g} ms", xlabel="torque limit [N m]")
    axes[0, 0].set_ylabel("initial lean [rad]")
    fig.colorbar(image, ax=axes[0].tolist(), shrink=0.8, label="success fraction")
    ok_total = sum(o.success for o in outcomes)
    fig.suptitle(f"{LAW_TITLES[law]}: {ok_total}/{len(outcomes)} cells", fontsize=9)
    fig.subplots_adjust(bottom=0.2, top=0.84, left=0.08, right=0.78)
    fig.savefig(path)
    plt.close(fig)


# --------------------------------------------------------------------------------------------
def _delay(text: str) -> float:
    """--expected-delay's value, checked by its tunable (a clear error, exit 2)."""
    from twsbr_core.tunables import tunable

    try:
        return float(tunable("control.expected_delay").parse(float(text)))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-envelope``."""
    parser = argparse.ArgumentParser(prog="twsbr-envelope", description=__doc__.split("\n")[0])
    parser.add_argument("--law", choices=LAWS, default="robust", help="the law (default robust)")
    parser.add_argument("--grid", choices=tuple(GRIDS), default="full", help="default full")
    parser.add_argument("--out", type=Path, help="write DIR/summary.json and DIR/heatmap.png")
    parser.add_argument("--no-figures", action="store_true", help="no heatmap.png")
    parser.add_argument("--expected-delay", type=_delay, default=0.0,
                        help="with --out: the loop delay [s] the controller and observer "
                        "assume (control.expected_delay; default 0: not told)")  # fmt: skip
    parser.add_argument("--readme", type=Path,
                        help="run every law on the full and quick grids and rewrite this "
                        "README's generated block")  # fmt: skip
    parser.add_argument("--results", type=Path,
                        help="with --readme: reuse DIR/<law>_<grid>.json (a summary.json "
                        "that --out wrote) instead of running that law on that grid")  # fmt: skip
    parser.add_argument("--skip-full", choices=LAWS, action="append", default=[],
                        help="with --readme: leave this law out of the full grid unless "
                        "--results has it (the README says so)")  # fmt: skip
    parser.add_argument("--figures", type=Path, default=Path("docs/figures"),
                        help="with --readme: the full grid's heat maps go here, "
                        "envelope_<law>.png (default docs/figures)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.out is None and args.readme is None:
        parser.error("give --out DIR (one law) or --readme README.md (every law)")
    if args.results is not None and args.readme is None:
        parser.error("--results needs --readme")
    try:
        stored = load_results(args.results) if args.results is not None else {}
    except ValueError as exc:
        print(f"twsbr-envelope: error: {exc}", file=sys.stderr)
        return 2
    start = wallclock.perf_counter()
    if args.readme is not None:
        results: dict[str, dict[str, list[Outcome]]] = {}
        timings: dict[str, dict[str, Any]] = {}
        skipped: dict[str, dict[str, Any]] = {}
        for grid, law in itertools.product(("full", "quick"), LAWS):
            if grid == "full" and law in args.skip_full and (law, grid) not in stored:
                skipped[law] = {}
                continue
            if (law, grid) in stored:
                results.setdefault(grid, {})[law], facts = stored[law, grid]
            else:
                began = wallclock.perf_counter()
                results.setdefault(grid, {})[law] = run_envelope(law, grid_cells(grid))
                facts = run_facts(law, wallclock.perf_counter() - began)
            if grid == "full":
                timings[law] = facts
            elif law in skipped:
                skipped[law] = facts
        args.figures.mkdir(parents=True, exist_ok=True)
        figures = []
        for law, outcomes in results["full"].items():
            heatmap(outcomes, law, args.figures / f"envelope_{law}.png")
            figures.append(f"{args.figures}/envelope_{law}.png")
        text = args.readme.read_text(encoding="utf-8")
        block = render(results, figures, timings, skipped)
        args.readme.write_text(replace_section(text, block, BEGIN, END), encoding="utf-8")
    if args.out is not None:
        from .io import atomic_output_dir, write_json_atomic

        began = wallclock.perf_counter()
        outcomes = run_envelope(args.law, grid_cells(args.grid), args.expected_delay)
        took = wallclock.perf_counter() - began
        with atomic_output_dir(args.out) as tmp:
            write_json_atomic(tmp / "summary.json", summary(args.law, args.grid, outcomes, took))
            if not args.no_figures:
                heatmap(outcomes, args.law, tmp / "heatmap.png")
        ok = sum(o.success for o in outcomes)
        print(f"twsbr-envelope: {args.law}, {args.grid} grid: {ok}/{len(outcomes)} cells "
              "succeed", file=sys.stderr)  # fmt: skip
    wall = wallclock.perf_counter() - start
    print(f"twsbr-envelope: {wall:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
