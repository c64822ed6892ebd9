"""Topic names and joint-name conventions of the twsbr graph (all relative except /clock)."""

from __future__ import annotations

from collections.abc import Sequence

from twsbr_core.params import ConfigError

CLOCK = '/clock'
MEASURED_POSITIONS = 'measured_positions'
GROUND_TRUTH_STATE = 'ground_truth/state'
GROUND_TRUTH_SLOPE = 'ground_truth/slope'
#: The wheel torques [C_L, C_R] the plant integrated over [t_k, t_{k+1}], stamped t_k.
GROUND_TRUTH_EFFORT = 'ground_truth/effort'
ESTIMATED_STATE = 'estimated_state'
ESTIMATED_SLOPE = 'estimated_slope'
REFERENCE = 'reference'
WHEEL_EFFORT_COMMANDS = 'wheel_effort_commands'
CONTROL_EFFORT = 'control_effort'
SLIDING_VARIABLES = 'sliding_variables'
#: std_msgs/Empty from a recorder (the launcher's monitor) once it has seen all of sample 0.
RECORDER_READY = 'recorder_ready'

#: Generalized coordinates, in state order: x [m], psi (pitch) [rad], delta (yaw) [rad].
COORDINATES = ['x', 'psi', 'delta']
#: Name of the slope entry of the slope topics: alpha [rad].
SLOPE = ['alpha']
#: Default wheel joints, in the order of the wheel command array.
DEFAULT_WHEEL_JOINTS = ['left_wheel_joint', 'right_wheel_joint']


def wheel_order(wheel_joints: Sequence[str]) -> tuple[int, int]:
    """(index of the left wheel, index of the right wheel) in ``wheel_joints``.

    ``wheel_joints`` is the order of the command array (that of a ros2_control
    ``JointGroupEffortController``'s ``joints``); the left wheel is the one whose name
    contains ``left``, the right one ``right``.

    Raises:
        ConfigError: not exactly two distinct names, one with ``left`` and one with ``right``.
    """
    names = list(wheel_joints)
    lefts = [i for i, n in enumerate(names) if 'left' in n.lower()]
    rights = [i for i, n in enumerate(names) if 'right' in n.lower()]
    if len(names) != 2 or len(set(names)) != 2 or len(lefts) != 1 or rights != [1 - lefts[0]]:
        raise ConfigError(
            "wheel_joints must be two joint names, one containing 'left' and one 'right', "
            f'got {names!r}'
        )
    return lefts[0], rights[0]
