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
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from twsbr_common.params import process_commands
from twsbr_core.params import ConfigError
from twsbr_core.scenario import load_scenario
from twsbr_core.tunables import tunable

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
        duration: ``duration`` [s] (None = scenario).
        rate: ``rate`` [Hz] (None = scenario).
        law: ``control.law`` (None = scenario).
        model: ``control.model`` of observer / reference / controller, ``physical`` |
            ``paper`` (None = scenario).
        wait_for_monitor: the plant waits for a recorder (``recorder_ready``) before stepping.
        wheel_axis_signs: (left, right) hinge axis signs, given to plant and adapter alike.
        pairing: adapter joint_states/imu pairing (``exact``: the plant stamps both alike;
            ``latest`` behaves as with a real robot's unsynchronized broadcasters).
        python: interpreter of the node processes.

    Raises:
        twsbr_core.params.ConfigError: bad scenario or value.
    """
    values: dict[str, Any] = {'scenario': scenario, 'mode': mode}
    for name, value in (('duration', duration), ('rate', rate), ('control.law', law),
                        ('control.model', model)):
        if value is not None:
            values[name] = value
    values.update(wait_for_monitor=wait_for_monitor, wheel_axis_signs=tuple(wheel_axis_signs),
                  pairing=pairing)
    return graph_commands(values, python)


def graph_commands(values: Mapping[str, Any], python: str = sys.executable
                   ) -> dict[str, list[str]]:
    """The processes for tunable ``values`` (each to the processes that declare it).

    The adapter gets the scenario's wheel radius ``robot.R``, track ``robot.D`` and initial
    x / delta; the plant exits at the end of the run.

    Raises:
        twsbr_core.params.ConfigError: bad scenario or value, or a value no process takes.
    """
    values = dict(values)
    values['scenario'] = str(values.get('scenario') or tunable('scenario').default)
    if Path(values['scenario']).suffix in ('.yaml', '.yml') or Path(values['scenario']).exists():
        values['scenario'] = str(Path(values['scenario']).resolve())
    if values.get('control.model') not in (None, *INTERNAL_MODELS):
        raise ConfigError(f"control.model must be one of {INTERNAL_MODELS}, got "
                          f"{values['control.model']!r}")
    sc = load_scenario(values['scenario'],
                       {n: v for n, v in values.items() if tunable(n).in_scenario})
    values.setdefault('exit_at_end', True)
    values.setdefault('pairing', 'exact')  # the plant stamps joint_states and imu alike
    values.update({
        'robot.R': sc.robot.R, 'robot.D': sc.robot.D,
        'x_initial': float(sc.initial_state[0]), 'delta_initial': float(sc.initial_state[2]),
    })
    return process_commands(NODES, values, python)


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
