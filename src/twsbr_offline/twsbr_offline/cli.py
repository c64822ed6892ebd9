"""``twsbr-simulate``: run one scenario offline and write its metrics, time series and figures.

Usage::

    twsbr-simulate --scenario NAME|FILE [--plant physical|paper] [--SCENARIO-KEY VALUE ...]
                   --out DIR [--no-figures] [--quiet]
    twsbr-simulate --list

Every scenario key with one value is a flag (``--rate 1000``, ``--control-law paper``,
``--observer-theta 12``, ``--duration 20``: :func:`twsbr_core.tunables.flag`).

Writes, all or nothing (a failed run leaves no DIR behind, an existing DIR untouched)::

    DIR/metrics.json     metrics.result_metrics(...) plus a "scenario" block
    DIR/timeseries.csv   one row per control sample, columns of simulation.COLUMNS (SI)
    DIR/figures/*.png    figures.write_figures(...), unless --no-figures

Exit codes: 0 success (also when the robot fell: see ``fell`` in metrics.json), 2 bad
scenario or command line (one line on stderr naming the problem).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from twsbr_core.models import MODELS
from twsbr_core.params import ConfigError
from twsbr_core.scenario import Scenario, load_scenario, shipped_scenarios
from twsbr_core.tunables import (
    RECORDS,
    SCENARIO_ROWS,
    add_flags,
    closest_flag,
    flag,
    flag_values,
)

PROG = "twsbr-simulate"


class _UsageError(Exception):
    """A command-line error (argparse's message, reported as one line)."""


class _Parser(argparse.ArgumentParser):
    """Errors raise :class:`_UsageError` (one line), no abbreviated flags (no synonyms), and an
    unknown flag is answered with the closest known one."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        unknown = re.match(r"unrecognized arguments: (.*)", message)
        if unknown:
            flags = [s for action in self._actions for s in action.option_strings]
            for token in unknown.group(1).split():
                close = closest_flag(token, flags) if token.startswith("--") else None
                if close:
                    message += f" (did you mean {close}?)"
                    break
        raise _UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description="Run a twsbr scenario offline (plant, adaptive observer, sliding-mode law).",
    )
    parser.add_argument(
        "--scenario", metavar="NAME|FILE", help="shipped scenario name (see --list) or a YAML file"
    )
    add_plant_flag(parser)
    add_scenario_flags(parser)
    parser.add_argument("--out", type=Path, metavar="DIR", help="output folder (replaced)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar and no summary (errors are still reported)",
    )
    parser.add_argument("--list", action="store_true", help="list the shipped scenarios")
    return parser


#: Scenario tunables that ``twsbr-simulate`` and ``twsbr-montecarlo`` take as flags: every key
#: with one value (not the lists of moves, slope changes and disturbances; not the metadata).
SCENARIO_FLAGS = tuple(
    name for name, row in SCENARIO_ROWS.items()
    if row.kind != RECORDS and name not in ("name", "description")
)


def add_plant_flag(parser: argparse.ArgumentParser, choices: Sequence[str] = ()) -> None:
    """``--plant``: not a tunable, a shorthand for plant.model and control.model together."""
    parser.add_argument(
        "--plant", choices=(*sorted(MODELS), *choices),
        help="the plant model, also the controller's internal model (plant.model and "
        "control.model together)",
    )


def add_scenario_flags(parser: argparse.ArgumentParser, exclude: Sequence[str] = ()) -> None:
    """The flags of :data:`SCENARIO_FLAGS` (minus ``exclude``), in a group of their own."""
    group = parser.add_argument_group(
        "scenario values", "Each sets one scenario key (flag = the key with '.' and '_' as '-'; "
        "unset: the scenario's value). See the README's parameter table.",
    )
    add_flags(group, [n for n in SCENARIO_FLAGS if n not in exclude])


def scenario_overrides(
    args: argparse.Namespace, names: Sequence[str] = SCENARIO_FLAGS
) -> dict[str, Any]:
    """The scenario values set by flags (``--plant`` expanded).

    Raises:
        ConfigError: ``--plant`` together with --plant-model or --control-model.
    """
    values = flag_values(args, names)
    plant = getattr(args, "plant", None)
    if plant in MODELS:
        both = [flag(n) for n in ("plant.model", "control.model") if n in values]
        if both:
            raise ConfigError(f"--plant sets plant.model and control.model: not with {both[0]}")
        values["plant.model"] = values["control.model"] = plant
    return values


def _error(message: str, prog: str = PROG) -> int:
    """Report ``prog: error: message`` as one line on stderr; return exit status 2."""
    first = " ".join(str(message).split())  # one line, whatever the message holds
    print(f"{prog}: error: {first}", file=sys.stderr)
    return 2


def parse_command_line(
    parser: argparse.ArgumentParser, argv: Sequence[str] | None, prog: str = PROG
) -> argparse.Namespace | int:
    """Parse ``argv`` with a parser whose errors raise (like :func:`build_parser`'s).

    Returns the namespace, or an exit code: 2 after a one-line usage error on stderr (as
    ``prog: error: ...``), 0 after ``--help``.
    """
    try:
        return parser.parse_args(argv)
    except _UsageError as exc:
        return _error(f"{exc} (see {prog} --help)", prog)
    except SystemExit as exc:  # --help
        return int(exc.code or 0)


def _list_scenarios() -> int:
    for name in shipped_scenarios():
        try:
            description = " ".join(load_scenario(name).description.split())
        except ConfigError as exc:
            description = f"(invalid: {exc})"
        print(f"{name:24s} {description}")
    return 0


def progress_bar(
    total: float, enabled: bool, **tqdm_options: Any
) -> tuple[Callable[[float], None] | None, Any]:
    """(callback, bar): ``callback(fraction)`` moves a tqdm bar on stderr to fraction * total.

    (None, None) unless ``enabled`` and tqdm is importable; close the bar when done.
    """
    if not enabled:
        return None, None
    try:
        from tqdm import tqdm
    except ImportError:
        return None, None
    bar = tqdm(total=total, file=sys.stderr, leave=False, **tqdm_options)

    def update(fraction: float) -> None:
        target = round(min(1.0, max(0.0, fraction)) * total, 6)
        if target > bar.n:
            bar.update(target - bar.n)

    return update, bar


def _progress_bar(scenario: Scenario, enabled: bool) -> tuple[Callable[[float], None] | None, Any]:
    """(callback, bar) for simulate(); (None, None) unless enabled and tqdm is importable."""
    return progress_bar(
        round(scenario.duration, 6),
        enabled,
        unit="s",
        desc=scenario.name,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s sim "
        "[{elapsed}<{remaining}]",
    )


def scenario_block(scenario: Scenario) -> dict[str, Any]:
    """The ``scenario`` entry of metrics.json (rate [Hz], duration [s] as requested)."""
    return {
        "name": scenario.name,
        "law": scenario.controller.law,
        "plant_model": scenario.plant_model,
        "control_model": scenario.control_model,
        "control_rate": scenario.control_rate,
        "duration": scenario.duration,
    }


def _fmt(value: Any, unit: str = "", digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.{digits}g}{' ' + unit if unit else ''}"


def format_summary(metrics: dict[str, Any]) -> str:
    """A few lines of the main metrics, for the terminal."""
    sc = metrics["scenario"]
    v = metrics["velocity_rmse"]
    c = metrics["torque_max_abs_Nm"]
    lines = [
        f"{sc['name']} (law {sc['law']}, plant {sc['plant_model']}, "
        f"{sc['control_rate']:g} Hz): {metrics['sim_seconds']:.2f} s simulated in "
        f"{_fmt(metrics['wall_seconds'], 's', 3)} wall",
        f"  fell: {'YES' if metrics['fell'] else 'no'}",
        f"  x - x_r after transient: max {_fmt(metrics['x_max_abs_error_m'], 'm')}, "
        f"rms {_fmt(metrics['x_rms_error_m'], 'm')}",
        f"  |psi - psi_ref| max {_fmt(metrics['psi_ref_max_abs_error_rad'], 'rad')}, "
        f"|delta - delta_r| max {_fmt(metrics['delta_max_abs_error_rad'], 'rad')}",
        f"  alpha-hat: final error {_fmt(metrics['alpha_final_abs_error_rad'], 'rad')}, "
        f"settle {_fmt(metrics['alpha_settle_s'], 's')}",
        f"  velocity RMSE: x' {_fmt(v['x_dot'], 'm/s')}, psi' {_fmt(v['psi_dot'], 'rad/s')}, "
        f"delta' {_fmt(v['delta_dot'], 'rad/s')}",
        f"  max |torque| [N m]: C_psi {_fmt(c['c_psi'])}, C_delta {_fmt(c['c_delta'])}, "
        f"C_L {_fmt(c['c_left'])}, C_R {_fmt(c['c_right'])}",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-simulate``; returns the exit code (see the module docstring)."""
    args = parse_command_line(build_parser(), argv)
    if isinstance(args, int):
        return args
    if args.list:
        return _list_scenarios()
    if not args.scenario:
        return _error("--scenario is required (or --list)")
    if args.out is None:
        return _error("--out DIR is required")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return _error(f"--out {out} exists and is not a folder")
    try:
        scenario = load_scenario(args.scenario, scenario_overrides(args))
    except ConfigError as exc:
        return _error(str(exc))

    # Heavy imports after the cheap checks, so errors come back fast.
    from .figures import write_figures
    from .io import atomic_output_dir, write_json_atomic, write_timeseries_csv
    from .metrics import result_metrics, result_series
    from .simulation import simulate

    progress, bar = _progress_bar(scenario, enabled=not args.quiet and sys.stderr.isatty())
    try:
        result = simulate(scenario, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    metrics = result_metrics(result)
    metrics["scenario"] = scenario_block(scenario)
    series = result_series(result)

    figure_set = None
    with atomic_output_dir(out) as tmp:
        write_json_atomic(tmp / "metrics.json", metrics)
        write_timeseries_csv(tmp / "timeseries.csv", series)
        if not args.no_figures:
            figure_set = write_figures(series, tmp / "figures", title=scenario.name)

    if not args.quiet:
        print(format_summary(metrics))
        n_fig = "no figures" if figure_set is None else f"{len(figure_set.written)} figures"
        print(f"wrote {out} (metrics.json, timeseries.csv, {n_fig})")
        if figure_set is not None:
            for name, reason in figure_set.skipped.items():
                print(f"  figure {name} skipped: {reason}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
