"""The tunables: one table of every quantity a user can set, and the parsing all of them share.

Naming rule (one name per quantity, everywhere):

* a tunable's **name** is its path in the scenario YAML, keys joined by ``.``: ``rate``,
  ``duration``, ``control.torque_limit``, ``observer.theta``, ``noise.seed``;
* a node's **ROS parameter** is that name exactly (``-p observer.theta:=12.0``; in a params
  file the dots nest: ``observer: {theta: 12.0}`` under ``ros__parameters``);
* a **command-line flag** is ``--`` and the name with ``.`` and ``_`` written ``-``
  (:func:`flag`): ``--rate``, ``--control-torque-limit``, ``--observer-theta``;
* node-only tunables (no scenario key: ``mode``, ``hold_timeout``, ...) are named the same
  way; two quantities with the same leaf are told apart by their section
  (``control.torque_limit``, what the controller assumes, and ``actuator.torque_limit``, what
  the motors do), never by a synonym.

Unset never needs a sentinel value: a scenario key that is absent takes its row's default, a
node parameter that is not set (declared typed, without a value) takes the scenario's value,
a flag that is not given changes nothing. Each row says what unset means (:attr:`Tunable.unset`
or :attr:`Tunable.unset_from`, "the value of that other tunable").

Every number has a finite, documented range (:class:`Range`); :meth:`Tunable.parse` is the one
validation of a value, whether it comes from a scenario file, a ROS parameter or a flag, and
its errors name the tunable. Derived from :data:`TUNABLES`: scenario validation
(:func:`read_mapping`, used by :mod:`twsbr_core.scenario`), the nodes' parameter declarations
(:mod:`twsbr_common.params`), the shipped ``config/*.yaml`` and the README tables
(:mod:`twsbr_bringup.parameters`), and the flags of ``twsbr-launch``, ``twsbr-simulate`` and
``twsbr-montecarlo`` (:func:`add_flags`).

A scenario row takes its default from the dataclass field it feeds
(:class:`~twsbr_core.scenario.Scenario`, :class:`~twsbr_core.control.ControllerConfig`,
:class:`~twsbr_core.observer.ObserverConfig`, ...): read, not repeated here. Node-only rows
hold their defaults here.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .control import LAWS, ControllerConfig
from .models import MODELS
from .observer import ObserverConfig
from .params import ConfigError, RobotParameters
from .plant import Sinusoid, SlopeChange, SlopeProfile
from .prolongation import ProlongationBounds
from .reference import PSI_REFERENCE_MODES, Profile, TrapezoidalMove

# Kinds of value (the ROS parameter type follows from the kind; ``list`` is scenario-only).
FLOAT, INT, BOOL, STR, FLOATS, STRS, RECORDS = (
    "float", "int", "bool", "string", "float[]", "string[]", "list",
)  # fmt: skip


class _Marker:
    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


#: Default of a row that has none of its own: see :attr:`Tunable.unset`.
UNSET: Any = _Marker("UNSET")
#: Default of a row that is read from the dataclass field it feeds (:attr:`Tunable.field`).
FROM_FIELD: Any = _Marker("FROM_FIELD")
#: Default of a required scenario key.
REQUIRED: Any = _Marker("REQUIRED")

#: Longest run [samples] a scenario may ask for (duration x rate): the offline loop keeps the
#: whole time series in memory (33 columns of 8 bytes: about 0.5 GB at this length).
MAX_SAMPLES = 2_000_000


def _num(value: float) -> str:
    """A bound as text: integers without a decimal point, others to 6 significant digits."""
    if float(value).is_integer() and abs(value) < 1e16:
        return str(int(value))
    return f"{value:.6g}"


@dataclass(frozen=True)
class Range:
    """A closed or half-open interval of allowed numbers (every bound is finite)."""

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False

    def __contains__(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def __str__(self) -> str:
        return (f"{'(' if self.low_open else '['}{_num(self.low)}, {_num(self.high)}"
                f"{')' if self.high_open else ']'}")


def positive(high: float) -> Range:
    """(0, high]."""
    return Range(0.0, high, low_open=True)


def closed(low: float, high: float) -> Range:
    """[low, high]."""
    return Range(low, high)


@dataclass(frozen=True)
class Tunable:
    """One row of the table: one quantity a user can set.

    Attributes:
        name: the one name (scenario path, ROS parameter, flag stem; see the module doc).
        kind: :data:`FLOAT`, :data:`INT`, :data:`BOOL`, :data:`STR`, :data:`FLOATS`,
            :data:`STRS` or :data:`RECORDS` (a list of mappings, scenario files only).
        unit: SI unit ('' when dimensionless or not a number).
        description: what it is, with the paper's equation numbers.
        range: allowed numbers (every element of an array; ``None`` for non-numbers).
        choices: allowed strings (empty: any non-empty string).
        length: required length of an array (``None``: any).
        default: the value when unset; :data:`FROM_FIELD` (the dataclass field's default),
            :data:`UNSET` (see ``unset`` / ``unset_from``) or :data:`REQUIRED`.
        unset: what unset means, when the row has no default value.
        unset_from: unset means the value of this other tunable.
        field: scenario rows: the :class:`~twsbr_core.scenario.Scenario` attribute it feeds
            (``observer.theta`` = ``Scenario.observer.theta``; ``bounds.*`` is shared by the
            controller and the observer); '' for node-only rows.
        fields: :data:`RECORDS` rows: the keys of each entry (each a row of its own, named by
            the key; its default is that of the ``item_class`` field of the same name).
        item: :data:`RECORDS` rows: builds one entry from its parsed keys.
        item_class: :data:`RECORDS` rows: the dataclass whose defaults the keys take.
        allow_empty: a :data:`STR` may be ''.
    """

    name: str
    kind: str
    unit: str
    description: str
    range: Range | None = None
    choices: tuple[str, ...] = ()
    length: int | None = None
    default: Any = FROM_FIELD
    unset: str = ""
    unset_from: str = ""
    field: str = ""
    fields: tuple[Tunable, ...] = ()
    item: Callable[..., Any] | None = None
    item_class: type | None = None
    allow_empty: bool = False

    @property
    def in_scenario(self) -> bool:
        """Whether a scenario file sets it (at the path :attr:`name`)."""
        return bool(self.field)

    @property
    def required(self) -> bool:
        return self.default_value() is REQUIRED

    @property
    def flag(self) -> str:
        return flag(self.name)

    def default_value(self) -> Any:
        """The value when unset (:data:`UNSET` / :data:`REQUIRED` when there is none)."""
        if self.default is FROM_FIELD:
            return _field_default(self.field)
        return self.default

    def range_text(self) -> str:
        """The allowed values as text (interval, choices or length)."""
        parts = []
        if self.choices:
            parts.append(" | ".join(self.choices))
        if self.range is not None:
            parts.append(str(self.range))
        if self.length is not None:
            parts.append(f"{self.length} values")
        return ", ".join(parts)

    # --------------------------------------------------------------------------------------
    def parse(self, value: Any, where: str | None = None) -> Any:
        """``value`` checked against the row: its type, range, choices and length.

        Integers are accepted where a float is expected; arrays come back as tuples,
        :data:`RECORDS` as a tuple of built entries.

        Raises:
            ConfigError: naming ``where`` (default: the tunable's name) and what is allowed.
        """
        where = where or self.name
        if self.kind in (FLOAT, INT):
            return self._number(value, where)
        if self.kind == BOOL:
            if not isinstance(value, bool):
                raise ConfigError(f"'{where}' must be true or false, got {value!r}")
            return value
        if self.kind == STR:
            return self._string(value, where)
        if self.kind in (FLOATS, STRS):
            if isinstance(value, str | bytes | Mapping) or not isinstance(value, Iterable):
                raise ConfigError(f"'{where}' must be a list, got {value!r}")
            items = list(value)
            if self.length is not None and len(items) != self.length:
                what = "numbers" if self.kind == FLOATS else "names"
                raise ConfigError(
                    f"'{where}' must be a list of {self.length} {what}, got {value!r}"
                )
            element = self._number if self.kind == FLOATS else self._string
            return tuple(element(v, f"{where}[{i}]") for i, v in enumerate(items))
        if self.kind == RECORDS:
            return self._records(value, where)
        raise AssertionError(f"unknown kind {self.kind!r}")  # a bad row, not bad input

    def _number(self, value: Any, where: str) -> float | int:
        integer = self.kind == INT
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(
                f"'{where}' must be {'an integer' if integer else 'a number'}, got {value!r}"
            )
        if integer and not isinstance(value, int):
            raise ConfigError(f"'{where}' must be an integer, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"'{where}' must be finite, got {value!r}")
        if self.range is not None and value not in self.range:
            unit = f" {self.unit}" if self.unit else ""
            raise ConfigError(f"'{where}' must be in {self.range}{unit}, got {value!r}")
        return int(value) if integer else float(value)

    def _string(self, value: Any, where: str) -> str:
        if not isinstance(value, str):
            raise ConfigError(f"'{where}' must be a string, got {value!r}")
        if self.choices and value not in self.choices:
            raise ConfigError(f"'{where}' must be one of {sorted(self.choices)}, got {value!r}")
        if not value and not self.allow_empty:
            raise ConfigError(f"'{where}' must not be empty")
        return value

    def _records(self, value: Any, where: str) -> tuple[Any, ...]:
        if value is None:  # ``moves:`` written empty
            return ()
        if not isinstance(value, list | tuple):
            raise ConfigError(f"'{where}' must be a list, got {value!r}")
        keys = {f.name: f for f in self.fields}
        entries = []
        for i, entry in enumerate(value):
            w = f"{where}[{i}]"
            if not isinstance(entry, Mapping):
                raise ConfigError(f"'{w}' must be a mapping of {sorted(keys)}, got {entry!r}")
            for key in entry:
                if key not in keys:
                    raise ConfigError(unknown_message(f"{w}.{key}", str(key), list(keys)))
            missing = [k for k, f in keys.items() if f.required and k not in entry]
            if missing:
                raise ConfigError(f"'{w}': missing key(s) {missing}")
            parsed = {k: keys[k].parse(v, f"{w}.{k}") for k, v in entry.items()}
            assert self.item is not None
            try:
                entries.append(self.item(**parsed))
            except ValueError as exc:
                raise ConfigError(f"'{w}': {exc}") from None
        return tuple(entries)


# ------------------------------------------------------------------------------------------
# Defaults read from the dataclasses the rows feed.
def _owners() -> dict[str, type]:
    from .scenario import Scenario  # the scenario module imports this one

    return {
        "": Scenario, "controller": ControllerConfig, "observer": ObserverConfig,
        "bounds": ProlongationBounds, "robot": RobotParameters, "x_reference": Profile,
        "delta_reference": Profile, "slope": SlopeProfile,
    }  # fmt: skip


def dataclass_default(cls: type, attr: str) -> Any:
    """The default of field ``attr`` of dataclass ``cls`` (:data:`REQUIRED` if none)."""
    for f in dataclasses.fields(cls):
        if f.name == attr:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            return REQUIRED
    raise AssertionError(f"{cls.__name__} has no field {attr!r}")  # a bad row


def _field_default(path: str) -> Any:
    owner, _, attr = path.rpartition(".")
    return dataclass_default(_owners()[owner], attr)


# ------------------------------------------------------------------------------------------
# Names: flags, suggestions.
def flag(name: str) -> str:
    """The command-line flag of tunable ``name``: ``control.torque_limit`` ->
    ``--control-torque-limit``."""
    return "--" + name.replace(".", "-").replace("_", "-")


def closest(name: str, known: Iterable[str]) -> str | None:
    """The known name most like ``name`` (whole name or last component), if any is close.

    ``control_rate`` is also read as ``control.rate`` (a known section written with ``_``).
    """
    known = list(known)
    best, best_score = None, 0.0
    variants = {name}
    head, _, rest = name.partition("_")
    if rest and any(c.startswith(f"{head}.") for c in known):
        variants.add(f"{head}.{rest}")
    for candidate in known:
        for variant in variants:
            leaf = variant.rsplit(".", 1)[-1]
            # A shared section ("control.") says nothing about the rest: compare after it.
            shared = os.path.commonprefix([variant, candidate]).rfind(".") + 1
            whole = difflib.SequenceMatcher(None, variant[shared:], candidate[shared:]).ratio()
            last = difflib.SequenceMatcher(None, leaf, candidate.rsplit(".", 1)[-1]).ratio()
            score = max(whole, last) + whole * 1e-3  # ties go to the closer whole name
            if score > best_score:
                best, best_score = candidate, score
    return best if best_score >= 0.6 else None


def closest_flag(token: str, flags: Iterable[str]) -> str | None:
    """The flag among ``flags`` most like ``token`` (``--law`` -> ``--control-law``)."""
    by_name = {f.lstrip("-").replace("-", "."): f for f in flags}
    close = closest(token.split("=", 1)[0].lstrip("-").replace("-", "."), by_name)
    return by_name[close] if close else None


def unknown_message(
    where: str, name: str, known: Sequence[str], what: str = "key",
    allowed: Sequence[str] | None = None,
) -> str:
    """``unknown key 'x'; did you mean 'y'?``, or the ``allowed`` names (default: ``known``)
    when none is close."""
    close = closest(name, known)
    hint = f"did you mean '{close}'?" if close else f"allowed: {sorted(allowed or known)}"
    return f"unknown {what} '{where}'; {hint}"


# ------------------------------------------------------------------------------------------
# The table.
def _robot_rows() -> list[Tunable]:
    units = {"M_p": "kg", "M_r": "kg", "D": "m", "L": "m", "R": "m", "g": "m/s^2",
             "J_p": "kg m^2", "J_delta": "kg m^2", "J_r": "kg m^2"}  # fmt: skip
    what = {
        "M_p": "body mass including the loads", "M_r": "mass of one wheel",
        "D": "distance between the wheels' contact patches", "L": "axle to body centre of mass",
        "R": "wheel radius", "g": "gravity acceleration",
        "J_p": "body pitch inertia at its centre of mass", "J_delta": "body yaw inertia",
        "J_r": "inertia of one wheel about its axle",
    }  # fmt: skip
    limits = {"kg": 1e4, "m": 100.0, "m/s^2": 100.0, "kg m^2": 1e4}
    rows = []
    for f in dataclasses.fields(RobotParameters):
        unit = units[f.name]
        rows.append(Tunable(
            f"robot.{f.name}", FLOAT, unit,
            f"Nominal {what[f.name]} (Table 1): the robot the observer, reference and "
            "controller assume.",
            positive(limits[unit]), field=f"robot.{f.name}",
        ))
    for f in dataclasses.fields(RobotParameters):
        rows.append(Tunable(
            f"plant.mismatch.{f.name}", FLOAT, "",
            f"Factor on robot.{f.name} of the simulated robot only (true = nominal x factor).",
            positive(100.0), default=1.0, field=f"mismatch.{f.name}",
        ))
    return rows


def _moves(name: str, unit: str, field: str) -> Tunable:
    rate = f"{unit}/s"
    keys = (
        Tunable("start", FLOAT, "s", "Start time of the move.", closed(0.0, 3600.0)),
        Tunable("distance", FLOAT, unit, "Signed displacement.", closed(-1e4, 1e4)),
        Tunable("max_speed", FLOAT, rate, "Cruise speed.", positive(100.0)),
        Tunable("max_acceleration", FLOAT, f"{rate}^2", "Acceleration of the ramps.",
                positive(1e3)),
    )
    return _records(name, unit, "Trapezoidal-speed moves added to the initial value "
                    "(rest to rest; triangular when short).", keys, TrapezoidalMove,
                    TrapezoidalMove, field)


def _records(name: str, unit: str, description: str, keys: tuple[Tunable, ...],
             item: Callable[..., Any], item_class: type, field: str) -> Tunable:
    keys = tuple(dataclasses.replace(k, default=dataclass_default(item_class, k.name))
                 for k in keys)
    return Tunable(name, RECORDS, unit, description, fields=keys, item=item,
                   item_class=item_class, field=field)


def _sinusoid(channel: str, **terms: float) -> Sinusoid:
    return Sinusoid(("x", "psi", "delta").index(channel), **terms)


_S = "s"
_ANY_TIMEOUT = closed(0.0, 3600.0)

_ROWS: list[Tunable] = [
    # --- scenario: the run --------------------------------------------------------------
    Tunable("name", STR, "", "Name of the scenario (labels runs and figures).", field="name"),
    Tunable("description", STR, "", "Free text.", field="description", allow_empty=True),
    Tunable("duration", FLOAT, _S, f"Length of the run (duration x rate <= {MAX_SAMPLES} "
            "samples).", positive(3600.0), field="duration"),
    Tunable("rate", FLOAT, "Hz", "Sample rate of the loop: measurements, observer (7) and "
            "controller.", closed(1.0, 10_000.0), field="control_rate"),
    Tunable("initial_state", FLOATS, "m, rad, rad, m/s, rad/s, rad/s",
            "True initial state [x, psi, delta, x', psi', delta'].", closed(-1e3, 1e3),
            length=6, field="initial_state"),
    # --- scenario: the simulated robot --------------------------------------------------
    Tunable("plant.model", STR, "", "Model of the simulated robot: physical (derived) or "
            "paper (eq. 1 as printed).", choices=tuple(sorted(MODELS)), field="plant_model"),
    Tunable("plant.step", FLOAT, _S, "RK4 step of the simulated robot (MuJoCo: its "
            "timestep).", closed(1e-6, 0.01), field="plant_step"),
    *_robot_rows(),
    # --- scenario: control ---------------------------------------------------------------
    Tunable("control.model", STR, "", "Internal model of observer, reference and controller.",
            choices=tuple(sorted(MODELS)), field="control_model"),
    Tunable("control.law", STR, "", "Control law: coupled (default, balances), paper "
            "((21) with (45)) or lqr (LQR + linear observer, no slope estimate).",
            choices=LAWS, field="controller.law"),
    Tunable("control.k", FLOAT, "N m", "Reaching gain k of (21).", positive(1e4),
            field="controller.k"),
    Tunable("control.epsilon", FLOAT, "", "Boundary-layer width eps of (21).", positive(100.0),
            field="controller.epsilon"),
    Tunable("control.beta", FLOAT, "1/s", "Linear reaching gain beta of (21).", positive(1e4),
            field="controller.beta"),
    Tunable("control.lambda", FLOAT, "1/s", "lambda of the sliding variable (19); the yaw "
            "channel of both laws.", positive(1e4), field="controller.lam"),
    Tunable("control.sliding_poles", FLOATS, "1/s", "Coupled law: 3 distinct poles of the "
            "sliding x/psi dynamics.", Range(-1e4, 0.0, high_open=True), length=3,
            field="controller.sliding_poles"),
    Tunable("control.torque_limit", FLOAT, "N m", "Per-wheel |C_L|, |C_R| limit the "
            "controller applies after the split.", positive(1e4), field="controller.torque_limit"),
    Tunable("control.psi_reference", STR, "", "psi_ref from alpha-hat: exact (equilibrium of "
            "the internal model) or paper (eq. 18).", choices=PSI_REFERENCE_MODES,
            field="psi_reference"),
    Tunable("control.bounds.psi", FLOAT, "rad", "|psi| bound of the Lipschitz prolongation "
            "(section 3) in F-tilde, G-tilde (controller and observer).", positive(math.pi),
            field="bounds.psi"),
    Tunable("control.bounds.psi_dot", FLOAT, "rad/s", "|psi'| bound of the prolongation.",
            positive(1e3), field="bounds.psi_dot"),
    Tunable("control.bounds.alpha", FLOAT, "rad", "|alpha| bound of the prolongation.",
            positive(math.pi / 2), field="bounds.alpha"),
    # --- scenario: observer (7) ----------------------------------------------------------
    Tunable("observer.theta", FLOAT, "1/s", "High-gain parameter theta of (7).",
            positive(1e3), field="observer.theta"),
    Tunable("observer.p0", FLOAT, "", "Initial adaptation gain P(0) of (7).", positive(100.0),
            field="observer.p0"),
    Tunable("observer.output_gain", FLOAT, "", "K = output_gain * I3, the design matrix K of "
            "(7).", positive(1e3), field="observer.output_gain"),
    Tunable("observer.max_substep", FLOAT, _S, "Longest RK4 substep of (7) between "
            "measurements.", closed(1e-6, 0.1), field="observer.max_substep"),
    Tunable("observer.initial_estimate", FLOATS, "m, rad, rad, m/s, rad/s, rad/s",
            "xh(0) (section 4).", closed(-1e3, 1e3), length=6,
            field="observer.initial_estimate"),
    Tunable("observer.initial_alpha", FLOAT, "rad", "rho-hat(0), the initial slope estimate.",
            closed(-1.5, 1.5), field="observer.initial_alpha"),
    Tunable("observer.start_at_measurement", BOOL, "", "true: the positions of xh(0) are the "
            "first measurement (velocities and alpha-hat keep theirs).",
            field="observer.start_at_measurement"),
    # --- scenario: reference -------------------------------------------------------------
    Tunable("reference.alpha_limit", FLOAT, "rad", "|alpha-hat| is clamped here before "
            "psi_ref is computed, so a wild estimate cannot ask for a wild lean.",
            positive(math.pi / 2), default=UNSET, unset_from="control.bounds.alpha",
            field="alpha_limit"),
    Tunable("reference.x.initial", FLOAT, "m", "x_r before the first move.",
            closed(-1e4, 1e4), field="x_reference.initial"),
    _moves("reference.x.moves", "m", "x_reference.moves"),
    Tunable("reference.delta.initial", FLOAT, "rad", "delta_r before the first move.",
            closed(-1e4, 1e4), field="delta_reference.initial"),
    _moves("reference.delta.moves", "rad", "delta_reference.moves"),
    # --- scenario: terrain, disturbance, noise --------------------------------------------
    Tunable("slope.initial", FLOAT, "rad", "Slope alpha at t = 0, positive uphill.",
            closed(-1.5, 1.5), field="slope.initial"),
    _records("slope.changes", "", "Steps (duration 0) and ramps of the slope, sorted by time.",
             (Tunable("time", FLOAT, _S, "Start of the change.", closed(0.0, 3600.0)),
              Tunable("value", FLOAT, "rad", "Slope after the change.", closed(-1.5, 1.5)),
              Tunable("duration", FLOAT, _S, "Ramp length (0: a step).", closed(0.0, 3600.0))),
             SlopeChange, SlopeChange, "slope.changes"),
    _records("disturbance", "", "d_i(t) = amplitude sin(frequency t + phase), added to x2' "
             "of eq. (1).",
             (Tunable("channel", STR, "", "Which acceleration.", choices=("x", "psi", "delta")),
              Tunable("amplitude", FLOAT, "m/s^2 or rad/s^2", "Amplitude.", closed(-1e3, 1e3)),
              Tunable("frequency", FLOAT, "rad/s", "Angular frequency.", closed(0.0, 1e4)),
              Tunable("phase", FLOAT, "rad", "Phase.", closed(-1e3, 1e3))),
             _sinusoid, Sinusoid, "disturbance"),
    Tunable("noise.power", FLOAT, "SI^2 s", "White noise on the measured [x, psi, delta], "
            "Simulink's noise power: variance power x rate per sample.", closed(0.0, 1.0),
            field="noise_power"),
    Tunable("noise.seed", INT, "", "Seed of the measurement noise.", closed(0, 2**32 - 1),
            field="noise_seed"),
    # --- node-only: every node ----------------------------------------------------------
    Tunable("scenario", STR, "", "Scenario: a shipped name (paper_scenario_1, "
            "paper_scenario_2) or a YAML file path.", default="paper_scenario_1"),
    Tunable("diagnostics_period", FLOAT, _S, "Period of the /diagnostics status (wall clock; "
            "0: none).", _ANY_TIMEOUT, default=1.0),
    Tunable("clock_from_stamps", BOOL, "", "With use_sim_time: set the node clock from the "
            "stamps of the processed samples instead of subscribing to /clock (same time, one "
            "message less per sample).", default=True),
    # --- node-only: plant drivers (simulator, MuJoCo plant, ros2_control adapter) ---------
    Tunable("mode", STR, "", "Timing: lockstep (driven by the commands, /clock) or realtime "
            "(wall-clock timer at the rate, zero-order hold).", choices=("lockstep", "realtime"),
            default="lockstep"),
    Tunable("exit_at_end", BOOL, "", "Exit (status 0) at the end of the run or on a fall; "
            "false: keep spinning.", default=True),
    Tunable("wait_for_graph", BOOL, "", "Wait before sample 0 until the rest of the graph is "
            "connected and, in real time, until the loop answered sample 0 (false: start at "
            "once).", default=True),
    Tunable("wait_for_monitor", BOOL, "", "Also wait for a recorder (a ground_truth/state "
            "subscriber and its recorder_ready) before stepping (both modes).",
            default=False),
    Tunable("command_timeout", FLOAT, _S, "Lockstep: republish the current sample when no "
            "command came for this long (wall clock).", closed(0.01, 3600.0), default=1.0),
    Tunable("hold_timeout", FLOAT, _S, "Real time: zero torque when no valid "
            "wheel_effort_commands came for this long (wall clock; 0: hold the last command "
            "forever).", _ANY_TIMEOUT, default=0.2),
    Tunable("actuator.torque_limit", FLOAT, "N m", "Per-wheel torque limit of the motors: a "
            "command over it is clamped (and counted).", positive(1e4), default=UNSET,
            unset_from="control.torque_limit"),
    Tunable("wheel_joints", STRS, "", "Wheel joint names, in the order of "
            "wheel_effort_commands data (one containing left, one right).", length=2,
            default=("left_wheel_joint", "right_wheel_joint")),
    Tunable("wheel_axis_signs", FLOATS, "", "Per wheel_joints entry: +1 if the joint axis "
            "points along the body +y (a positive angle rolls the wheel forward), -1 if along "
            "-y.", closed(-1.0, 1.0), length=2, default=(1.0, 1.0)),
    Tunable("command_joints", STRS, "", "Joint order of /<effort_controller>/commands data "
            "(the effort controller's joints).", length=2, default=UNSET,
            unset_from="wheel_joints"),
    Tunable("effort_controller", STR, "", "Name of the ros2_control effort controller: its "
            "commands are /<name>/commands.", default="effort_controller"),
    Tunable("joint_states_topic", STR, "", "JointState topic of the wheel encoders.",
            default="/joint_states"),
    Tunable("imu_topic", STR, "", "sensor_msgs/Imu topic of the body IMU.", default="imu"),
    Tunable("imu_frame_id", STR, "", "frame_id of the IMU messages.", default="imu_link"),
    Tunable("friction", FLOAT, "", "MuJoCo wheel/ground sliding friction coefficient.",
            positive(1e3), default=2.0),
    # --- node-only: ros2_control adapter -------------------------------------------------
    Tunable("x_initial", FLOAT, "m", "x reported at the first sample (zero_at_start) or "
            "added to R mean(phi).", closed(-1e6, 1e6), default=0.0),
    Tunable("delta_initial", FLOAT, "rad", "delta reported at the first sample "
            "(zero_at_start) or added to R (phi_R - phi_L) / D.", closed(-1e6, 1e6),
            default=0.0),
    Tunable("zero_at_start", BOOL, "", "true: offsets make the first sample read (x_initial, "
            "delta_initial); false: encoders referenced to a known pose.", default=True),
    Tunable("pitch_offset", FLOAT, "rad", "Added to the IMU pitch (mounting / centre-of-mass "
            "calibration).", closed(-1.5, 1.5), default=0.0),
    Tunable("pairing", STR, "", "joint_states / imu pairing: exact (one stamp) or latest (the "
            "latest imu, moved to the joint_states stamp with the gyro rate).",
            choices=("exact", "latest"), default=UNSET,
            unset="exact with use_sim_time, latest otherwise"),
    Tunable("max_imu_age", FLOAT, _S, "latest pairing: largest |joint_states - imu| stamp "
            "difference.", closed(0.0, 10.0), default=0.05),
    Tunable("sensor_qos", STR, "", "QoS reliability of the joint_states / imu subscriptions "
            "(best_effort matches any publisher).", choices=("reliable", "best_effort"),
            default="reliable"),
    # --- node-only: observer -------------------------------------------------------------
    Tunable("command_wait_timeout", FLOAT, _S, "Lockstep: longest wait (wall clock) of a "
            "measurement for the control_effort of the previous sample before the latest one "
            "is used (0: never wait).", _ANY_TIMEOUT, default=5.0),
    # --- node-only: controller -----------------------------------------------------------
    Tunable("estimate_timeout", FLOAT, _S, "Latch a fault (zero torque) when control samples "
            "are more than this far apart: in sample time (stamps) in both modes and, on wall "
            "time only, since the last one (0: off).", _ANY_TIMEOUT, default=0.5),
    Tunable("fall_pitch", FLOAT, "rad", "Latch a fault (zero torque) when |psi-hat| exceeds "
            "this (the robot fell).", closed(0.01, math.pi), default=1.0),
]

#: Every tunable, by name.
TUNABLES: dict[str, Tunable] = {row.name: row for row in _ROWS}
if len(TUNABLES) != len(_ROWS):  # pragma: no cover - a bad edit of the table
    raise AssertionError("two rows of the tunables table share a name")

#: The rows a scenario file may set.
SCENARIO_ROWS: dict[str, Tunable] = {n: r for n, r in TUNABLES.items() if r.in_scenario}
#: Sections of a scenario file (mappings that hold rows), e.g. ``control``, ``control.bounds``.
SECTIONS = frozenset(
    n.rsplit(".", i)[0] for n in SCENARIO_ROWS for i in range(1, n.count(".") + 1)
)


def tunable(name: str) -> Tunable:
    """The row of ``name``.

    Raises:
        ConfigError: no such tunable (naming the closest one).
    """
    row = TUNABLES.get(name)
    if row is None:
        raise ConfigError(unknown_message(name, name, list(TUNABLES), "tunable"))
    return row


# ------------------------------------------------------------------------------------------
# Scenario mappings.
def read_mapping(data: Any, where: str = "scenario") -> dict[str, Any]:
    """Parse a scenario mapping (parsed YAML): ``{name: value}`` for every key it sets.

    Every key must be a row of :data:`SCENARIO_ROWS` or a section holding rows; a section
    may be empty (``noise:``).

    Raises:
        ConfigError: an unknown key (naming the closest known one), a bad value (naming the
            key), or a required key missing.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"'{where}' must be a mapping")
    values: dict[str, Any] = {}

    def walk(mapping: Mapping[Any, Any], prefix: str) -> None:
        for key, value in mapping.items():
            path = f"{prefix}{key}"
            row = SCENARIO_ROWS.get(path)
            if row is not None:
                values[path] = row.parse(value)
            elif path in SECTIONS:
                if value is None:
                    continue
                if not isinstance(value, Mapping):
                    raise ConfigError(f"'{path}' must be a mapping")
                walk(value, f"{path}.")
            else:
                here = [n[len(prefix):] for n in [*SCENARIO_ROWS, *SECTIONS]
                        if n.startswith(prefix) and "." not in n[len(prefix):]]
                raise ConfigError(unknown_message(
                    path, path, [*SCENARIO_ROWS, *SECTIONS], allowed=here))

    walk(data, "")
    for row in SCENARIO_ROWS.values():
        if row.required and row.name not in values:
            raise ConfigError(f"'{where}': '{row.name}' is required")
    return values


def set_path(data: Mapping[str, Any], name: str, value: Any) -> dict[str, Any]:
    """A copy of the nested mapping ``data`` with ``name`` (a dotted path) set to ``value``."""
    out = dict(data)
    head, _, rest = name.partition(".")
    if not rest:
        out[head] = value
    else:
        inner = out.get(head)
        out[head] = set_path(inner if isinstance(inner, Mapping) else {}, rest, value)
    return out


# ------------------------------------------------------------------------------------------
# Command-line flags.
def _text_parser(row: Tunable) -> Callable[[str], Any]:
    """argparse ``type=`` of one element of ``row``: text -> checked value."""

    def parse(text: str) -> Any:
        value: Any = text
        try:
            if row.kind in (FLOAT, FLOATS):
                value = float(text)
            elif row.kind == INT:
                value = int(text)
            elif row.kind == BOOL:
                value = {"true": True, "false": False}[text.lower()]
        except (ValueError, KeyError):
            pass  # parse() below names the flag and what it wants
        try:
            if row.kind in (FLOATS, STRS):
                element = dataclasses.replace(row, kind=FLOAT if row.kind == FLOATS else STR,
                                              length=None)
                return element.parse(value, row.name)
            return row.parse(value)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def add_flags(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, names: Iterable[str]
) -> None:
    """Add the flag of each tunable in ``names`` (dest = the name; unset: ``None``)."""
    for name in names:
        row = tunable(name)
        if row.kind == RECORDS:
            raise AssertionError(f"{name} is a list of mappings: no flag")  # a bad call
        unit = f" [{row.unit}]" if row.unit else ""
        allowed = f" {row.range_text()}" if row.range_text() else ""
        if row.in_scenario:
            unset = "unset: the scenario's"
        elif row.unset_from:
            unset = f"unset: {row.unset_from}"
        elif row.unset:
            unset = f"unset: {row.unset}"
        else:
            unset = f"default {format_value(row.default_value())}"
        options: dict[str, Any] = dict(
            dest=name, type=_text_parser(row), default=None,
            help=f"{row.description}{unit}{allowed} ({unset})".replace("%", "%%"),
            metavar=name.rsplit(".", 1)[-1].upper(),
        )
        if row.kind in (FLOATS, STRS):
            options["nargs"] = row.length if row.length is not None else "+"
        if row.kind == BOOL:
            options["metavar"] = "true|false"
        elif row.choices:
            options["metavar"] = "|".join(row.choices)
        parser.add_argument(row.flag, **options)


def flag_values(args: argparse.Namespace, names: Iterable[str]) -> dict[str, Any]:
    """The tunables among ``names`` whose flag was given: ``{name: value}`` (arrays: tuples)."""
    values = {}
    for name in names:
        value = getattr(args, name, None)
        if value is not None:
            values[name] = tuple(value) if isinstance(value, list) else value
    return values


def format_value(value: Any) -> str:
    """A value as the YAML / ROS text it is written with (``1.0``, ``true``, ``[a, b]``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, tuple | list):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


__all__ = [
    "BOOL", "FLOAT", "FLOATS", "FROM_FIELD", "INT", "MAX_SAMPLES", "RECORDS", "REQUIRED",
    "SCENARIO_ROWS", "SECTIONS", "STR", "STRS", "TUNABLES", "UNSET", "Range", "Tunable",
    "add_flags", "closest", "closest_flag", "dataclass_default", "flag", "flag_values",
    "format_value", "read_mapping", "set_path", "tunable", "unknown_message",
]  # fmt: skip
