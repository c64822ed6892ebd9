"""ROS parameter plumbing shared by the four twsbr nodes.

Each node declares its design parameters with :func:`declare` (a described, typed, ranged
ROS parameter) and turns them into a :class:`~twsbr_core.scenario.Scenario` with
:func:`scenario_from_parameters`: the scenario named by the ``scenario`` parameter is loaded
and every non-empty override is applied on top. The core objects are then built from that
scenario by :mod:`twsbr_core.loop`, so a node computes exactly what the offline
simulator computes for the same scenario.

Convention for overrides: an empty string, ``0`` / ``0.0`` or an empty array means "take the
value from the scenario"; where 0 is itself meaningful (noise power, seed) the sentinel is a
negative number (documented on the parameter).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from twsbr_core.params import ConfigError
from twsbr_core.scenario import Scenario, load_scenario

#: Default scenario of every node (a shipped scenario name or a YAML path).
DEFAULT_SCENARIO = 'paper_scenario_1'

#: Upper end of the ranges of the "positive" float parameters (ROS ranges need a bound).
_FLOAT_MAX = 1.0e9

_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}


def declare(
    node: Node,
    name: str,
    default: Any,
    description: str,
    *,
    float_range: tuple[float, float] | None = None,
    int_range: tuple[int, int] | None = None,
    read_only: bool = True,
    constraints: str = '',
) -> Any:
    """Declare one parameter with a :class:`ParameterDescriptor` and return its value.

    Args:
        node: the node that owns the parameter.
        name: parameter name.
        default: default value; its Python type fixes the ROS type (lists: arrays).
        description: human-readable meaning, with SI units.
        float_range: inclusive ``(from, to)`` range of a double parameter.
        int_range: inclusive ``(from, to)`` range of an integer parameter.
        read_only: ``True`` when changing it at runtime is unsafe (the core objects are built
            once, at start-up, from the parameters).
        constraints: free-text ``additional_constraints`` of the descriptor.

    Raises:
        rclpy.exceptions.ParameterException: an override has the wrong type or is out of
            range (rclpy checks the descriptor when declaring).
    """
    descriptor = ParameterDescriptor(
        name=name,
        description=description,
        read_only=read_only,
        additional_constraints=constraints,
    )
    if isinstance(default, list):
        descriptor.type = ParameterType.PARAMETER_DOUBLE_ARRAY if (
            not default or isinstance(default[0], float)
        ) else ParameterType.PARAMETER_STRING_ARRAY
    else:
        descriptor.type = _TYPES[type(default)]
    if float_range is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float_range[0], to_value=float_range[1], step=0.0)
        ]
    if int_range is not None:
        descriptor.integer_range = [
            IntegerRange(from_value=int_range[0], to_value=int_range[1], step=0)
        ]
    if isinstance(default, list) and not default:
        # An empty default has no ROS type: declare a typed parameter without a value.
        value = node.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, descriptor).value
        return [] if value is None else list(value)
    return node.declare_parameter(name, default, descriptor).value


def declare_scenario(node: Node) -> str:
    """Declare the common ``scenario`` parameter and return it."""
    return declare(
        node,
        'scenario',
        DEFAULT_SCENARIO,
        'Scenario: a shipped name (paper_scenario_1, paper_scenario_2) or a YAML file path.',
    )


def positive_range() -> tuple[float, float]:
    """Range of a "positive, 0 = from scenario" double parameter."""
    return (0.0, _FLOAT_MAX)


def _replace(obj: Any, where: str, **changes: Any) -> Any:
    """``dataclasses.replace`` that reports the core's validation error as a ConfigError."""
    try:
        return dataclasses.replace(obj, **changes)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'{where}: {exc}') from None


def _set(values: Mapping[str, Any]) -> dict[str, Any]:
    """The overrides that are set: drops None, '', 0 and empty sequences."""
    out = {}
    for key, value in values.items():
        if value is None or value == '':
            continue
        if hasattr(value, '__len__') and not isinstance(value, str) and len(value) == 0:
            continue
        if isinstance(value, int | float) and not isinstance(value, bool) and value == 0:
            continue
        out[key] = value
    return out


