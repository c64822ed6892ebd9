"""Generate the README's conventions section: every deviation from the print, measured.

``python -m twsbr_offline.deviations --readme README.md`` computes the numbers of the part of
"What the paper gets wrong" that follows the paper check (:mod:`twsbr_offline.paper_check`):
the dimensional point of eq. (18), scenario 2 with observer (7) and with the disturbance model
(:mod:`twsbr_core.disturbance_observer`), the x bound of scenario 2, and the table of every
deviation from the printed paper with the key that restores the print. With ``--readme`` it
rewrites the text between ``<!-- deviations:begin -->`` and ``<!-- deviations:end -->``;
a test regenerates the section and compares.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Sequence

import numpy as np

from twsbr_core.baseline import linearize_at_upright, lqr_gain
from twsbr_core.control import ControllerConfig
from twsbr_core.disturbance_observer import (
    POLE_SPAN,
    DisturbanceModel,
    observability_rank,
    observer_gain,
)
from twsbr_core.models import make_model, paper_equilibrium_pitch
from twsbr_core.observer import ObserverConfig
from twsbr_core.params import TABLE_1
from twsbr_core.prolongation import ProlongationBounds
from twsbr_core.scenario import Scenario, load_scenario
from twsbr_core.tunables import tunable

from .analysis import closed_loop_jacobian
from .frequencies import estimate_model, find_peaks
from .frequencies import overrides as frequency_overrides
from .metrics import (
    SCENARIO_1_BOUNDS,
    result_metrics,
    result_series,
    run_verdict,
    slope_settle_times,
)
from .readme import replace_section
from .simulation import SimulationResult, simulate

BEGIN, END = "<!-- deviations:begin -->", "<!-- deviations:end -->"
PLANTS = ("physical", "paper")
#: The slope of the shipped scenarios after their change [rad] (where the bound is taken).
SLOPE = 0.1


def known_frequencies(scenario: Scenario) -> dict[str, list[float]]:
    """``observer.disturbance_model.*`` overrides naming the frequencies of ``scenario``'s own
    disturbance terms (what "known frequencies" means in the tables below)."""
    channels = ("x", "psi", "delta")
    found: dict[str, list[float]] = {name: [] for name in channels}
    for term in scenario.disturbance:
        if term.frequency > 0 and term.frequency not in found[channels[term.channel]]:
            found[channels[term.channel]].append(term.frequency)
    return {f"observer.disturbance_model.{ch}": w for ch, w in found.items()}


#: The observers compared: (7), (7) with the scenario's own frequencies, (7) with the
#: frequencies estimated from the (7) run (:mod:`twsbr_offline.frequencies`).
OBSERVERS = {"7": "(7)", "known": "disturbance model, known", "estimated":
             "disturbance model, estimated"}  # fmt: skip


def _runs() -> dict[tuple[str, str, str], SimulationResult]:
    """(scenario, plant, observer) -> run: scenario 2 with every observer, scenario 1 with the
    known frequencies."""
    runs = {}
    for name, observers in (("paper_scenario_2", OBSERVERS), ("paper_scenario_1", ("known",))):
        for plant in PLANTS:
            for observer in observers:
                if observer == "7":
                    values = {}
                elif observer == "known":
                    values = known_frequencies(load_scenario(name))
                else:
                    found = find_peaks(result_series(runs[(name, plant, "7")]), make_model(plant))
                    values = frequency_overrides(estimate_model(found))
                runs[(name, plant, observer)] = simulate(
                    load_scenario(name, values).with_overrides(plant=plant)
                )
    return runs


def _frequencies(scenario: Scenario) -> str:
    """The modelled frequencies of ``scenario`` as text (x, psi, delta)."""
    model = scenario.disturbance_model
    return ", ".join(f"{w:.4g}" for name in ("x", "psi", "delta") for w in getattr(model, name))


def after_settle(result: SimulationResult) -> tuple[float, int, list[float]]:
    """From 2 s after the last slope change is complete (the bound's rule) to the end:
    max |alpha-hat - alpha| [rad], the samples outside the tolerance and their times [s]."""
    t, alpha = result.column("t"), result.column("alpha")
    ends = slope_settle_times(t, alpha)
    late = t >= ends[-1] + SCENARIO_1_BOUNDS.alpha_settle_s
    error = np.abs(result.column("alpha_hat") - alpha)[late]
    outside = error >= SCENARIO_1_BOUNDS.alpha_error_rad
    return float(np.max(error)), int(np.sum(outside)), [float(v) for v in t[late][outside]]


def slope_sensitivity(plant: str, alpha: float = SLOPE) -> float:
    """d(F2 + G21 C_psi)/d alpha [rad/s^2 per rad] at the static equilibrium on ``alpha``."""
    model = make_model(plant)
    psi = model.equilibrium_pitch(alpha)
    u = model.equilibrium_torque(psi, alpha)
    _, df2, _, dg21 = model.alpha_terms(psi, 0.0, alpha)
    return df2 + dg21 * u


def x_peak(closed_loop: np.ndarray, scenario: Scenario) -> float:
    """Peak |x| [m] of the steady-state response of the linear ``closed_loop`` (6x6) to the x
    and psi terms of ``scenario``'s disturbance (entering x2' as in eq. (1)), over one common
    period of the sinusoids (their frequencies are whole numbers of rad/s here: 2 pi)."""
    t = np.linspace(0.0, 2.0 * math.pi, 20001)
    x = np.zeros_like(t)
    for term in scenario.disturbance:
        if term.channel == 2:  # yaw does not reach x in the linearization
            continue
        e = np.zeros(6)
        e[3 + term.channel] = 1.0
        h = np.linalg.solve(1j * term.frequency * np.eye(6) - closed_loop, e)[0]
        x += term.amplitude * abs(h) * np.sin(term.frequency * t + term.phase + np.angle(h))
    return float(np.max(np.abs(x)))


def _fmt(value: float | None, digits: int = 3) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _eq18_section() -> list[str]:
    p = TABLE_1
    in_mm = dataclasses.replace(p, R=1000.0 * p.R, L=1000.0 * p.L)
    si, mm = paper_equilibrium_pitch(p, SLOPE), paper_equilibrium_pitch(in_mm, SLOPE)
    exact = make_model("physical").equilibrium_pitch(SLOPE)
    first = math.acos(-p.M_r * p.R * math.sin(SLOPE) / p.M_p) - math.pi / 2
    lean = math.atan(p.R * math.sin(SLOPE) / p.L)
    return [
        "### 5. Eq. (18) is not dimensionally consistent",
        "",
        "psi_eq = arccos(-M_r R sin(alpha) / M_p) - arccos(R sin(alpha) / sqrt(R^2 sin^2(alpha)"
        " + L^2)):",
        "the second argument is a ratio of lengths, but the first, M_r R sin(alpha) / M_p, is a",
        "length [m], so the value of (18) depends on the unit of length. At alpha = "
        f"{SLOPE} rad, Table 1",
        f"in metres gives {si:.5f} rad; the same robot in millimetres gives {mm:.5f} rad",
        f"(the exact equilibrium: {exact:.5f} rad). In metres the first term is "
        f"pi/2 {first:+.1e} rad,",
        f"so (18) is about the second term alone, atan(R sin(alpha) / L) = {lean:.5f} rad, the "
        "lean of a",
        "robot with massless wheels: that is why it agrees to about 3 % (section 3) for these SI",
        "numbers and not in general. `control.psi_reference: paper` selects (18); the default "
        "`exact` is",
        "the closed form of section 3.",
        "",
    ]


def _scenario_2_section() -> tuple[list[str], dict[tuple[str, str, str], SimulationResult]]:
    runs = _runs()
    s2 = load_scenario("paper_scenario_2")
    d2 = max(abs(t.amplitude) for t in s2.disturbance if t.channel == 1)
    sens = slope_sensitivity("physical")
    model = DisturbanceModel(x=(3.0,), psi=(2.0,))
    rank, size = observability_rank(make_model("physical"), model.oscillators, channels=(0, 1))
    theta = ObserverConfig().theta
    flags = " ".join(
        f"{tunable(k).flag} {' '.join(f'{w:g}' for w in v)}"
        for k, v in known_frequencies(s2).items()
        if v
    )
    lines = [
        "### 6. Scenario 2: observer (7) cannot meet the slope bound; a disturbance model can",
        "",
        "Observer (7) models x2' = F + G u and nothing else. Scenario 2's "
        f"d2 = -{d2:g} cos(2t) rad/s^2 enters",
        "the pitch row, where a slope error alpha~ enters as d(F2 + G21 C_psi)/d alpha x "
        "alpha~; at the",
        f"{SLOPE} rad equilibrium that sensitivity is {abs(sens):.2f} rad/s^2 per rad, so "
        "explaining d2 with the",
        f"slope takes |alpha~| up to {d2:g} / {abs(sens):.2f} = {d2 / abs(sens):.4f} rad, above "
        f"the {SCENARIO_1_BOUNDS.alpha_error_rad:g} rad bound: a lower bound for (7)",
        "(measured below).",
        "",
        "`observer.disturbance_model.{x,psi,delta}` (beyond the paper; default: none, observer "
        "(7)) adds",
        "each given angular frequency omega_j as two states d_j, d_j' (d_j'' = -omega_j^2 d_j) "
        "added to x2'",
        "of its channel; their amplitude and phase are estimated "
        "(`twsbr_core/disturbance_observer.py`).",
        f"With d1, d2 and alpha as states the x/psi part is observable (rank {rank} of {size},",
        "linearized at upright), and the output injection places the poles of the augmented "
        f"error at -{POLE_SPAN[0] * theta:g}",
        f"... -{POLE_SPAN[1] * theta:g} 1/s (theta = {theta:g}); alpha adapts as in (7). Scenario "
        "2 with its frequencies known",
        f"(`twsbr-simulate --scenario paper_scenario_2 {flags}`) against the scenario-1 bounds:",
        "",
        "| run | observer | fell | max \\|x - x_r\\| after 5 s [m] | alpha settle [s] "
        "| max \\|alpha-hat - alpha\\| from 2 s after the slope change [rad] "
        "| samples outside 0.005 rad there | scenario-1 bounds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (name, plant, observer), result in runs.items():
        m = result_metrics(result)
        verdict = run_verdict(result_series(result), m)
        settle = m["alpha_settle_s"]
        late_max, late_n, _ = after_settle(result) if not m["fell"] else (math.nan, 0, [])
        small = f"{late_max:.4f}" if late_max >= 1e-3 else f"{late_max:.1e}"
        late = f"{small} | {late_n}"
        if m["fell"]:
            late = "- | -"
        fell = "no"
        if m["fell"]:
            fell = f"yes (t = {verdict.fall_time_s:.2f} s)"
        label = OBSERVERS[observer]
        if observer != "7":
            label += f" ({_frequencies(result.scenario)} rad/s)"
        lines.append(
            f"| {name}/{plant} | {label} | {fell} | "
            f"{_fmt(m['x_max_abs_error_m'])} | "
            f"{'-' if m['fell'] else ('never' if settle is None else f'{settle:.2f}')} | "
            f"{late} | {verdict.result} |"
        )
    s1_run = simulate(load_scenario("paper_scenario_1"))
    s1_found = estimate_model(find_peaks(result_series(s1_run), make_model("physical")))
    s1_true = _frequencies(load_scenario("paper_scenario_1", known_frequencies(s1_run.scenario)))
    s2_found = runs[("paper_scenario_2", "physical", "estimated")].scenario
    s1_estimate = _frequencies(load_scenario("paper_scenario_1", frequency_overrides(s1_found)))
    lines += [
        "",
        "Known or estimated: `python -m twsbr_offline.frequencies RUN` finds the frequencies in "
        "a run with",
        "observer (7) (a run folder or its `timeseries.csv`, offline, from the graph or a "
        "robot): the peaks",
        "of the spectrum of eq. (1)'s residual along (7)'s own estimates, "
        "d/dt x2-hat - F - G u, per channel.",
        f"From scenario 2's run it finds {_frequencies(s2_found)} rad/s (x, psi, delta; true: "
        f"{_frequencies(load_scenario('paper_scenario_2', known_frequencies(s2)))}), the rows "
        "\"estimated\" above.",
        f"From scenario 1's it finds {s1_estimate} rad/s (true: {s1_true}): the strongest "
        "pitch peak is at d1's",
        "frequency; scenario 1's pitch disturbance (amplitude 0.02) is only the second "
        "(`--per-channel 2`).",
    ]
    s1_aware = runs[("paper_scenario_1", "physical", "known")]
    s1_metrics = result_metrics(s1_aware)
    s1_verdict = run_verdict(result_series(s1_aware), s1_metrics)
    s1_x = _fmt(s1_metrics["x_max_abs_error_m"])
    s1_outcome = (
        f"the robot falls at t = {s1_verdict.fall_time_s:.2f} s"
        if s1_metrics["fell"]
        else f"it balances; max |x - x_r| is {s1_x} m ({s1_verdict.result})"
    )
    s1_gain = _largest_gain("paper_scenario_1")
    s2_gain = _largest_gain("paper_scenario_2")
    paper_aware = runs[("paper_scenario_2", "paper", "known")]
    paper_max, paper_n, paper_times = after_settle(paper_aware)
    paper_est = runs[("paper_scenario_2", "paper", "estimated")]
    est_passed = run_verdict(result_series(paper_est), result_metrics(paper_est)).passed
    times = ", ".join(f"{v:.2f}" for v in paper_times)
    lines += [
        "",
        "On the derived model (the default plant) scenario 2 meets the bounds with the "
        "disturbance model.",
        "On the printed model with the known frequencies it balances and keeps x within the "
        f"bound, and the slope error is within {SCENARIO_1_BOUNDS.alpha_error_rad:g} rad",
        f"2 s after the ramp except for {paper_n} single "
        f"{'sample' if paper_n == 1 else 'samples'} (t = {times} s, up to "
        f"{paper_max:.4f} rad);",
        "the bound (within it from then on) reads them as a settle time of "
        f"{_fmt(result_metrics(paper_aware)['alpha_settle_s'], 2)} s; "
        + ("with the estimated ones it passes: the margin is that thin." if est_passed else
           "with the estimated ones likewise.")
        + " Measured, not analysed further.",
        "Scenario 1's disturbances are pi times faster (3 pi, 2 pi, 5 pi rad/s, at or above the "
        "observer's",
        f"poles): the injection gain grows to {s1_gain:.3g} (largest entry of L; "
        f"{s2_gain:.3g} for scenario 2), and from",
        "scenario 1's start (psi(0) = 0.5 rad, the paper's wrong x-hat(0)) on the derived "
        f"model {s1_outcome}.",
        "The disturbance model is for known, slow sinusoids; the default stays observer (7).",
        "",
    ]
    return lines, runs


def _largest_gain(name: str) -> float:
    """Largest |entry| of the disturbance observer's injection gain L for ``name``'s
    frequencies (derived model, default theta)."""
    scenario = load_scenario(name, known_frequencies(load_scenario(name)))
    oscillators = scenario.disturbance_model.oscillators
    gain = observer_gain(make_model("physical"), oscillators, scenario.observer.theta)
    return float(np.max(np.abs(gain)))


def _x_bound_section(runs: dict[tuple[str, str, str], SimulationResult]) -> list[str]:
    s2 = load_scenario("paper_scenario_2")
    peaks = {}
    for plant in PLANTS:
        model = make_model(plant)
        a, b = linearize_at_upright(model)
        peaks[("lqr", plant)] = x_peak(a - b @ lqr_gain(model), s2)
        peaks[("coupled", plant)] = x_peak(closed_loop_jacobian(model, ControllerConfig()), s2)
    x_of = {k: result_metrics(r)["x_max_abs_error_m"] for k, r in runs.items()}
    return [
        "### 7. The x bound of scenario 2 is feasible",
        "",
        "With the true state fed back (no observer) and the law linearized at rest upright, "
        "the steady-state",
        "response of x to scenario 2's d1 and d2 (both entering x2' as in eq. (1)) peaks at:",
        "",
        "| law | derived model [m] | printed model [m] |",
        "|---|---|---|",
        f"| LQR baseline | {peaks[('lqr', 'physical')]:.3f} | {peaks[('lqr', 'paper')]:.3f} |",
        f"| coupled (default) | {peaks[('coupled', 'physical')]:.3f} "
        f"| {peaks[('coupled', 'paper')]:.3f} |",
        "",
        f"All below {SCENARIO_1_BOUNDS.x_error_m:g} m. In closed loop with observer (7) the "
        "coupled law reaches "
        f"{_fmt(x_of[('paper_scenario_2', 'physical', '7')])} m on the derived",
        f"model and {_fmt(x_of[('paper_scenario_2', 'paper', '7')])} m on the printed one; "
        "with the disturbance model "
        f"{_fmt(x_of[('paper_scenario_2', 'physical', 'known')])} m and",
        f"{_fmt(x_of[('paper_scenario_2', 'paper', 'known')])} m (section 6). What pushes x past "
        "the bound with (7) is the",
        "estimation error (d1 is unmatched: one torque for x and psi, so x moves while psi is "
        "held), not the bound.",
        "",
    ]


def _deviation_table(runs: dict[tuple[str, str, str], SimulationResult]) -> list[str]:
    bounds, obs = ProlongationBounds(), ObserverConfig()
    ctrl = ControllerConfig()
    default_runs = [
        simulate(load_scenario("paper_scenario_1")),
        runs[("paper_scenario_2", "physical", "7")],
    ]
    alpha_max = max(float(np.max(np.abs(r.column("alpha_hat")))) for r in default_runs)
    p_max = max(float(np.max(r.column("P"))) for r in default_runs)
    s1 = default_runs[0]
    late = s1.column("t") > 5.0
    x_hat_err = float(np.max(np.abs(s1.column("x_hat")[late] - s1.column("x")[late])))
    top_rate = tunable("rate").range.high
    rows = [
        ("pitch row of model (1): slope term of f2 and g21 (section 1)",
         "`twsbr_core/models.py` (`PhysicalModel`)",
         "the printed row is not the robot's dynamics (it gains energy)",
         "`--plant paper` (`plant.model: paper`, `control.model: paper`)"),
        ("law (21) with (45) replaced by a coupled sliding surface (sections 2, 4)",
         "`twsbr_core/control.py`, `kernels.sliding_mode_command`",
         "(45) cannot stabilize the x/psi pair",
         "`--control-law paper` (`control.law: paper`)"),
        ("psi_ref: the exact equilibrium instead of (18) (sections 3, 5)",
         "`twsbr_core/reference.py`, `kernels.derived_equilibrium_pitch`",
         "(18) is dimensionally inconsistent and 3 % off",
         "`control.psi_reference: paper`"),
        ("S of (19) from x-hat_1 where (19) prints x_1 (the measured position)",
         "`kernels.sliding_mode_command` (both laws take the estimate)",
         "the controller node takes the observer's output only; in scenario 1 max "
         f"\\|x-hat - x\\| after 5 s is {x_hat_err:.1e} m",
         "not selectable"),
        ("K of (7) = output_gain I3 = I3", "`ObserverConfig.output_gain`",
         "the paper never gives K", f"`observer.output_gain` (default {obs.output_gain:g})"),
        (f"alpha-hat projected on Theta = [-{bounds.alpha:g}, {bounds.alpha:g}] rad after "
         "each RK4 substep",
         "`kernels.adaptive_observer_integrate`",
         "not in (7); keeps alpha-hat where the prolongation is defined (shipped runs: max "
         f"\\|alpha-hat\\| = {alpha_max:.3f} rad, inactive)",
         f"`control.bounds.alpha` up to {tunable('control.bounds.alpha').range.high:.4g} rad "
         "(also the prolongation's bound)"),
        (f"P of (7) capped at p_max = {obs.p_max:g}", "`kernels.adaptive_observer_integrate`",
         "P' = theta P grows without limit when C Y fades; the cap keeps RK4 stable (shipped "
         f"runs: max P = {p_max:.3f}, inactive)",
         "`ObserverConfig.p_max` (not a scenario key)"),
        (f"prolongation bounds X, Theta: \\|psi\\| {bounds.psi:g} rad, \\|psi'\\| "
         f"{bounds.psi_dot:g} rad/s, \\|alpha\\| {bounds.alpha:g} rad",
         "`twsbr_core/prolongation.py`", "the paper gives no numbers",
         "`control.bounds.psi`, `.psi_dot`, `.alpha`"),
        ("d(t) in m/s^2 and rad/s^2 (added to x2'), printed in N m", "`twsbr_core/plant.py`",
         "d enters x2' of (1), an acceleration", "not selectable"),
        (f"per-wheel torque limit {ctrl.torque_limit:g} N m", "`control.torque_limit`",
         "the paper gives none; motors have one",
         f"`control.torque_limit: {tunable('control.torque_limit').range.high:g}`"),
        (f"sampled at {Scenario('s', 1.0).control_rate:g} Hz, zero-order hold; (7) by RK4 "
         "substeps", "`twsbr_core/loop.py`, `kernels`",
         "a digital controller (the paper: continuous Simulink)",
         f"`rate` up to {top_rate:g} Hz, `observer.max_substep`"),
        ("noise \"of power 1e-9\" as Simulink's band-limited white noise (variance power x "
         "rate)", "`plant.MeasurementNoise`", "the paper names only the power",
         "`noise.power`"),
        ("slope profile, x and yaw moves, their times and values", "`scenarios/*.yaml`",
         "the paper shows them only in figures", "the scenario keys `slope.*`, `reference.*`"),
        ("observer (7) with d(t) as oscillator states (section 6)",
         "`twsbr_core/disturbance_observer.py`", "beyond the paper; off by default",
         "default (no `observer.disturbance_model.*` frequency)"),
    ]  # fmt: skip
    lines = [
        "### Every deviation from the print",
        "",
        "| what | where | why | the printed behaviour |",
        "|---|---|---|---|",
    ]
    lines += [f"| {what} | {where} | {why} | {how} |" for what, where, why, how in rows]
    lines.append("")
    return lines


def render() -> str:
    """The markdown section between the markers."""
    lines = [
        BEGIN,
        "",
        "_Generated by `python -m twsbr_offline.deviations --readme README.md`; every number "
        "below is computed._",
        "",
    ]
    lines += _eq18_section()
    scenario_2, runs = _scenario_2_section()
    lines += scenario_2
    lines += _x_bound_section(runs)
    lines += _deviation_table(runs)
    lines.append(END)
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m twsbr_offline.deviations", description=__doc__)
    parser.add_argument("--readme", help="rewrite this README's generated section")
    args = parser.parse_args(argv)
    section = render()
    if args.readme:
        with open(args.readme, encoding="utf-8") as f:
            text = f.read()
        with open(args.readme, "w", encoding="utf-8") as f:
            f.write(replace_section(text, section, BEGIN, END))
    else:
        sys.stdout.write(section + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["BEGIN", "END", "known_frequencies", "main", "render", "slope_sensitivity", "x_peak"]
