"""The MuJoCo plant node in process: held until the loop answers sample 0 (real time); a bad
mode and a scenario setting it does not model are refused."""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter

from twsbr_core.params import ConfigError
from twsbr_mujoco.plant_node import MujocoPlantNode
from twsbr_testing.nodes import FakeLoop, Harness, held_until_the_loop_answers
from twsbr_testing.paths import ROOT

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


def test_plant_refuses_a_scenario_with_a_motor_delay(context: Context, tmp_path: Path) -> None:
    """A delay the MuJoCo motors would not apply: refused by name (run_node: exit status 2)."""
    shipped = ROOT / "src/twsbr_core/twsbr_core/scenarios/paper_scenario_1.yaml"
    path = tmp_path / "delayed.yaml"
    path.write_text(shipped.read_text() + "actuator: {delay: 0.005}\n")
    with pytest.raises(ConfigError, match=r"does not model actuator\.delay = 0\.005"):
        MujocoPlantNode(context=context, parameter_overrides=[
            Parameter("scenario", value=str(path))])
