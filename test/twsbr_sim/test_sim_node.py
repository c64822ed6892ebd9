"""In-process safety behaviour of the nodes: counted rejections, latched fault + reset,
bounded estimates, command clamp and hold timeout, diagnostics.

In-process node tests: parameter validation and message handling of the four nodes.
"""

from __future__ import annotations

import math

import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from twsbr_common import topics
from twsbr_core.scenario import load_scenario
from twsbr_sim.sim_node import SimNode
from twsbr_testing.nodes import FakeLoop, Harness, held_until_the_loop_answers

pytestmark = pytest.mark.ros


def test_sim_clamps_over_limit_commands_rejects_garbage_and_zeroes_after_hold_timeout(
    context: Context,
) -> None:
    node = SimNode(
        context=context,
        parameter_overrides=[
            Parameter("mode", value="realtime"),
            Parameter("wait_for_graph", value=False),
            Parameter("exit_at_end", value=False),
            Parameter("actuator.torque_limit", value=20.0),
            Parameter("hold_timeout", value=0.3),
        ],
    )
    h = Harness(context, node)
    try:
        cmd = h.pub(Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS)
        assert h.spin_until(lambda: cmd.get_subscription_count() >= 1 and node.k > 0)
        cmd.publish(Float64MultiArray(data=[35.0, -3.0]))
        assert h.spin_until(lambda: node.held != (0.0, 0.0))
        assert node.held == (20.0, -3.0) and node._limited.count == 1
        for bad in ([math.nan, 0.0], [1.0, 2.0, 3.0], [1e9, 0.0]):
            cmd.publish(Float64MultiArray(data=bad))
        assert h.spin_until(lambda: node._command_check.rejected_total >= 3)
        assert dict(node._command_check.rejected) == {
            "non_finite": 1, "length": 1, "magnitude": 1
        }  # fmt: skip
        assert node.held == (20.0, -3.0)
        assert h.spin_until(lambda: node.held == (0.0, 0.0), timeout=2.0)  # hold timeout
        assert node.hold_timeouts == 1 and node.max_applied == 20.0
    finally:
        h.close()


def test_sim_rejects_unknown_mode(context: Context) -> None:
    with pytest.raises(ValueError, match='mode'):
        SimNode(context=context, parameter_overrides=[Parameter('mode', value='fast')])


def test_realtime_sim_holds_the_plant_until_the_loop_answers_sample_0(context: Context) -> None:
    """Real time: sample 0 goes out again and again with the plant held (not integrated, no
    torque) until control_effort stamped t_0 comes back and then a wheel command; the first
    step is integrated under that command."""
    node = SimNode(context=context, parameter_overrides=[
        Parameter("mode", value="realtime"), Parameter("exit_at_end", value=False),
    ])
    loop = FakeLoop(context, command=(4.0, -1.0))
    h = Harness(context, node)
    h.executor.add_node(loop)
    try:
        psi0 = load_scenario("paper_scenario_1").initial_state[1]
        applied = held_until_the_loop_answers(h, loop, psi0)
        assert list(applied[0].effort) == [4.0, -1.0]  # the command for sample 0, from t_0
        assert list(applied[0].name) == ["left_wheel_joint", "right_wheel_joint"]
    finally:
        loop.destroy_node()
        h.close()
