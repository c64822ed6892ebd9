"""The MuJoCo plant node in process: held until the loop answers sample 0 (real time)."""

from __future__ import annotations

import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from twsbr_common import topics
from twsbr_common.runtime import stamp_ns
from twsbr_mujoco.plant_node import MujocoPlantNode
from twsbr_testing.nodes import FakeLoop, Harness

pytestmark = pytest.mark.ros


def test_realtime_plant_is_held_until_control_effort_for_sample_0_then_a_command(
    context: Context,
) -> None:
    node = MujocoPlantNode(context=context, parameter_overrides=[
        Parameter("mode", value="realtime"), Parameter("exit_at_end", value=False),
        Parameter("initial_lean", value=0.05), Parameter("wheel_axis_signs", value=[1.0, -1.0]),
    ])
    # The adapter's endpoints too; joint efforts (left, right): the right hinge is mirrored.
    loop = FakeLoop(context, command=(2.0, -3.0), adapter=True)
    h = Harness(context, node)
    h.executor.add_node(loop)
    try:
        truth = h.sub(JointState, topics.GROUND_TRUTH_STATE)
        applied = h.sub(JointState, topics.GROUND_TRUTH_EFFORT)
        assert h.spin_until(lambda: len(loop.measurements) >= 3)  # barrier passed, priming
        loop.answering, loop.answer_effort = True, False  # commands, but no control_effort
        h.spin_until(lambda: False, timeout=0.6)
        assert node.k == 0 and not applied and set(loop.measurements) == {0}
        assert {stamp_ns(m.header.stamp) for m in truth} == {0}
        assert all(m.position[1] == pytest.approx(0.05, abs=1e-12) for m in truth)  # held
        loop.answer_effort = True
        assert h.spin_until(lambda: len(applied) >= 3)
        assert stamp_ns(applied[0].header.stamp) == 0
        assert list(applied[0].effort) == [2.0, 3.0]  # (C_L, C_R) of the joint efforts
        assert node.logic.phase.value == "running"
    finally:
        loop.destroy_node()
        h.close()


def test_plant_rejects_unknown_mode(context: Context) -> None:
    with pytest.raises(ValueError, match="mode"):
        MujocoPlantNode(context=context, parameter_overrides=[Parameter("mode", value="fast")])
