"""Monte Carlo robustness runs: sample scenario variations, simulate them, summarize.

``twsbr-montecarlo --scenario NAME|FILE --n N [--vary NAME=DIST ...] --out DIR`` draws N
variations of one scenario, runs them through :func:`twsbr_offline.batch.simulate_batch` (the
same closed loop as ``twsbr-simulate``), and writes, all or nothing::

    DIR/runs.csv        one row per run: index, noise_seed, the sampled values, success,
                        then the metrics (see RUN_COLUMNS); empty field = undefined
    DIR/summary.json    success rate, percentiles of every numeric column, N, seed, specs
    DIR/figures/*.png   histograms of the main metrics and of each varied quantity
                        (successful and failed runs stacked), unless --no-figures

The ``--vary`` language
-----------------------
One spec per option, ``NAME=DIST`` (spaces allowed around tokens)::

    DIST := uniform(LOW, HIGH)     LOW <= v < HIGH, LOW < HIGH
          | normal(MEAN, STD)      Gaussian, STD > 0 (unbounded: a draw outside the
                                   quantity's domain is an error naming the spec and run)
          | choice(V1, V2, ...)    one of the values, equally likely
          | constant(V) | V        always V

Numbers are Python float literals (``-0.3``, ``1e-9``). NAME is one of (SI units):

=====================  ===============================================================
``mismatch.FIELD``     true robot = nominal * factor for a field of RobotParameters
                       (``M_p``, ``M_r``, ``D``, ``L``, ``R``, ``g``, ``J_p``, ``J_delta``,
                       ``J_r``, ...); replaces the scenario's factor; the controller keeps
                       the nominal parameters. Factor > 0.
``slope``              final slope [rad] (positive uphill, negative downhill): the
                       scenario's slope profile becomes one change from its initial value
                       to this value at ``slope_time`` over ``slope_ramp``. |v| < pi/2.
``slope_time``         time of that change [s] (default: the scenario's first slope change,
                       or half the duration if it has none). >= 0.
``slope_ramp``         ramp duration of that change [s] (default: the scenario's first
                       change's, or 1 s). >= 0; 0 = a step.
``disturbance_scale``  factor on every disturbance amplitude of the scenario [-] (any
                       sign; 0 removes them).
``noise_power``        measurement-noise power [SI^2 s] (Simulink's band-limited white
                       noise: variance power / control period per sample). >= 0.
``initial.C``          initial true state component C [m, rad, m/s, rad/s], C one of
                       ``x psi delta x_dot psi_dot delta_dot`` (``initial.psi`` = the lean).
``estimate.C``         the observer's initial estimate of component C (same names).
=====================  ===============================================================

Every run gets its own measurement-noise seed (``noise_seed`` column), so noisy runs differ.

Reproducibility: the value of quantity NAME in run i is drawn from
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(i, crc32(b"vary:" + NAME))))``, so
it depends only on (seed, i, NAME): the same with any N, any chunking, any batch size, and
adding or removing another spec does not change it.

Default set (used when no ``--vary`` is given; the examples of issue 7)::

    mismatch.M_p=uniform(0.8,1.2)   body mass +-20 %
    mismatch.J_p=uniform(0.8,1.2)   body pitch inertia +-20 %
    slope=uniform(-0.3,0.3)         final slope, up or down, at the scenario's slope time
    disturbance_scale=uniform(0,2)  0 to 2x the scenario's disturbance amplitudes
    noise_power=choice(0,1e-9)      noiseless or scenario 2's noise
    initial.psi=uniform(-0.5,0.5)   initial lean [rad]

Success of a run: it did not fall (|psi| <= 1 rad throughout) and max |x - x_r| after the
5 s transient (``x_max_abs_error_m``) < 0.1 m.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import math
import re
import sys
import time as wallclock
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twsbr_core.params import ConfigError, RobotParameters
from twsbr_core.plant import SlopeChange, SlopeProfile
from twsbr_core.scenario import Scenario, load_scenario

from .metrics import (
    TRANSIENT_S,
    final_mean_offset,
    result_metrics,
    result_series,
    torque_total_variation,
)
from .simulation import SimulationResult

PROG = "twsbr-montecarlo"

#: A run succeeds when it does not fall and max |x - x_r| after the transient is below this [m].
SUCCESS_X_ERROR_M = 0.1

#: The default ``--vary`` set (see the module docstring).
DEFAULT_VARY = (
    "mismatch.M_p=uniform(0.8,1.2)",
    "mismatch.J_p=uniform(0.8,1.2)",
    "slope=uniform(-0.3,0.3)",
    "disturbance_scale=uniform(0,2)",
    "noise_power=choice(0,1e-9)",
    "initial.psi=uniform(-0.5,0.5)",
)

#: Percentiles of every numeric column in summary.json.
PERCENTILES = (5, 50, 95)

STATE_NAMES = ("x", "psi", "delta", "x_dot", "psi_dot", "delta_dot")
STATE_UNITS = ("m", "rad", "rad", "m/s", "rad/s", "rad/s")
_ROBOT_FIELDS = tuple(f.name for f in dataclasses.fields(RobotParameters))


# --------------------------------------------------------------------------------------------
# Specs.
@dataclass(frozen=True)
class Quantity:
    """A quantity ``--vary`` can sample: its domain check and unit (for messages and docs)."""

    name: str
    unit: str
    check: Callable[[float], bool]
    domain: str


def _quantity(name: str) -> Quantity | None:
    """The quantity NAME, or None if there is none (see the module docstring)."""
    finite = math.isfinite
    if name.startswith("mismatch."):
        if name[len("mismatch.") :] not in _ROBOT_FIELDS:
            return None
        return Quantity(name, "-", lambda v: finite(v) and v > 0, "> 0")
    prefix, _, component = name.partition(".")
    if prefix in ("initial", "estimate") and component:
        if component not in STATE_NAMES:
            return None
        return Quantity(name, STATE_UNITS[STATE_NAMES.index(component)], finite, "finite")
    simple = {
        "slope": Quantity(name, "rad", lambda v: finite(v) and abs(v) < math.pi / 2, "|v| < pi/2"),
        "slope_time": Quantity(name, "s", lambda v: finite(v) and v >= 0, ">= 0"),
        "slope_ramp": Quantity(name, "s", lambda v: finite(v) and v >= 0, ">= 0"),
        "disturbance_scale": Quantity(name, "-", finite, "finite"),
        "noise_power": Quantity(name, "SI^2 s", lambda v: finite(v) and v >= 0, ">= 0"),
    }
    return simple.get(name)


def quantity_names() -> list[str]:
    """Every NAME ``--vary`` accepts (``C`` = a state component, FIELD = a robot parameter)."""
    return [
        *(f"mismatch.{f}" for f in _ROBOT_FIELDS),
        "slope",
        "slope_time",
        "slope_ramp",
        "disturbance_scale",
        "noise_power",
        *(f"initial.{c}" for c in STATE_NAMES),
        *(f"estimate.{c}" for c in STATE_NAMES),
    ]


@dataclass(frozen=True)
class Distribution:
    """One of uniform(low, high), normal(mean, std), choice(v1, ...), constant(v)."""

    kind: str
    args: tuple[float, ...]

    def sample(self, rng: np.random.Generator) -> float:
        """One draw from ``rng`` (a constant draws nothing)."""
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "normal":
            return float(rng.normal(self.args[0], self.args[1]))
        if self.kind == "choice":
            return self.args[int(rng.integers(len(self.args)))]
        return self.args[0]

    def support(self) -> tuple[float, ...]:
        """Values that bound the draws (to check a domain before sampling; empty: unbounded)."""
        return () if self.kind == "normal" else self.args

    def __str__(self) -> str:
        return f"{self.kind}({','.join(repr(a) for a in self.args)})"


#: kind -> (number of arguments (None: one or more), check: a problem description or None).
_KINDS: dict[str, tuple[int | None, Callable[[tuple[float, ...]], str | None]]] = {
    "uniform": (2, lambda a: None if a[0] < a[1] else "needs LOW < HIGH"),
    "normal": (2, lambda a: None if a[1] > 0 else "needs STD > 0"),
    "choice": (None, lambda a: None),
    "constant": (1, lambda a: None),
}

_SPEC = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_.]*)\s*=\s*(.*?)\s*$")
_CALL = re.compile(r"^([a-z]+)\s*\((.*)\)$")


@dataclass(frozen=True)
class VarySpec:
    """``NAME=DIST``: quantity ``name`` drawn from ``distribution``."""

    name: str
    distribution: Distribution

    def __str__(self) -> str:
        return f"{self.name}={self.distribution}"


def _number(token: str, spec: str) -> float:
    try:
        value = float(ast.literal_eval(token.strip()))
    except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
        raise ConfigError(f"--vary {spec!r}: {token.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"--vary {spec!r}: {token.strip()!r} is not finite")
    return value


def parse_spec(text: str) -> VarySpec:
    """Parse one ``NAME=DIST`` spec (grammar in the module docstring).

    Raises:
        ConfigError: naming the spec and what is wrong with it (unknown quantity, unknown
            distribution, wrong number of arguments, bad number, bounds outside the domain).
    """
    match = _SPEC.match(text)
    if not match:
        raise ConfigError(f"--vary {text!r}: expected NAME=DIST, e.g. slope=uniform(-0.3,0.3)")
    name, body = match.groups()
    quantity = _quantity(name)
    if quantity is None:
        raise ConfigError(f"--vary {text!r}: unknown quantity {name!r}; one of {quantity_names()}")
    call = _CALL.match(body)
    if call:
        kind, inner = call.groups()
        if kind not in _KINDS:
            raise ConfigError(
                f"--vary {text!r}: unknown distribution {kind!r}; one of {sorted(_KINDS)}"
            )
        args = tuple(_number(tok, text) for tok in inner.split(",")) if inner.strip() else ()
    elif body and "(" not in body:
        kind, args = "constant", (_number(body, text),)
    else:
        raise ConfigError(f"--vary {text!r}: expected DIST like uniform(LOW,HIGH) after '='")
    count, check = _KINDS[kind]
    if (count is None and not args) or (count is not None and len(args) != count):
        wanted = "one or more" if count is None else str(count)
        raise ConfigError(f"--vary {text!r}: {kind} takes {wanted} argument(s), got {len(args)}")
    problem = check(args)
    if problem:
        raise ConfigError(f"--vary {text!r}: {kind} {problem}")
    distribution = Distribution(kind, args)
    bad = [v for v in distribution.support() if not quantity.check(v)]
    if bad:
        raise ConfigError(
            f"--vary {text!r}: {name} must be {quantity.domain}, but {bad[0]!r} is allowed"
        )
    return VarySpec(name, distribution)


def parse_specs(texts: Iterable[str]) -> tuple[VarySpec, ...]:
    """Parse several specs; a quantity named twice is an error."""
    specs = tuple(parse_spec(t) for t in texts)
    names = [s.name for s in specs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"--vary: {twice} given more than once")
    return specs


# --------------------------------------------------------------------------------------------
# Sampling.
@dataclass(frozen=True)
class Draw:
    """The sampled values of run ``index`` (quantity name -> value, SI) and its noise seed."""

    index: int
    values: Mapping[str, float]
    noise_seed: int


def _rng(seed: int, index: int, key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, key)))


def _name_key(name: str) -> int:
    return zlib.crc32(b"vary:" + name.encode("utf-8"))


def sample_draws(specs: Sequence[VarySpec], seed: int, n: int, start: int = 0) -> list[Draw]:
    """Draws of runs ``start`` .. ``start + n - 1``; run i's values depend on (seed, i) only.

    Raises:
        ConfigError: a normal draw fell outside its quantity's domain (names spec and run).
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    draws = []
    for index in range(start, start + n):
        values = {}
        for spec in specs:
            value = spec.distribution.sample(_rng(seed, index, _name_key(spec.name)))
            quantity = _quantity(spec.name)
            if quantity is not None and not quantity.check(value):
                raise ConfigError(
                    f"--vary {str(spec)!r}: run {index} drew {value!r}, "
                    f"but {spec.name} must be {quantity.domain}"
                )
            values[spec.name] = value
        # spawn_key (i,) for the noise seed, (i, crc32) for the quantities: never the same.
        noise_seed = int(np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1)[0])
        draws.append(Draw(index, values, noise_seed))
    return draws


