"""Composition in-process: :func:`twsbr_bringup.container.compose` and ``--composed``."""

from __future__ import annotations

import pytest
from rclpy.context import Context

from twsbr_bringup.container import GRAPH, compose
from twsbr_bringup.launch import main as launch_main
from twsbr_core.params import ConfigError

pytestmark = pytest.mark.ros


def test_compose_builds_the_nodes_in_one_context_with_their_values(context: Context) -> None:
    nodes = compose(context, ['controller', 'sim'], {'mode': 'lockstep', 'rate': 100.0})
    try:
        assert [n.get_name() for n in nodes] == ['twsbr_sim', 'twsbr_controller']
        assert all(n.context is context for n in nodes)
        assert nodes[0].get_parameter('rate').value == 100.0
        assert all(n.get_parameter('use_sim_time').value for n in nodes)
    finally:
        for node in nodes:
            node.destroy_node()


def test_compose_refuses_a_value_no_composed_node_declares(context: Context) -> None:
    with pytest.raises(ConfigError, match="'duration' is not a parameter"):
        compose(context, ['observer', 'reference'], {'duration': 1.0})
    with pytest.raises(ConfigError, match='unknown node'):
        compose(context, [*GRAPH, 'planner'], {})


def test_composed_launch_refuses_the_mujoco_plant(capsys: pytest.CaptureFixture[str],
                                                  tmp_path) -> None:  # noqa: ANN001
    assert launch_main(['--composed', '--plant', 'mujoco', '--out', str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == (
        'twsbr-launch: error: --composed composes the model simulator: not with --plant mujoco')
