"""In-process node tests: parameter validation and message handling of the four nodes."""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter

from twsbr_core.params import ConfigError
from twsbr_observer.observer_node import ObserverNode
from twsbr_reference.reference_node import ReferenceNode

pytestmark = pytest.mark.ros


def test_bad_scenario_file(context: Context, tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: bad\nduration: -1\n')
    with pytest.raises(ConfigError):
        ReferenceNode(context=context, parameter_overrides=[Parameter('scenario', value=str(bad))])


def test_overrides_reach_the_core(context: Context) -> None:
    node = ObserverNode(context=context, parameter_overrides=[
        Parameter('theta', value=12.5), Parameter('model', value='paper')])
    try:
        assert node.observer.config.theta == 12.5
        assert node.scenario.control_model == 'paper'
    finally:
        node.destroy_node()