# --------------------------------------------------------------------------------------------
# Scenarios.
def _slope_profile(base: Scenario, values: Mapping[str, float]) -> SlopeProfile:
    changes = base.slope.changes
    first = changes[0] if changes else None
    final = changes[-1].value if changes else base.slope.initial
    change = SlopeChange(
        values.get("slope_time", first.time if first else base.duration / 2),
        values.get("slope", final),
        values.get("slope_ramp", first.duration if first else 1.0),
    )
    return SlopeProfile(base.slope.initial, (change,))


def _with_components(
    vector: Sequence[float], values: Mapping[str, float], prefix: str
) -> tuple[float, ...]:
    """``vector`` (state order) with the components ``prefix.C`` found in ``values``."""
    return tuple(values.get(f"{prefix}.{c}", v) for c, v in zip(STATE_NAMES, vector))


def scenario_for_draw(base: Scenario, draw: Draw) -> Scenario:
    """``base`` with the sampled values of ``draw`` (and its noise seed) applied.

    Only the fields a quantity names change: mismatch (the true robot; ``robot``, the
    controller's nominal parameters, stays), slope, disturbance amplitudes, noise power,
    initial state, observer initial estimate; the name gets ``#index``.
    """
    values = draw.values
    changes: dict[str, Any] = {"name": f"{base.name}#{draw.index}", "noise_seed": draw.noise_seed}
    mismatch = {k[len("mismatch.") :]: v for k, v in values.items() if k.startswith("mismatch.")}
    if mismatch:
        changes["mismatch"] = {**base.mismatch, **mismatch}
    if any(k in values for k in ("slope", "slope_time", "slope_ramp")):
        changes["slope"] = _slope_profile(base, values)
    if "disturbance_scale" in values:
        scale = values["disturbance_scale"]
        changes["disturbance"] = tuple(
            dataclasses.replace(d, amplitude=d.amplitude * scale) for d in base.disturbance
        )
    if "noise_power" in values:
        changes["noise_power"] = values["noise_power"]
    initial = _with_components(base.initial_state, values, "initial")
    if initial != base.initial_state:
        changes["initial_state"] = initial
    estimate = _with_components(base.observer.initial_estimate, values, "estimate")
    if estimate != base.observer.initial_estimate:
        changes["observer"] = dataclasses.replace(base.observer, initial_estimate=estimate)
    return dataclasses.replace(base, **changes)


