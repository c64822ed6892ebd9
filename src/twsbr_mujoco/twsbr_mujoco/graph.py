"""Process list of the MuJoCo graph: MuJoCo plant + ros2_control adapter + the three nodes.

::

    plant (twsbr_mujoco.plant_node)  --/joint_states, imu-->  adapter (twsbr_ros2_control)
    adapter --measured_positions--> observer --> reference --> controller
    controller --wheel_effort_commands--> adapter --/effort_controller/commands--> plant

The observer, reference and controller are started exactly as ``twsbr-launch`` starts them
(same parameters); only the simulator is replaced by the plant and the adapter. The plant's
process is keyed ``'sim'`` so a launcher that waits for ``'sim'`` to exit works unchanged.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from twsbr_common.params import scenario_from_parameters

#: Node processes: (key, module run with ``python -m``).
NODES = (
    ('sim', 'twsbr_mujoco.plant_node'),
    ('adapter', 'twsbr_ros2_control.adapter_node'),
    ('observer', 'twsbr_observer.observer_node'),
    ('reference', 'twsbr_reference.reference_node'),
    ('controller', 'twsbr_controller.controller_node'),
)
#: Internal models the observer / reference / controller accept (the plant is MuJoCo).
INTERNAL_MODELS = ('physical', 'paper')


def config_file(name: str) -> Path:
    """Path of a file shipped in this package's ``config/`` (source tree or install share).

    Raises:
        FileNotFoundError: no such file.
    """
    candidates = [
        Path(__file__).resolve().parents[1] / 'config' / name,  # source / editable install
        Path(sys.prefix) / 'share' / 'twsbr_mujoco' / 'config' / name,  # pip install
    ]
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory('twsbr_mujoco')) / 'config' / name)
    except Exception:  # no ament index (AMENT_PREFIX_PATH unset): the paths above only
        pass
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f'twsbr_mujoco config file {name!r} not found in {candidates}')


#: The acceptance scenario of the MuJoCo graph (see config/mujoco_move_slope.yaml).
ACCEPTANCE_SCENARIO = 'mujoco_move_slope.yaml'


def _param(name: str, value: Any) -> list[str]:
    if isinstance(value, bool):
        text = 'true' if value else 'false'
    elif isinstance(value, float):
        text = repr(value)  # a ROS double always has a decimal point or exponent
    elif isinstance(value, list | tuple):
        text = '[' + ', '.join(repr(float(v)) for v in value) + ']'
    else:
        text = str(value)
    return ['-p', f'{name}:={text}']


def node_commands(
    scenario: str,
    *,
    mode: str = 'lockstep',
    duration: float | None = None,
    rate: float | None = None,
    law: str | None = None,
    model: str | None = None,
    wait_for_monitor: bool = True,
    wheel_axis_signs: Sequence[float] = (1.0, 1.0),
    pairing: str = 'exact',
    python: str = sys.executable,
) -> dict[str, list[str]]:
    """Command line of each process of the MuJoCo graph.

    Args:
        scenario: shipped scenario name or YAML path (slope, initial state, duration, rate,
            observer/controller settings; the plant ignores its disturbance and noise).
        mode: ``lockstep`` (``/clock``, use_sim_time everywhere) or ``realtime``.
        duration: run length [s] (None = scenario).
        rate: control / sample rate [Hz] (None = scenario).
        law: control law override (None = scenario).
        model: internal model of observer / reference / controller, ``physical`` | ``paper``
            (None = scenario).
        wait_for_monitor: the plant waits for a recorder (``recorder_ready``) before stepping.
        wheel_axis_signs: (left, right) hinge axis signs, given to plant and adapter alike.
        pairing: adapter joint_states/imu pairing (``exact``: the plant stamps both alike;
            ``latest`` behaves as with a real robot's unsynchronized broadcasters).
        python: interpreter of the node processes.

    Raises:
        twsbr_core.params.ConfigError: bad scenario or override.
    """
    if Path(scenario).suffix in ('.yaml', '.yml') or Path(scenario).exists():
        scenario = str(Path(scenario).resolve())
    if model is not None and model not in INTERNAL_MODELS:
        raise ValueError(f'model must be one of {INTERNAL_MODELS}, got {model!r}')
    sc = scenario_from_parameters(scenario, duration=duration or 0.0,
                                  control_rate=rate or 0.0, law=law or '',
                                  control_model=model or '')
    common = _param('scenario', scenario)
    if mode == 'lockstep':
        common += _param('use_sim_time', True)
    signs = [float(s) for s in wheel_axis_signs]
    per: dict[str, list[str]] = {key: [] for key, _ in NODES}
    per['sim'] += _param('mode', mode) + _param('wait_for_monitor', wait_for_monitor)
    per['sim'] += _param('exit_at_end', True) + _param('wheel_axis_signs', signs)
    if duration is not None:
        per['sim'] += _param('duration', float(duration))
    if rate is not None:
        per['sim'] += _param('rate_hz', float(rate))
    per['adapter'] = [
        *_param('wheel_radius', sc.robot.R), *_param('wheel_separation', sc.robot.D),
        *_param('wheel_axis_signs', signs),
        *_param('x_initial', float(sc.initial_state[0])),
        *_param('delta_initial', float(sc.initial_state[2])),
        # The plant stamps joint_states and imu of one sample alike, in both modes.
        *_param('pairing', pairing),
    ]
    if model is not None:
        for key in ('observer', 'reference', 'controller'):
            per[key] += _param('model', model)
    if law is not None:  # the observer too: law lqr pairs with the linear observer
        per['controller'] += _param('law', law)
        per['observer'] += _param('law', law)
    return {
        key: [python, '-m', module, '--ros-args',
              *(common if key != 'adapter' else common[2:]), *per[key]]
        for key, module in NODES
    }


def node_commands_from_args(args: argparse.Namespace) -> dict[str, list[str]]:
    """:func:`node_commands` for ``twsbr-launch``'s parsed arguments (``--plant mujoco``).

    ``args.plant == 'mujoco'`` selects this graph; the internal model stays the scenario's
    (``physical`` in the shipped scenarios).
    """
    plant = getattr(args, 'plant', None)
    return node_commands(
        args.scenario,
        mode=args.mode,
        duration=args.duration,
        rate=args.rate,
        law=args.law,
        model=plant if plant in INTERNAL_MODELS else None,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Print the command lines (``python -m twsbr_mujoco.graph --scenario NAME``)."""
    parser = argparse.ArgumentParser(prog='twsbr_mujoco.graph', description=__doc__.split('\n')[0])
    parser.add_argument('--scenario', default='paper_scenario_1')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    args = parser.parse_args(argv)
    for key, cmd in node_commands(args.scenario, mode=args.mode).items():
        print(f'{key}: {shlex.join(cmd)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
