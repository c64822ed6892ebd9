"""Physical parameters of the two-wheeled self-balancing robot (paper, Table 1).

All values are SI. The names follow the paper so the model code reads like eq. (1).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """A configuration file or mapping is invalid; the message names the offending field."""


@dataclass(frozen=True)
class RobotParameters:
    """Robot parameters, Table 1 of the paper (defaults), SI units.

    Attributes:
        M_p: Body mass including the loads [kg] (the paper calls it the total mass, but eq. (1)
            uses it as the mass of the pendulum body only).
        M_r: Mass of one wheel [kg].
        D: Distance between the contact patches of the two wheels [m].
        L: Distance from the wheel axle to the body's centre of mass [m].
        R: Wheel radius [m].
        g: Gravity acceleration [m/s^2].
        J_p: Body moment of inertia about the pitch axis, at its centre of mass [kg m^2].
        J_delta: Body moment of inertia about the vertical (yaw) axis [kg m^2].
        J_r: Moment of inertia of one wheel about its axle [kg m^2].
    """

    M_p: float = 20.82
    M_r: float = 0.420
    D: float = 0.438
    L: float = 0.4
    R: float = 0.106
    g: float = 9.8
    J_p: float = 0.28
    J_delta: float = 1.12
    J_r: float = 0.1

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"robot parameter '{field.name}' must be a number, got {value!r}")
            if not math.isfinite(value) or value <= 0.0:
                raise ConfigError(
                    f"robot parameter '{field.name}' must be finite and > 0, got {value!r}"
                )
            object.__setattr__(self, field.name, float(value))

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = "robot") -> RobotParameters:
        """Build from a mapping; every field must be present (no silent defaults from a file)."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"'{where}' must be a mapping of parameter names to numbers")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ConfigError(f"'{where}': unknown parameter(s) {unknown}; expected {names}")
        missing = [n for n in names if n not in data]
        if missing:
            raise ConfigError(f"'{where}': missing parameter(s) {missing}")
        try:
            return cls(**{n: data[n] for n in names})
        except ConfigError as exc:
            raise ConfigError(f"'{where}': {exc}") from None

    @classmethod
    def from_yaml(cls, path: str | Path) -> RobotParameters:
        """Load from a YAML file holding the nine Table 1 fields at top level."""
        with open(path, encoding="utf-8") as stream:
            data = yaml.safe_load(stream)
        return cls.from_mapping(data, where=str(path))

    def scaled(self, **factors: float) -> RobotParameters:
        """Return a copy with some fields multiplied by factors, e.g. ``scaled(M_p=1.2)``."""
        return dataclasses.replace(self, **{k: getattr(self, k) * v for k, v in factors.items()})

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


TABLE_1 = RobotParameters()