# --------------------------------------------------------------------------------------------
# Metrics per run and the summary.
#: Metric columns of runs.csv after index, noise_seed, the sampled values, success.
METRIC_COLUMNS = (
    "fell",
    "x_max_abs_error_m",
    "x_rms_error_m",
    "x_final_offset_m",
    "psi_ref_max_abs_error_rad",
    "delta_max_abs_error_rad",
    "alpha_final_abs_error_rad",
    "alpha_settle_s",
    "velocity_rmse.x_dot",
    "velocity_rmse.psi_dot",
    "velocity_rmse.delta_dot",
    "torque_max_abs_Nm.c_psi",
    "torque_max_abs_Nm.c_delta",
    "torque_max_abs_Nm.c_left",
    "torque_max_abs_Nm.c_right",
    "wheel_torque_peak_Nm",
    "wheel_torque_peak_late_Nm",
    "torque_variation_Nm",
    "torque_variation_Nm_per_s",
    "sim_seconds",
)

#: Metrics drawn as histograms (figures/hist_<name>.png).
HISTOGRAM_METRICS = (
    "x_max_abs_error_m",
    "x_final_offset_m",
    "alpha_final_abs_error_rad",
    "wheel_torque_peak_Nm",
    "wheel_torque_peak_late_Nm",
    "torque_variation_Nm_per_s",
)


