"""The scenario of a run as rows a person reads (the report's scenario table).

:func:`resolve_scenario` finds the :class:`~twsbr_core.scenario.Scenario` a run used: the
file or name given on the command line, else the ``scenario`` block that ``twsbr-launch`` and
``twsbr-simulate`` write into ``metrics.json`` (its name plus the overrides it records: law,
plant and internal model, control rate, duration). :func:`scenario_rows` turns it into
``(group, setting, value)`` text rows, units in the value.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from twsbr_core.loop import FALL_PITCH
from twsbr_core.params import ConfigError
from twsbr_core.plant import Sinusoid
from twsbr_core.reference import Profile
from twsbr_core.scenario import Scenario, load_scenario

#: metrics.json ``scenario`` keys that override the loaded scenario (Scenario field names).
RECORDED_OVERRIDES = ('plant_model', 'control_model', 'control_rate', 'duration')
_CHANNEL = {0: ('d1', 'x', 'm/s^2'), 1: ('d2', 'psi', 'rad/s^2'), 2: ('d3', 'delta', 'rad/s^2')}
#: Units of the observer settings (ObserverConfig fields); fields not listed show as they are.
_OBSERVER_UNITS = {'theta': '1/s', 'max_substep': 's', 'initial_alpha': 'rad'}

Row = tuple[str, str, str]


def resolve_scenario(recorded: Any, given: str | None) -> tuple[Scenario | None, str]:
    """``(scenario, how it was found)``; scenario None (and the reason) when it cannot be.

    Args:
        recorded: the ``scenario`` entry of the run's metrics.json (a mapping with ``name``
            and the overrides, a bare name, or None for a bag).
        given: ``--scenario`` (a shipped name or a YAML file), or None.
    """
    block = recorded if isinstance(recorded, Mapping) else {}
    name = given or block.get('name') or (recorded if isinstance(recorded, str) else None)
    if not name:
        return None, ('the input does not record its scenario (a bag has none); '
                      'twsbr-report --scenario NAME_OR_YAML shows it')
    try:
        scenario = load_scenario(name)
    except ConfigError as exc:
        return None, f'{exc}; twsbr-report --scenario NAME_OR_YAML shows it'
    changes: dict[str, Any] = {}
    if block and block.get('name') == scenario.name:
        if block.get('law') and block['law'] != scenario.controller.law:
            changes['controller'] = dataclasses.replace(scenario.controller, law=block['law'])
        for key in RECORDED_OVERRIDES:
            if block.get(key) is not None and block[key] != getattr(scenario, key):
                changes[key] = type(getattr(scenario, key))(block[key])
    try:
        scenario = dataclasses.replace(scenario, **changes)
    except (TypeError, ValueError) as exc:
        return None, f'metrics.json scenario block does not apply to {name}: {exc}'
    source = f'--scenario {given}' if given else f'shipped scenario {name!r}'
    how = f'{source}' + (f', with the overrides recorded in metrics.json ({", ".join(changes)})'
                         if changes else '')
    return scenario, how


def _num(value: float, unit: str = '') -> str:
    text = f'{value:.6g}'
    return f'{text} {unit}' if unit else text


def _vector(values: Sequence[float], unit: str = '') -> str:
    return '[' + ', '.join(f'{v:.6g}' for v in values) + ']' + (f' {unit}' if unit else '')


def slope_text(scenario: Scenario) -> str:
    """alpha(t) in words: ``0 rad; from t = 20 s ramp to 0.1 rad over 1 s``."""
    profile = scenario.slope
    parts = [_num(profile.initial, 'rad')]
    for c in profile.changes:
        if c.duration > 0:
            parts.append(f'from t = {c.time:g} s ramp to {c.value:g} rad over {c.duration:g} s')
        else:
            parts.append(f'at t = {c.time:g} s step to {c.value:g} rad')
    return '; '.join(parts) + ('' if profile.changes else ' (constant)')


def _profile_text(profile: Profile, unit: str) -> str:
    parts = [_num(profile.initial, unit)]
    for m in profile.moves:
        parts.append(f'from t = {m.start:g} s move {m.distance:+g} {unit} '
                     f'(max {m.max_speed:g} {unit}/s, max {m.max_acceleration:g} {unit}/s^2)')
    return '; '.join(parts)


def disturbance_text(term: Sinusoid) -> str:
    """``d1 (x) = -0.3 sin(9.425 t) m/s^2`` (+ phase when nonzero)."""
    label, channel, unit = _CHANNEL[term.channel]
    phase = '' if term.phase == 0 else f' {"+" if term.phase > 0 else "-"} {abs(term.phase):.4g}'
    return (f'{label} ({channel}) = {term.amplitude:g} sin({term.frequency:.4g} t{phase}) '
            f'{unit}')


def scenario_rows(scenario: Scenario) -> list[Row]:
    """The scenario as ``(group, setting, value)`` rows, in reading order."""
    ctrl = scenario.controller
    obs = scenario.observer
    pb = ctrl.bounds
    rows: list[Row] = [('run', 'name', scenario.name)]
    if scenario.description:
        rows.append(('run', 'description', ' '.join(scenario.description.split())))
    rows += [
        ('run', 'duration', _num(scenario.duration, 's')),
        ('run', 'initial state [x, psi, delta, x\', psi\', delta\']',
         _vector(scenario.initial_state, '(SI)')),
        ('law', 'control law', ctrl.law),
    ]
    if ctrl.law != 'lqr':
        rows += [
            ('law', 'k, epsilon, beta, lambda',
             f'{ctrl.k:g}, {ctrl.epsilon:g}, {ctrl.beta:g}, {ctrl.lam:g} 1/s'),
        ]
        if ctrl.law == 'coupled':
            rows.append(('law', 'sliding poles', _vector(ctrl.sliding_poles, '1/s')))
    rows += [
        ('law', 'pitch reference psi_ref', scenario.psi_reference),
        ('law', 'internal model (observer, controller, psi_ref)', scenario.control_model),
        ('plant', 'plant model', scenario.plant_model),
        ('plant', 'RK4 step', _num(scenario.plant_step, 's')),
        ('plant', 'parameter mismatch (true = nominal x factor)',
         ', '.join(f'{k} x {v:g}' for k, v in sorted(scenario.mismatch.items())) or 'none'),
        ('rate', 'observer and controller rate',
         f'{scenario.control_rate:g} Hz (period {1e3 / scenario.control_rate:g} ms)'),
        ('limits', 'wheel torque limit |C_L|, |C_R|', _num(ctrl.torque_limit, 'N m')),
        ('limits', 'prolongation bounds |psi|, |psi\'|, |alpha|',
         f'{pb.psi:g} rad, {pb.psi_dot:g} rad/s, {pb.alpha:g} rad (alpha-hat is clipped '
         'there)'),
        ('limits', 'fall', f'|psi| > {FALL_PITCH:g} rad stops the run'),
        ('reference', 'x_r', _profile_text(scenario.x_reference, 'm')),
        ('reference', 'delta_r', _profile_text(scenario.delta_reference, 'rad')),
        ('slope', 'alpha(t)', slope_text(scenario)),
        ('disturbances', 'd(t), added to the accelerations',
         '; '.join(disturbance_text(d) for d in scenario.disturbance) or 'none'),
        ('noise', 'measurement noise on [x, psi, delta]',
         (f'white, power {scenario.noise_power:g} (variance power / period), '
          f'seed {scenario.noise_seed}') if scenario.noise_power > 0 else 'none'),
    ]
    if ctrl.law == 'lqr':
        rows.append(('observer', 'observer', 'the LQR baseline\'s linear (Luenberger) observer, '
                     'no slope estimate; the observer (7) settings are not used'))
        return rows
    for f in dataclasses.fields(obs):
        if f.name == 'bounds':
            continue
        value = getattr(obs, f.name)
        unit = _OBSERVER_UNITS.get(f.name, '')
        if isinstance(value, bool):
            text = 'yes' if value else 'no'
        elif isinstance(value, (int, float)) and math.isfinite(value):
            text = _num(value, unit)
        elif isinstance(value, tuple) and all(isinstance(v, (int, float)) for v in value):
            text = _vector(value, unit or ('(SI)' if f.name == 'initial_estimate' else ''))
        else:
            text = str(value)
        rows.append(('observer', f.name, text))
    return rows
