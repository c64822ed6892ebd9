"""The live view's QoS: the graph's data QoS by default, best effort with --best-effort."""

from __future__ import annotations

import foxglove
import rclpy
from rclpy.qos import HistoryPolicy, ReliabilityPolicy

from twsbr_core.params import RobotParameters
from twsbr_foxglove.bridge import FoxgloveBridge, build_parser
from twsbr_foxglove.foxglove_out import FoxgloveOutput
from twsbr_foxglove.scene import Geometry, LiveScene

INPUTS = {'/ground_truth/state', '/ground_truth/slope', '/estimated_state', '/estimated_slope',
          '/reference', '/control_effort'}


def test_best_effort_flag_makes_every_input_best_effort(ros_env: dict[str, str]) -> None:
    assert build_parser().parse_args(['--best-effort']).best_effort
    assert not build_parser().parse_args([]).best_effort
    rclpy.init(domain_id=int(ros_env['ROS_DOMAIN_ID']))
    try:
        for best_effort, reliability in ((False, ReliabilityPolicy.RELIABLE),
                                         (True, ReliabilityPolicy.BEST_EFFORT)):
            node = FoxgloveBridge(FoxgloveOutput(foxglove.Context()),
                                  LiveScene(Geometry.from_params(RobotParameters()), 0),
                                  best_effort)
            try:
                qos = {s.topic_name: s.qos_profile for s in node.subscriptions}
                assert set(qos) == INPUTS
                assert all(q.reliability == reliability for q in qos.values()), qos
                assert all(q.history == HistoryPolicy.KEEP_LAST for q in qos.values())
            finally:
                node.destroy_node()
    finally:
        rclpy.try_shutdown()