def run_metrics(result: SimulationResult) -> dict[str, Any]:
    """The metric columns of one run (:data:`METRIC_COLUMNS`), SI units, None = undefined.

    On top of :func:`~twsbr_offline.metrics.result_metrics` (flattened with ``.``):

    - ``x_final_offset_m``: |mean(x - x_r)| over the last 2 s (the slope hold); None if fell.
    - ``wheel_torque_peak_Nm``: max(|C_L|, |C_R|) over the run; ``_late_``: after the 5 s
      transient (None if the run ended or fell first).
    - ``torque_variation_Nm`` / ``_per_s``: total variation of C_psi and C_delta after the
      transient (chattering; :func:`~twsbr_offline.metrics.torque_total_variation`).

    The alpha metrics are None for a run that fell (its "final" estimate is that of the fall)
    and with law ``lqr`` (no slope estimate: alpha-hat is always 0).
    ``wall_seconds`` is left out, so the same seed gives the same numbers.
    """
    metrics = result_metrics(result)
    series = result_series(result)
    flat: dict[str, Any] = {}
    for key, value in metrics.items():
        if isinstance(value, Mapping):
            flat.update({f"{key}.{k}": v for k, v in value.items()})
        else:
            flat[key] = value
    fell = bool(flat["fell"])
    flat["x_final_offset_m"] = None if fell else final_mean_offset(series, "x", "x_r")
    wheels = [flat["torque_max_abs_Nm.c_left"], flat["torque_max_abs_Nm.c_right"]]
    wheels = [w for w in wheels if w is not None]
    flat["wheel_torque_peak_Nm"] = max(wheels) if wheels else None
    late = series["t"] > TRANSIENT_S
    flat["wheel_torque_peak_late_Nm"] = (
        float(np.max(np.abs(np.concatenate([series["c_left"][late], series["c_right"][late]]))))
        if late.any()
        else None
    )
    flat["torque_variation_Nm"], flat["torque_variation_Nm_per_s"] = torque_total_variation(series)
    if fell or result.scenario.controller.law == "lqr":
        flat["alpha_final_abs_error_rad"] = flat["alpha_settle_s"] = None
    return {name: flat.get(name) for name in METRIC_COLUMNS}


