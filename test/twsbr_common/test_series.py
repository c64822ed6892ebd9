"""twsbr_common.series: the time series rows from the graph's topics."""

from __future__ import annotations

import math

from sensor_msgs.msg import JointState

from twsbr_common import topics
from twsbr_common.series import SeriesBuilder
from twsbr_core.timebase import NS_PER_S


def test_rows_follow_ground_truth_else_measurements() -> None:
    def state(ns: int, position: list[float]) -> JointState:
        msg = JointState(position=position, velocity=[0.5] * len(position))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, NS_PER_S)
        return msg

    robot = SeriesBuilder()  # a real robot's bag: no ground truth
    for k in range(3):
        robot.add(topics.MEASURED_POSITIONS, state(k * 5_000_000, [k, 0.1, 0.2]))
    robot.add(topics.ESTIMATED_STATE, state(5_000_000, [9.0, 9.1, 9.2]))
    series = robot.series()
    assert list(series['t']) == [0.0, 0.005, 0.01]
    assert list(series['y_x']) == [0.0, 1.0, 2.0]
    assert math.isnan(series['x_hat'][0]) and series['x_hat'][1] == 9.0

    sim = SeriesBuilder()
    sim.add(topics.GROUND_TRUTH_STATE, state(5_000_000, [1.0, 2.0]))  # short: padded with NaN
    sim.add(topics.MEASURED_POSITIONS, state(0, [0.0, 0.0, 0.0]))  # no ground truth: no row
    series = sim.series()
    assert list(series['t']) == [0.005] and series['x'][0] == 1.0
    assert math.isnan(series['delta'][0])
