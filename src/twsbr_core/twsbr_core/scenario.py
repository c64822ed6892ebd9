"""Scenarios as data: a YAML schema, its validation, and the builders of the loop's parts.

Schema (every key optional unless marked; SI units; unknown keys are errors)::

    name: my_scenario                  # required
    description: free text
    duration: 60.0                     # [s], required
    initial_state: [0, 0.5, 0, 0, 0, 0]  # [x, psi, delta, x', psi', delta']
    robot: {M_p: 20.82, ...}           # nominal parameters (Table 1 for missing fields)
    plant:
      model: physical                  # physical | paper: the "true" robot
      step: 5.0e-4                     # RK4 step [s]
      mismatch: {M_p: 1.2, J_p: 1.2}   # true = nominal * factor (the controller keeps nominal)
    control:
      rate: 200.0                      # observer + controller sample rate [Hz]
      model: physical                  # internal model of observer, controller and psi_ref
      law: coupled                     # coupled | paper
      k: 16.0, epsilon: 0.1, beta: 10.0, lambda: 10.0
      sliding_poles: [-6.0, -7.0, -8.0]  # [1/s], coupled law
      torque_limit: 100.0              # per wheel [N m]
      psi_reference: exact             # exact | paper (eq. 18)
    observer:
      theta: 10.0, p0: 1.0, output_gain: 1.0, max_substep: 1.0e-3
      initial_estimate: [0.1, 0.24, 0.5, 0.5, 0.5, 0.0]
      initial_alpha: 0.0
      start_at_measurement: false      # true: positions of xh(0) = the first measurement
    reference:
      x:     {initial: 0.0, moves: [{start: 5, distance: 4, max_speed: 0.2, max_acceleration: 0.1}]}
      delta: {initial: 0.0, moves: []}
    slope:
      initial: 0.0
      changes: [{time: 20, value: 0.1, duration: 0}]   # duration 0 = step, > 0 = ramp
    disturbance:                       # d_i(t) = amplitude sin(frequency t + phase), in x2'
      - {channel: x, amplitude: -0.3, frequency: 9.42477796, phase: 0}
    noise: {power: 1.0e-9, seed: 1}    # white noise on [x, psi, delta], Simulink "noise power"
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from .control import LAWS, ControllerConfig
from .models import MODELS
from .observer import ObserverConfig
from .params import TABLE_1, ConfigError, RobotParameters
from .plant import Sinusoid, SlopeChange, SlopeProfile
from .prolongation import ProlongationBounds
from .reference import PSI_REFERENCE_MODES, Profile, TrapezoidalMove

CHANNELS = {"x": 0, "psi": 1, "delta": 2}


@dataclass(frozen=True)
class Scenario:
    """A complete closed-loop experiment (see the module docstring for the YAML form)."""

    name: str
    duration: float
    description: str = ""
    initial_state: tuple[float, ...] = (0.0, 0.5, 0.0, 0.0, 0.0, 0.0)
    robot: RobotParameters = TABLE_1
    plant_model: str = "physical"
    plant_step: float = 5e-4
    mismatch: Mapping[str, float] = field(default_factory=dict)
    control_rate: float = 200.0
    control_model: str = "physical"
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    psi_reference: str = "exact"
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    x_reference: Profile = Profile()
    delta_reference: Profile = Profile()
    slope: SlopeProfile = SlopeProfile()
    disturbance: tuple[Sinusoid, ...] = ()
    noise_power: float = 0.0
    noise_seed: int = 0

    @property
    def true_robot(self) -> RobotParameters:
        """Parameters of the simulated robot: nominal times the mismatch factors."""
        return self.robot.scaled(**self.mismatch) if self.mismatch else self.robot

    @property
    def control_period(self) -> float:
        return 1.0 / self.control_rate

    def with_overrides(
        self,
        *,
        law: str | None = None,
        plant: str | None = None,
        control_rate: float | None = None,
        duration: float | None = None,
    ) -> Scenario:
        """Copy with the CLI-level overrides; ``plant`` sets the plant and internal model."""
        changes: dict[str, Any] = {}
        if law is not None:
            if law not in LAWS:
                raise ConfigError(f"law must be one of {LAWS}, got {law!r}")
            changes["controller"] = dataclasses.replace(self.controller, law=law)
        if plant is not None:
            if plant not in MODELS:
                raise ConfigError(f"plant must be one of {sorted(MODELS)}, got {plant!r}")
            changes["plant_model"] = plant
            changes["control_model"] = plant
        if control_rate is not None:
            changes["control_rate"] = _positive(control_rate, "control rate")
        if duration is not None:
            changes["duration"] = _positive(duration, "duration")
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------------------------
# Loading and validation.
def _positive(value: Any, where: str) -> float:
    number = _number(value, where)
    if number <= 0:
        raise ConfigError(f"'{where}' must be > 0, got {value!r}")
    return number


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"'{where}' must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"'{where}' must be finite, got {value!r}")
    return float(value)


def _flag(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"'{where}' must be true or false, got {value!r}")
    return value


def _mapping(value: Any, where: str, allowed: set[str]) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"'{where}' must be a mapping")
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise ConfigError(f"'{where}': unknown key(s) {unknown}; allowed {sorted(allowed)}")
    return value


def _vector(value: Any, where: str, length: int) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise ConfigError(f"'{where}' must be a list of {length} numbers, got {value!r}")
    return tuple(_number(v, f"{where}[{i}]") for i, v in enumerate(value))


def _choice(value: Any, where: str, choices: Any) -> str:
    if value not in choices:
        raise ConfigError(f"'{where}' must be one of {sorted(choices)}, got {value!r}")
    return str(value)


def _profile(value: Any, where: str) -> Profile:
    data = _mapping(value, where, {"initial", "moves"})
    moves = data.get("moves", []) or []
    if not isinstance(moves, list):
        raise ConfigError(f"'{where}.moves' must be a list")
    parsed = []
    keys = {"start", "distance", "max_speed", "max_acceleration"}
    for i, move in enumerate(moves):
        w = f"{where}.moves[{i}]"
        m = _mapping(move, w, keys)
        missing = sorted(keys - set(m))
        if missing:
            raise ConfigError(f"'{w}': missing key(s) {missing}")
        try:
            parsed.append(TrapezoidalMove(**{k: _number(m[k], f"{w}.{k}") for k in sorted(keys)}))
        except ValueError as exc:
            raise ConfigError(f"'{w}': {exc}") from None
    return Profile(_number(data.get("initial", 0.0), f"{where}.initial"), tuple(parsed))


def _slope(value: Any) -> SlopeProfile:
    data = _mapping(value, "slope", {"initial", "changes"})
    changes = data.get("changes", []) or []
    if not isinstance(changes, list):
        raise ConfigError("'slope.changes' must be a list")
    parsed = []
    for i, change in enumerate(changes):
        w = f"slope.changes[{i}]"
        c = _mapping(change, w, {"time", "value", "duration"})
        for key in ("time", "value"):
            if key not in c:
                raise ConfigError(f"'{w}': missing key '{key}'")
        try:
            parsed.append(
                SlopeChange(
                    _number(c["time"], f"{w}.time"),
                    _number(c["value"], f"{w}.value"),
                    _number(c.get("duration", 0.0), f"{w}.duration"),
                )
            )
        except ValueError as exc:
            raise ConfigError(f"'{w}': {exc}") from None
    try:
        return SlopeProfile(_number(data.get("initial", 0.0), "slope.initial"), tuple(parsed))
    except ValueError as exc:
        raise ConfigError(f"'slope': {exc}") from None


def _disturbance(value: Any) -> tuple[Sinusoid, ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise ConfigError("'disturbance' must be a list of sinusoids")
    terms = []
    for i, term in enumerate(value):
        w = f"disturbance[{i}]"
        t = _mapping(term, w, {"channel", "amplitude", "frequency", "phase"})
        for key in ("channel", "amplitude", "frequency"):
            if key not in t:
                raise ConfigError(f"'{w}': missing key '{key}'")
        channel = CHANNELS[_choice(t["channel"], f"{w}.channel", CHANNELS)]
        terms.append(
            Sinusoid(
                channel,
                _number(t["amplitude"], f"{w}.amplitude"),
                _number(t["frequency"], f"{w}.frequency"),
                _number(t.get("phase", 0.0), f"{w}.phase"),
            )
        )
    return tuple(terms)


def _robot(value: Any) -> RobotParameters:
    names = {f.name for f in dataclasses.fields(RobotParameters)}
    data = _mapping(value, "robot", names)
    merged = {**TABLE_1.as_dict(), **data}
    return RobotParameters.from_mapping(merged, where="robot")


def scenario_from_mapping(data: Any, *, where: str = "scenario") -> Scenario:
    """Validate a parsed YAML mapping into a :class:`Scenario`; errors name the field."""
    top = _mapping(
        data,
        where,
        {
            "name",
            "description",
            "duration",
            "initial_state",
            "robot",
            "plant",
            "control",
            "observer",
            "reference",
            "slope",
            "disturbance",
            "noise",
        },
    )
    if "name" not in top or not isinstance(top["name"], str) or not top["name"]:
        raise ConfigError(f"'{where}': 'name' is required and must be a non-empty string")
    if "duration" not in top:
        raise ConfigError(f"'{where}': 'duration' is required")
    plant = _mapping(top.get("plant"), "plant", {"model", "step", "mismatch"})
    control = _mapping(
        top.get("control"),
        "control",
        {
            "rate",
            "model",
            "law",
            "k",
            "epsilon",
            "beta",
            "lambda",
            "sliding_poles",
            "torque_limit",
            "psi_reference",
            "bounds",
        },
    )
    observer = _mapping(
        top.get("observer"),
        "observer",
        {
            "theta",
            "p0",
            "output_gain",
            "max_substep",
            "initial_estimate",
            "initial_alpha",
            "start_at_measurement",
        },  # fmt: skip
    )
    reference = _mapping(top.get("reference"), "reference", {"x", "delta"})
    noise = _mapping(top.get("noise"), "noise", {"power", "seed"})

    robot = _robot(top.get("robot"))
    mismatch_data = _mapping(plant.get("mismatch"), "plant.mismatch", set(robot.as_dict()))
    mismatch = {k: _positive(v, f"plant.mismatch.{k}") for k, v in mismatch_data.items()}

    bounds_data = _mapping(control.get("bounds"), "control.bounds", {"psi", "psi_dot", "alpha"})
    try:
        bounds = ProlongationBounds(
            **{k: _positive(v, f"control.bounds.{k}") for k, v in bounds_data.items()}
        )
    except ValueError as exc:
        raise ConfigError(f"'control.bounds': {exc}") from None

    defaults = ControllerConfig()
    try:
        controller = ControllerConfig(
            law=_choice(control.get("law", defaults.law), "control.law", LAWS),
            k=_positive(control.get("k", defaults.k), "control.k"),
            epsilon=_positive(control.get("epsilon", defaults.epsilon), "control.epsilon"),
            beta=_positive(control.get("beta", defaults.beta), "control.beta"),
            lam=_positive(control.get("lambda", defaults.lam), "control.lambda"),
            sliding_poles=_vector(
                control.get("sliding_poles", list(defaults.sliding_poles)),
                "control.sliding_poles",
                3,
            ),
            torque_limit=_positive(
                control.get("torque_limit", defaults.torque_limit), "control.torque_limit"
            ),
            bounds=bounds,
        )
    except ValueError as exc:
        raise ConfigError(f"'control': {exc}") from None

    obs_defaults = ObserverConfig()
    try:
        observer_config = ObserverConfig(
            theta=_positive(observer.get("theta", obs_defaults.theta), "observer.theta"),
            p0=_positive(observer.get("p0", obs_defaults.p0), "observer.p0"),
            output_gain=_positive(
                observer.get("output_gain", obs_defaults.output_gain), "observer.output_gain"
            ),
            max_substep=_positive(
                observer.get("max_substep", obs_defaults.max_substep), "observer.max_substep"
            ),
            initial_estimate=_vector(
                observer.get("initial_estimate", list(obs_defaults.initial_estimate)),
                "observer.initial_estimate",
                6,
            ),
            initial_alpha=_number(
                observer.get("initial_alpha", obs_defaults.initial_alpha), "observer.initial_alpha"
            ),
            start_at_measurement=_flag(
                observer.get("start_at_measurement", obs_defaults.start_at_measurement),
                "observer.start_at_measurement",
            ),
            bounds=bounds,
        )
    except ValueError as exc:
        raise ConfigError(f"'observer': {exc}") from None

    seed = noise.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"'noise.seed' must be a non-negative integer, got {seed!r}")
    noise_power = _number(noise.get("power", 0.0), "noise.power")
    if noise_power < 0:
        raise ConfigError("'noise.power' must be >= 0")

    description = top.get("description", "")
    if not isinstance(description, str):
        raise ConfigError("'description' must be a string")

    return Scenario(
        name=top["name"],
        description=description,
        duration=_positive(top["duration"], "duration"),
        initial_state=_vector(
            top.get("initial_state", [0.0, 0.5, 0.0, 0.0, 0.0, 0.0]), "initial_state", 6
        ),
        robot=robot,
        plant_model=_choice(plant.get("model", "physical"), "plant.model", MODELS),
        plant_step=_positive(plant.get("step", 5e-4), "plant.step"),
        mismatch=mismatch,
        control_rate=_positive(control.get("rate", 200.0), "control.rate"),
        control_model=_choice(control.get("model", "physical"), "control.model", MODELS),
        controller=controller,
        psi_reference=_choice(
            control.get("psi_reference", "exact"), "control.psi_reference", PSI_REFERENCE_MODES
        ),
        observer=observer_config,
        x_reference=_profile(reference.get("x"), "reference.x"),
        delta_reference=_profile(reference.get("delta"), "reference.delta"),
        slope=_slope(top.get("slope")),
        disturbance=_disturbance(top.get("disturbance")),
        noise_power=noise_power,
        noise_seed=seed,
    )


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    folder = resources.files("twsbr_core") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name (e.g. ``paper_scenario_1``) or a YAML file path.

    Raises:
        ConfigError: unknown name, unreadable file, or invalid content (naming the field).
    """
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ConfigError(f"scenario file not found: {path}")
        text = path.read_text(encoding="utf-8")
        where = str(path)
    else:
        resource = resources.files("twsbr_core") / "scenarios" / f"{name_or_path}.yaml"
        if not resource.is_file():
            raise ConfigError(
                f"unknown scenario {str(name_or_path)!r}; shipped: {shipped_scenarios()}"
            )
        text = resource.read_text(encoding="utf-8")
        where = str(name_or_path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML: {exc}") from None
    try:
        return scenario_from_mapping(data, where=where)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