def is_success(metrics: Mapping[str, Any]) -> bool:
    """No fall and ``x_max_abs_error_m`` < :data:`SUCCESS_X_ERROR_M` (undefined: failure)."""
    x_error = metrics.get("x_max_abs_error_m")
    return not metrics["fell"] and x_error is not None and x_error < SUCCESS_X_ERROR_M


@dataclass
class MonteCarloResult:
    """Rows of runs.csv (column name -> value) and the wall time of the whole set [s]."""

    columns: tuple[str, ...]
    rows: list[dict[str, Any]]
    wall_seconds: float


def run_draws(
    base: Scenario,
    draws: Sequence[Draw],
    *,
    progress: Callable[[float], None] | None = None,
    chunk_size: int = 64,
) -> list[dict[str, Any]]:
    """Simulate ``base`` with each draw; one runs.csv row (column -> value) per draw, in order.

    Time series are dropped as soon as their metrics are computed; scenarios are built and
    handed to :func:`~twsbr_offline.batch.simulate_batch` ``chunk_size`` at a time.
    """
    from .batch import simulate_batch

    rows: list[dict[str, Any]] = []
    total = len(draws)
    for first in range(0, total, chunk_size):
        chunk = draws[first : first + chunk_size]

        def chunk_progress(fraction: float, first: int = first, size: int = len(chunk)) -> None:
            if progress is not None:
                progress((first + fraction * size) / total)

        scenarios = [scenario_for_draw(base, d) for d in chunk]
        results = simulate_batch(scenarios, progress=chunk_progress, chunk_size=chunk_size)
        # Exhaust the iterator (zip would stop before its last progress call).
        for i, result in enumerate(results):
            draw = chunk[i]
            metrics = run_metrics(result)
            row = {"index": draw.index, "noise_seed": draw.noise_seed, **draw.values}
            rows.append({**row, "success": is_success(metrics), **metrics})
    return rows


def run_montecarlo(
    base: Scenario,
    specs: Sequence[VarySpec],
    n: int,
    seed: int,
    *,
    progress: Callable[[float], None] | None = None,
    chunk_size: int = 64,
) -> MonteCarloResult:
    """Sample ``n`` variations of ``base`` with ``seed``, simulate them, tabulate the metrics."""
    if n < 1:
        raise ConfigError(f"--n must be >= 1, got {n}")
    start = wallclock.perf_counter()
    columns = ("index", "noise_seed", *(s.name for s in specs), "success", *METRIC_COLUMNS)
    draws = sample_draws(specs, seed, n)
    rows = run_draws(base, draws, progress=progress, chunk_size=chunk_size)
    return MonteCarloResult(columns, rows, wallclock.perf_counter() - start)