def scenario_from_parameters(
    name_or_path: str,
    *,
    duration: float = 0.0,
    control_rate: float = 0.0,
    law: str = '',
    plant_model: str = '',
    control_model: str = '',
    plant_step: float = 0.0,
    noise_power: float = -1.0,
    noise_seed: int = -1,
    observer: Mapping[str, Any] | None = None,
    controller: Mapping[str, Any] | None = None,
    psi_reference: str = '',
    alpha_limit: float = 0.0,
) -> Scenario:
    """Load ``name_or_path`` and apply the node-level overrides that are set.

    Args:
        name_or_path: shipped scenario name or YAML path.
        duration: run length [s] (0 = scenario).
        control_rate: observer/controller sample rate [Hz] (0 = scenario).
        law: ``coupled`` | ``paper`` | ``lqr`` ('' = scenario).
        plant_model: model of the simulated robot ('' = scenario).
        control_model: internal model of observer/reference/controller ('' = scenario).
        plant_step: plant RK4 step [s] (0 = scenario).
        noise_power: measurement noise power [SI^2 s] (< 0 = scenario; 0 disables noise).
        noise_seed: noise RNG seed (< 0 = scenario).
        observer: ObserverConfig field -> value (theta, p0, output_gain, max_substep); 0 = keep.
        controller: ControllerConfig field -> value (k, epsilon, beta, lam, sliding_poles,
            torque_limit); 0 / empty = keep.
        psi_reference: ``exact`` | ``paper`` ('' = scenario).
        alpha_limit: |alpha-hat| clamp of psi_ref [rad] (0 = scenario's bound).

    Raises:
        ConfigError: unknown scenario, invalid file, or an invalid override value.
    """
    scenario = load_scenario(name_or_path)
    scenario = scenario.with_overrides(
        law=law or None,
        duration=duration or None,
        control_rate=control_rate or None,
    )
    top: dict[str, Any] = {}
    if plant_model or control_model:
        # with_overrides(plant=) sets both; here each side may be set on its own.
        from twsbr_core.models import MODELS

        for value, key in ((plant_model, 'plant_model'), (control_model, 'control_model')):
            if value:
                if value not in MODELS:
                    raise ConfigError(f'{key} must be one of {sorted(MODELS)}, got {value!r}')
                top[key] = value
    if plant_step:
        if not (math.isfinite(plant_step) and plant_step > 0):
            raise ConfigError(f'plant_step must be > 0, got {plant_step!r}')
        top['plant_step'] = float(plant_step)
    if noise_power >= 0:
        top['noise_power'] = float(noise_power)
    if noise_seed >= 0:
        top['noise_seed'] = int(noise_seed)
    if psi_reference:
        from twsbr_core.reference import PSI_REFERENCE_MODES

        if psi_reference not in PSI_REFERENCE_MODES:
            raise ConfigError(
                f'psi_reference_mode must be one of {PSI_REFERENCE_MODES}, got {psi_reference!r}'
            )
        top['psi_reference'] = psi_reference
    obs_changes = _set(observer or {})
    if obs_changes:
        top['observer'] = _replace(scenario.observer, 'observer', **obs_changes)
    ctl_changes = _set(controller or {})
    if 'sliding_poles' in ctl_changes:
        ctl_changes['sliding_poles'] = tuple(float(p) for p in ctl_changes['sliding_poles'])
    ctrl = scenario.controller
    if ctl_changes:
        ctrl = _replace(ctrl, 'controller', **ctl_changes)
    if alpha_limit:
        ctrl = _replace(ctrl, 'controller', bounds=_replace(ctrl.bounds, 'alpha_limit',
                                                            alpha=float(alpha_limit)))
    if ctrl is not scenario.controller:
        top['controller'] = ctrl
    return _replace(scenario, 'scenario', **top) if top else scenario
