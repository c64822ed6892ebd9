"""The twsbr topic contract (README "Topic contract"): which type each topic carries.

The tools never take a contract topic's type from the graph: a publisher of another type on
``measured_positions`` (say ``std_msgs/msg/String``) is an impostor, and recording or echoing
it as if it were the topic would silently replace the robot's data. Names are relative (they
resolve in the tool's namespace) except ``/clock`` and ``/diagnostics``.
"""

from __future__ import annotations

from collections.abc import Callable

from twsbr_common import topics

JOINT_STATE = 'sensor_msgs/msg/JointState'

#: topic -> message type, in the order of the README's table (+ ``/diagnostics``).
TOPIC_TYPES: dict[str, str] = {
    topics.MEASURED_POSITIONS: JOINT_STATE,
    topics.GROUND_TRUTH_STATE: JOINT_STATE,
    topics.GROUND_TRUTH_SLOPE: JOINT_STATE,
    topics.ESTIMATED_STATE: JOINT_STATE,
    topics.ESTIMATED_SLOPE: JOINT_STATE,
    topics.REFERENCE: 'trajectory_msgs/msg/JointTrajectory',
    topics.WHEEL_EFFORT_COMMANDS: 'std_msgs/msg/Float64MultiArray',
    topics.CONTROL_EFFORT: JOINT_STATE,
    topics.SLIDING_VARIABLES: JOINT_STATE,
    topics.CLOCK: 'rosgraph_msgs/msg/Clock',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}

#: Topics with exactly one message per sample, ``header.stamp`` = the sample time t_k (in
#: lockstep; ``/clock`` carries t_k in ``clock``, the first field too).
STAMPED_SAMPLE_TOPICS: tuple[str, ...] = (
    topics.GROUND_TRUTH_STATE, topics.GROUND_TRUTH_SLOPE, topics.MEASURED_POSITIONS,
    topics.ESTIMATED_STATE, topics.ESTIMATED_SLOPE, topics.REFERENCE, topics.CONTROL_EFFORT,
    topics.SLIDING_VARIABLES, topics.CLOCK,
)


def resolved(resolve: Callable[[str], str]) -> dict[str, str]:
    """The contract with each name resolved (``node.resolve_topic_name``): full name -> type."""
    return {resolve(name): type_name for name, type_name in TOPIC_TYPES.items()}