def percentiles(values: Iterable[Any]) -> dict[str, Any]:
    """n (finite values), p5, p50, p95, max, mean of the finite numbers among ``values``."""
    finite = np.array(
        [float(v) for v in values if v is not None and math.isfinite(float(v))], dtype=float
    )
    stats: dict[str, Any] = {"n": int(finite.size)}
    for p in PERCENTILES:
        stats[f"p{p}"] = float(np.percentile(finite, p)) if finite.size else None
    stats["max"] = float(finite.max()) if finite.size else None
    stats["mean"] = float(finite.mean()) if finite.size else None
    return stats


def summarize(
    mc: MonteCarloResult,
    *,
    base: Scenario,
    specs: Sequence[VarySpec],
    seed: int,
) -> dict[str, Any]:
    """The summary.json mapping: run set, success rate, percentiles of each numeric column."""
    from .cli import scenario_block

    n = len(mc.rows)
    successes = sum(1 for r in mc.rows if r["success"])
    numeric = [c for c in mc.columns if c not in ("index", "noise_seed", "success", "fell")]
    return {
        "scenario": scenario_block(base),
        "law": base.controller.law,
        "n": n,
        "seed": seed,
        "vary": [str(s) for s in specs],
        "success_rule": f"not fell and x_max_abs_error_m < {SUCCESS_X_ERROR_M} m",
        "success_rate": successes / n if n else None,
        "successes": successes,
        "fell": sum(1 for r in mc.rows if r["fell"]),
        "percentiles": {c: percentiles(r[c] for r in mc.rows) for c in numeric},
        "wall_seconds": mc.wall_seconds,
    }


