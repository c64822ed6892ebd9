"""Scenarios as data: a YAML file, validated against the tunables table, and its dataclass.

A scenario file sets tunables by their path (the table :data:`twsbr_core.tunables.TUNABLES`
lists every key with its type, unit, range and default; the README's parameter tables are
generated from it). For example::

    name: my_scenario                  # required
    duration: 60.0                     # [s], required
    rate: 200.0                        # [Hz] sample rate of the loop
    initial_state: [0, 0.5, 0, 0, 0, 0]
    plant: {model: physical, step: 5.0e-4, mismatch: {M_p: 1.2}}
    control: {law: coupled, k: 16.0, lambda: 10.0, torque_limit: 100.0, psi_reference: exact}
    observer: {theta: 10.0, initial_estimate: [0.1, 0.24, 0.5, 0.5, 0.5, 0.0]}
    reference:
      x: {initial: 0.0, moves: [{start: 5, distance: 4, max_speed: 0.2, max_acceleration: 0.1}]}
    slope: {initial: 0.0, changes: [{time: 20, value: 0.1, duration: 1}]}
    disturbance: [{channel: x, amplitude: -0.3, frequency: 9.42477796, phase: 0}]
    noise: {power: 1.0e-9, seed: 1}

Unknown keys are errors that name the closest known key; every value is checked against its
row (finite, within the documented range), and the error names the key.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from .control import ControllerConfig
from .observer import ObserverConfig
from .params import TABLE_1, ConfigError, RobotParameters
from .plant import Sinusoid, SlopeProfile
from .prolongation import ProlongationBounds
from .reference import Profile
from .tunables import MAX_SAMPLES, SCENARIO_ROWS, read_mapping, set_path, tunable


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
    #: |alpha-hat| clamp of psi_ref [rad]; None: ``controller.bounds.alpha``.
    alpha_limit: float | None = None

    def __post_init__(self) -> None:
        if self.alpha_limit is None:
            object.__setattr__(self, "alpha_limit", self.controller.bounds.alpha)
        samples = self.duration * self.control_rate
        if samples > MAX_SAMPLES:
            raise ConfigError(
                f"'duration' x 'rate' must be at most {MAX_SAMPLES} samples, got "
                f"{self.duration:g} s x {self.control_rate:g} Hz = {samples:.4g}"
            )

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
        """Copy with the CLI-level overrides; ``plant`` sets the plant and internal model.

        Each value is checked by its tunable (``control.law``, ``plant.model``, ``rate``,
        ``duration``).
        """
        changes: dict[str, Any] = {}
        if law is not None:
            law = tunable("control.law").parse(law)
            changes["controller"] = dataclasses.replace(self.controller, law=law)
        if plant is not None:
            plant = tunable("plant.model").parse(plant, "plant")
            changes["plant_model"] = plant
            changes["control_model"] = plant
        if control_rate is not None:
            changes["control_rate"] = tunable("rate").parse(control_rate)
        if duration is not None:
            changes["duration"] = tunable("duration").parse(duration)
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------------------------
# Loading and validation.
class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats: ``1e-9`` and ``1e308`` are numbers (YAML 1.1,
    PyYAML's default, reads them as strings), as ROS params files and rcl read them."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def load_yaml(text: str) -> Any:
    """Parse YAML text as the scenario loader does (safe, YAML 1.2 floats)."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
def _owner_sections() -> dict[str, str]:
    """Scenario attribute a row feeds (``controller``) -> its section of the file (``control``)."""
    sections: dict[str, str] = {}
    for name, row in SCENARIO_ROWS.items():
        owner = row.field.rpartition(".")[0]
        sections.setdefault(owner, name.rpartition(".")[0])
    return sections


_SECTIONS = _owner_sections()


def scenario_from_values(values: Mapping[str, Any]) -> Scenario:
    """The :class:`Scenario` of parsed tunable values ``{name: value}`` (the others: defaults).

    Each value goes to the dataclass field its row names (:attr:`Tunable.field`); what is
    not given keeps the dataclass default.

    Raises:
        ConfigError: a check across fields failed (distinct poles, sorted slope changes,
            duration x rate, ...), naming the section.
    """
    parts: dict[str, dict[str, Any]] = {}
    for name, value in values.items():
        owner, _, attr = SCENARIO_ROWS[name].field.rpartition(".")
        parts.setdefault(owner, {})[attr] = value

    def make(cls: Any, owner: str, **extra: Any) -> Any:
        try:
            return cls(**parts.get(owner, {}), **extra)
        except (TypeError, ValueError) as exc:
            section = _SECTIONS.get(owner) or "scenario"
            raise ConfigError(f"'{section}': {exc}") from None

    bounds = make(ProlongationBounds, "bounds")
    return make(
        Scenario, "",
        robot=make(RobotParameters, "robot"),
        mismatch=dict(parts.get("mismatch", {})),
        controller=make(ControllerConfig, "controller", bounds=bounds),
        observer=make(ObserverConfig, "observer", bounds=bounds),
        x_reference=make(Profile, "x_reference"),
        delta_reference=make(Profile, "delta_reference"),
        slope=make(SlopeProfile, "slope"),
    )  # fmt: skip


def scenario_from_mapping(data: Any, *, where: str = "scenario") -> Scenario:
    """Validate a parsed YAML mapping into a :class:`Scenario`; errors name the field."""
    return scenario_from_values(read_mapping(data, where))


def scenario_value(scenario: Scenario, name: str) -> Any:
    """The value of scenario tunable ``name`` in ``scenario`` (``rate`` -> its control rate)."""
    owner, _, attr = SCENARIO_ROWS[name].field.rpartition(".")
    if owner == "mismatch":
        return scenario.mismatch.get(attr, 1.0)
    parent: Any = scenario
    for part in {"bounds": "controller.bounds"}.get(owner, owner).split("."):
        parent = getattr(parent, part) if part else parent
    return getattr(parent, attr)


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    folder = resources.files("twsbr_core") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_scenario(
    name_or_path: str | Path, overrides: Mapping[str, Any] | None = None
) -> Scenario:
    """A shipped scenario by name (e.g. ``paper_scenario_1``) or a YAML file path.

    Args:
        name_or_path: shipped name or YAML path.
        overrides: scenario tunables ``{name: value}`` set on top of the file (ROS
            parameters, flags); they are checked like the file's own values.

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
        data = load_yaml(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML: {' '.join(str(exc).split())}") from None
    for name, value in (overrides or {}).items():
        if not tunable(name).in_scenario:
            raise ConfigError(f"'{name}' is not a scenario key")
        data = set_path(data if isinstance(data, Mapping) else {}, name, value)
    try:
        return scenario_from_mapping(data, where=where)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
