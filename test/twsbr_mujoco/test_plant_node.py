"""The MuJoCo plant node in process: held until the loop answers sample 0 (real time)."""

from __future__ import annotations

import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter

from twsbr_mujoco.plant_node import MujocoPlantNode
from twsbr_testing.nodes import FakeLoop, Harness, held_until_the_loop_answers

pytestmark = pytest.mark.ros


def test_realtime_plant_is_held_until_control_effort_for_sample_0_then_a_command(
    context: Context,
) -> None:
    node = MujocoPlantNode(context=context, parameter_overrides=[
        Parameter("mode", value="realtime"), Parameter("exit_at_end", value=False),
        Parameter("initial_state", value=[0.0, 0.05, 0.0, 0.0, 0.0, 0.0]),
        Parameter("wheel_axis_signs", value=[1.0, -1.0]),
    ])
    # The adapter's endpoints too; joint efforts (left, right): the right hinge is mirrored.
    loop = FakeLoop(context, command=(2.0, -3.0), adapter=True)
    h = Harness(context, node)
    h.executor.add_node(loop)
    try:
        applied = held_until_the_loop_answers(h, loop, 0.05)
        assert list(applied[0].effort) == [2.0, 3.0]  # (C_L, C_R) of the joint efforts
    finally:
        loop.destroy_node()
        h.close()


def test_plant_rejects_unknown_mode(context: Context) -> None:
    with pytest.raises(ValueError, match="mode"):
        MujocoPlantNode(context=context, parameter_overrides=[Parameter("mode", value="fast")])