# --------------------------------------------------------------------------------------------
# Output files.
def _csv_field(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    value = float(value)
    return "" if math.isnan(value) else repr(value)


def write_runs_csv(path: Path, mc: MonteCarloResult) -> None:
    """runs.csv: a header of column names, one row per run (booleans 1/0, floats round-trip)."""
    lines = [",".join(mc.columns)]
    lines += [",".join(_csv_field(row[c]) for c in mc.columns) for row in mc.rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def read_runs_csv(path: Path) -> list[dict[str, float | None]]:
    """runs.csv back as rows of floats (None for empty fields)."""
    text = Path(path).read_text(encoding="utf-8").splitlines()
    names = text[0].split(",")
    return [
        {k: (float(v) if v else None) for k, v in zip(names, line.split(","))} for line in text[1:]
    ]


def write_histograms(
    mc: MonteCarloResult, out_dir: Path, specs: Sequence[VarySpec], title: str
) -> list[Path]:
    """figures/hist_<metric>.png and vary_<quantity>.png (success / failure stacked)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .figures import DPI, FIGSIZE

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    columns = [(f"hist_{m}", m, m) for m in HISTOGRAM_METRICS]
    for spec in specs:
        unit = _quantity(spec.name).unit  # type: ignore[union-attr]  # parsed: it exists
        columns.append((f"vary_{spec.name.replace('.', '_')}", spec.name, f"{spec.name} [{unit}]"))
    for stem, column, label in columns:
        groups = []
        for ok in (True, False):
            values = [r[column] for r in mc.rows if bool(r["success"]) == ok]
            groups.append(np.array([v for v in values if v is not None], dtype=float))
        groups = [g[np.isfinite(g)] for g in groups]
        fig = Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        if any(g.size for g in groups):
            everything = np.concatenate(groups)
            bins = np.histogram_bin_edges(everything, bins=min(30, max(5, everything.size // 3)))
            ax.hist(
                groups,
                bins=bins,
                stacked=True,
                color=["C0", "C3"],
                label=[f"success ({groups[0].size})", f"failure ({groups[1].size})"],
            )
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no defined values", ha="center", transform=ax.transAxes)
        ax.set(xlabel=label, ylabel="runs", title=f"{title}: {column} ({len(mc.rows)} runs)")
        ax.grid(True, alpha=0.3)
        path = out_dir / f"{stem}.png"
        fig.savefig(path, dpi=DPI)
        written.append(path)
    return written


# --------------------------------------------------------------------------------------------
# Command line.
def _error(message: str) -> int:
    from .cli import _error as report

    return report(message, PROG)


#: Scenario keys that are no flags here: every run draws its own noise seed.
NOT_FLAGS = ("noise.seed",)


def build_parser() -> argparse.ArgumentParser:
    """The ``twsbr-montecarlo`` parser (errors raise, as in :mod:`twsbr_offline.cli`)."""
    from .cli import _Parser, add_plant_flag, add_scenario_flags

    parser = _Parser(
        prog=PROG,
        description="Monte Carlo robustness runs of a twsbr scenario (see the module docstring "
        "of twsbr_offline.montecarlo for the --vary language).",
    )
    parser.add_argument("--scenario", metavar="NAME|FILE", help="shipped scenario or YAML file")
    parser.add_argument("--n", type=int, metavar="N", help="number of runs")
    parser.add_argument(
        "--vary",
        action="append",
        metavar="NAME=DIST",
        help="a sampled quantity, e.g. slope=uniform(-0.3,0.3) (repeatable; default: "
        + " ".join(DEFAULT_VARY)
        + ")",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    add_plant_flag(parser)
    add_scenario_flags(parser, exclude=NOT_FLAGS)
    parser.add_argument("--chunk-size", type=int, default=64, help="robots per batch")
    parser.add_argument("--out", type=Path, metavar="DIR", help="output folder (replaced)")
    parser.add_argument("--no-figures", action="store_true", help="skip the histograms")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    parser.add_argument("--list-quantities", action="store_true", help="list --vary names")
    return parser


def format_summary(summary: Mapping[str, Any]) -> str:
    """A few lines for the terminal: success rate and p50/p95 of the main metrics."""
    lines = [
        f"{summary['scenario']['name']} (law {summary['law']}): {summary['n']} runs, seed "
        f"{summary['seed']}, {summary['wall_seconds']:.1f} s wall",
        f"  success: {summary['successes']}/{summary['n']} "
        f"({100 * summary['success_rate']:.0f} %), fell: {summary['fell']}",
    ]
    for name in HISTOGRAM_METRICS:
        p = summary["percentiles"][name]
        if p["n"]:
            lines.append(
                f"  {name}: p50 {p['p50']:.4g}, p95 {p['p95']:.4g}, max {p['max']:.4g} "
                f"({p['n']} runs)"
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-montecarlo``: 0 success, 2 bad command line or scenario."""
    from .cli import parse_command_line, scenario_overrides

    args = parse_command_line(build_parser(), argv, PROG)
    if isinstance(args, int):
        return args
    if args.list_quantities:
        for name in quantity_names():
            quantity = _quantity(name)
            assert quantity is not None
            print(f"{name:22s} [{quantity.unit}] {quantity.domain}")
        return 0
    for flag, value in (("--scenario", args.scenario), ("--n", args.n), ("--out", args.out)):
        if value is None:
            return _error(f"{flag} is required")
    if args.n < 1 or args.chunk_size < 1 or args.seed < 0:
        return _error("--n and --chunk-size must be >= 1, --seed >= 0")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return _error(f"--out {out} exists and is not a folder")
    try:
        specs = parse_specs(args.vary if args.vary else DEFAULT_VARY)
        base = load_scenario(args.scenario, scenario_overrides(args))
        sample_draws(specs, args.seed, args.n)  # domain errors before any simulation
    except ConfigError as exc:
        return _error(str(exc))

    from .cli import progress_bar
    from .io import atomic_output_dir, write_json_atomic

    enabled = not args.quiet and sys.stderr.isatty()
    progress, bar = progress_bar(
        args.n,
        enabled,
        desc=PROG,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total} runs [{elapsed}<{remaining}]",
    )
    try:
        mc = run_montecarlo(
            base, specs, args.n, args.seed, progress=progress, chunk_size=args.chunk_size
        )
    finally:
        if bar is not None:
            bar.close()
    summary = summarize(mc, base=base, specs=specs, seed=args.seed)
    with atomic_output_dir(out) as tmp:
        write_runs_csv(tmp / "runs.csv", mc)
        write_json_atomic(tmp / "summary.json", summary)
        if not args.no_figures:
            write_histograms(mc, tmp / "figures", specs, base.name)
    if not args.quiet:
        print(format_summary(summary))
        print(f"wrote {out} (runs.csv, summary.json{'' if args.no_figures else ', figures'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
