"""ROS parameters of the twsbr nodes, declared from the tunables table.

A node lists the tunables it uses (names of :data:`twsbr_core.tunables.TUNABLES`) and
declares them in one call::

    PARAMETERS = ('scenario', 'rate', 'observer.theta', 'diagnostics_period')

    params = declare_parameters(self, PARAMETERS)
    self.scenario = params.scenario       # the scenario with the set overrides applied
    period = params['diagnostics_period']

Each parameter gets a read-only :class:`ParameterDescriptor` (type, description with unit,
range, what unset means). A scenario tunable is declared typed **without a value**: unset
means "the scenario's value", no sentinel. A set value is checked by its row
(:meth:`twsbr_core.tunables.Tunable.parse`: integers are fine where a double is expected,
``-p rate:=100``) before it is declared.

rclpy ignores overrides (``-p``, params files) of parameters a node never declares; here an
override the node did not declare is an error naming it and the closest name the node knows
(:func:`refuse_unknown`), so ``-p torque_limt:=5.0`` stops the node with exit status 2
instead of running it at 100 N m.
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from twsbr_core.params import ConfigError
from twsbr_core.scenario import Scenario, load_scenario, scenario_value
from twsbr_core.tunables import (
    BOOL,
    FLOAT,
    FLOATS,
    INT,
    RECORDS,
    STR,
    STRS,
    UNSET,
    Tunable,
    closest,
    format_value,
    tunable,
)

_TYPES = {
    FLOAT: Parameter.Type.DOUBLE, INT: Parameter.Type.INTEGER, BOOL: Parameter.Type.BOOL,
    STR: Parameter.Type.STRING, FLOATS: Parameter.Type.DOUBLE_ARRAY,
    STRS: Parameter.Type.STRING_ARRAY,
}  # fmt: skip


def unset_text(row: Tunable, has_scenario: bool = True) -> str:
    """What an unset parameter of ``row`` means on a node (with a ``scenario`` parameter, or
    not), for descriptions and params files."""
    if row.in_scenario:
        return "the scenario's value" if has_scenario else 'the default'
    if row.unset_from:
        return f'the value of {row.unset_from}'
    return row.unset


def descriptor(row: Tunable, has_scenario: bool = True) -> ParameterDescriptor:
    """The read-only descriptor of ``row``'s parameter (type, description, range) on a node
    with (or without) a ``scenario`` parameter."""
    if row.kind == RECORDS:
        raise AssertionError(f'{row.name} is a list of mappings: not a ROS parameter')
    unit = f' [{row.unit}]' if row.unit else ''
    unset = unset_text(row, has_scenario)
    desc = ParameterDescriptor(
        name=row.name,
        type=_TYPES[row.kind].value,
        description=f'{row.description}{unit}' + (f' Unset: {unset}.' if unset else ''),
        additional_constraints=row.range_text(),
        read_only=True,  # the core objects are built once, from the values at start-up
    )
    if row.range is not None and row.kind in (FLOAT, FLOATS):
        desc.floating_point_range = [
            FloatingPointRange(from_value=row.range.low, to_value=row.range.high, step=0.0)
        ]
    if row.range is not None and row.kind == INT:
        desc.integer_range = [
            IntegerRange(from_value=int(row.range.low), to_value=int(row.range.high), step=0)
        ]
    return desc


def _ros_value(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def refuse_unknown(node: Node, overrides: Mapping[str, Any]) -> None:
    """Raise if an override (``-p``, params file) names a parameter ``node`` did not declare.

    rclpy keeps a node's overrides from the command line and its params files (the node's own
    section and ``/**``) and silently drops those never declared; this compares them with the
    declared parameters (``use_sim_time`` and rclpy's own included).

    Raises:
        ConfigError: ``unknown parameter 'torque_limt' for twsbr_controller; did you mean
            'control.torque_limit'?``
    """
    unknown = sorted(name for name in overrides if not node.has_parameter(name))
    if not unknown:
        return
    declared = list(node._parameters)  # rclpy's declared parameters (no public accessor)
    parts = []
    for name in unknown:
        close = closest(name, declared)
        parts.append(f"'{name}'" + (f" (did you mean '{close}'?)" if close else ''))
    known = '' if any(closest(n, declared) for n in unknown) else f'; known: {sorted(declared)}'
    raise ConfigError(f'unknown parameter{"s" if len(parts) > 1 else ""} for '
                      f'{node.get_name()}: {", ".join(parts)}{known}')


class NodeParameters(Mapping[str, Any]):
    """The values of one node's tunables.

    ``params[name]`` is the set value; unset, the value of the row's ``unset_from`` tunable,
    or for a scenario tunable the scenario's value (a node without a scenario: the table's
    default), or the node-only row's default (``None`` when it has none: the node decides).
    """

    def __init__(self, names: Sequence[str], values: Mapping[str, Any]) -> None:
        self._names = tuple(names)
        self._values = dict(values)  # name -> set value, or None

    def __getitem__(self, name: str) -> Any:
        if name not in self._names:
            raise KeyError(f'{name!r} is not a parameter of this node (add it to its list)')
        return self._resolve(name)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def is_set(self, name: str) -> bool:
        """Whether ``name`` was given (command line, params file, ``parameter_overrides``)."""
        return self._values.get(name) is not None

    def _resolve(self, name: str) -> Any:
        value = self._values.get(name)
        if value is not None:
            return value
        row = tunable(name)
        if row.unset_from:
            return self._resolve(row.unset_from)
        if row.in_scenario and 'scenario' in self._names:
            return scenario_value(self.scenario, name)
        default = row.default_value()
        return None if default is UNSET else default

    @property
    def overrides(self) -> dict[str, Any]:
        """The scenario tunables that are set: ``{name: value}``."""
        return {n: v for n, v in self._values.items() if v is not None and tunable(n).in_scenario}

    @functools.cached_property
    def scenario(self) -> Scenario:
        """The scenario named by ``scenario``, with the set scenario tunables on top.

        Raises:
            ConfigError: unknown scenario, invalid file, or a check across values failed.
        """
        if 'scenario' not in self._names:
            raise AssertionError("this node has no 'scenario' parameter")
        return load_scenario(self._resolve('scenario'), self.overrides)


def declare_parameters(node: Node, names: Sequence[str]) -> NodeParameters:
    """Declare the tunables ``names`` on ``node`` and return their values.

    Refuses overrides of anything else (:func:`refuse_unknown`), so call it once, with every
    parameter the node uses, before anything else reads parameters.

    Raises:
        ConfigError: a bad value (naming the parameter and what is allowed) or an unknown
            parameter. rclpy's own type check never sees a bad value: each value is checked
            by its row first.
    """
    overrides = {name: p.value for name, p in node._parameter_overrides.items()
                 if p.type_ != Parameter.Type.NOT_SET}
    values: dict[str, Any] = {}
    for name in names:
        row = tunable(name)
        if name in overrides:
            value = row.parse(overrides[name])
        elif row.in_scenario:
            value = None  # unset: the scenario's
        else:
            default = row.default_value()
            value = None if default is UNSET else default
        values[name] = value if (value is not None and name in overrides) else None
        declared = _ros_value(value) if value is not None else _TYPES[row.kind]
        node.declare_parameter(
            name, declared, descriptor(row, 'scenario' in names), ignore_override=True
        )
    refuse_unknown(node, overrides)
    return NodeParameters(names, values)


def node_parameters(modules: Sequence[tuple[str, str]]) -> dict[str, tuple[str, ...]]:
    """The tunables each node process declares (its module's ``PARAMETERS``), by key.

    ``modules``: (key, module run with ``python -m``) pairs.
    """
    return {key: tuple(importlib.import_module(module).PARAMETERS) for key, module in modules}


def node_executable(module: str, python: str = sys.executable) -> list[str]:
    """How to start the node of ``module`` (``<package>.<executable>``, e.g. twsbr_sim.sim_node).

    As ``ros2 run <package> <executable>`` finds it: the executable ``lib/<package>/<executable>``
    under the package's prefix in the ament index (a colcon install, or a ROS install);
    otherwise (a pip / venv install, whose console scripts live in ``bin/``) ``python -m module``
    with this interpreter.
    """
    package, executable = module.split('.', 1)
    try:
        from ament_index_python.packages import get_package_prefix

        path = Path(get_package_prefix(package)) / 'lib' / package / executable
    except (ImportError, LookupError, OSError):  # no ament index, or not in it
        path = None
    if path is not None and path.is_file() and os.access(path, os.X_OK):
        return [str(path)]
    return [python, '-m', module]


def process_commands(
    modules: Sequence[tuple[str, str]], values: Mapping[str, Any], python: str = sys.executable
) -> dict[str, list[str]]:
    """``<node executable> --ros-args -p ...`` per process of ``modules`` (the executable as
    :func:`node_executable` finds it): each value goes to the processes that declare it
    (:func:`route`), ``use_sim_time`` to all in lockstep (``values['mode']``, default lockstep).

    Raises:
        ConfigError: a value no process declares.
    """
    routed = route(values, node_parameters(modules))
    lockstep = values.get('mode', tunable('mode').default) == 'lockstep'
    sim_time = ['-p', 'use_sim_time:=true'] if lockstep else []
    return {
        key: [*node_executable(module, python), '--ros-args', *sim_time,
              *ros_arguments(routed[key])]
        for key, module in modules
    }


def route(
    values: Mapping[str, Any], processes: Mapping[str, Sequence[str]]
) -> dict[str, dict[str, Any]]:
    """Give each value to every process that declares it (``processes``: key -> names).

    Raises:
        ConfigError: a value no process declares (it would be refused, or silently unused).
    """
    routed: dict[str, dict[str, Any]] = {key: {} for key in processes}
    for name, value in values.items():
        takers = [key for key, names in processes.items() if name in names]
        if not takers:
            raise ConfigError(f"'{name}' is not a parameter of any of {sorted(processes)}")
        for key in takers:
            routed[key][name] = value
    return routed


def ros_arguments(values: Mapping[str, Any]) -> list[str]:
    """``['-p', 'name:=text', ...]`` for ``{name: value}`` (strings quoted: ``'123'`` stays
    a string)."""
    out = []
    for name, value in values.items():
        if isinstance(value, str):
            text = _quoted(value)
        elif isinstance(value, tuple | list) and value and isinstance(value[0], str):
            text = '[' + ', '.join(_quoted(v) for v in value) + ']'
        else:
            text = format_value(value)
        out += ['-p', f'{name}:={text}']
    return out


def _quoted(text: str) -> str:
    """``text`` as rcl reads it back as that string: plain when YAML agrees, else quoted
    (``'123'``, ``'true'``)."""
    try:
        if yaml.safe_load(text) == text and not text.startswith(('[', '{', "'", '"')):
            return text
    except yaml.YAMLError:
        pass
    return "'" + text.replace("'", "''") + "'"


__all__ = [
    'NodeParameters', 'declare_parameters', 'descriptor', 'node_parameters', 'process_commands',
    'refuse_unknown', 'ros_arguments', 'route',
    'unset_text',
]
