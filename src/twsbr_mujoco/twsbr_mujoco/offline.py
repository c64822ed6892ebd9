"""The lockstep loop of the MuJoCo graph without ROS: plant, adapter kinematics, observer,
reference and controller in one process, sample by sample in the graph's order.

It computes what ``mujoco_plant_node`` + ``adapter_node`` + the three nodes compute in
lockstep (same floats), so it is the graph's reference run, and a quick way to try a
scenario on the MuJoCo plant::

    python -m twsbr_mujoco.offline --scenario paper_scenario_1 --duration 25
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence

import numpy as np

from twsbr_core.loop import (
    COLUMNS,
    FALL_PITCH,
    build_controller,
    build_observer,
    build_reference,
    sample_row,
)
from twsbr_core.scenario import Scenario, load_scenario
from twsbr_core.timebase import period_ns, time_from_ns
from twsbr_offline.metrics import result_metrics
from twsbr_offline.simulation import SimulationResult
from twsbr_ros2_control.kinematics import Odometry, WheelGeometry

from .model import MujocoConfig, MujocoRobot


def simulate_mujoco(scenario: Scenario, config: MujocoConfig | None = None) -> SimulationResult:
    """Run ``scenario`` on the MuJoCo robot (disturbance and noise are not simulated)."""
    start = time.perf_counter()
    config = config or MujocoConfig(timestep=scenario.plant_step)
    robot = MujocoRobot(scenario.true_robot, config)
    slope = scenario.slope
    robot.reset(scenario.initial_state, slope(0.0))
    odometry = Odometry(
        WheelGeometry(scenario.robot.R, scenario.robot.D, *config.axis_signs),
        x_initial=scenario.initial_state[0], delta_initial=scenario.initial_state[2],
    )
    observer = build_observer(scenario)
    reference = build_reference(scenario)
    controller = build_controller(scenario)
    step_ns = period_ns(scenario.control_rate)
    n_samples = int(math.floor(scenario.duration / time_from_ns(step_ns) + 1e-9)) + 1
    rows = np.full((n_samples, len(COLUMNS)), np.nan)
    control = (0.0, 0.0)
    fell = False
    k = 0
    for k in range(n_samples):
        t = time_from_ns(k * step_ns)
        s = robot.sample()
        y = odometry.update(*s.joint_positions, s.orientation)
        estimate = observer.update(t, y, control)
        ref = reference.sample(t, estimate.alpha)
        command = controller.compute(estimate.state, estimate.alpha, ref)
        control = (command.c_psi, command.c_delta)
        rows[k] = sample_row(t, s.state, s.alpha, y, estimate, ref, command)
        if abs(s.state[1]) > FALL_PITCH or not math.isfinite(s.state[1]):
            fell = True
            break
        if k + 1 < n_samples:
            robot.time = t
            efforts = odometry.geometry.joint_efforts(command.c_left, command.c_right)
            robot.step(time_from_ns((k + 1) * step_ns) - t, efforts, slope)
    return SimulationResult(scenario, rows[: k + 1], fell, time.perf_counter() - start)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the metrics of a scenario run on the MuJoCo plant (no ROS)."""
    parser = argparse.ArgumentParser(prog='twsbr_mujoco.offline',
                                     description='Run a scenario on the MuJoCo plant, no ROS.')
    parser.add_argument('--scenario', default='paper_scenario_1',
                        help='shipped scenario name or YAML file (default: %(default)s)')
    parser.add_argument('--duration', type=float, help='run length [s] (default: scenario)')
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario).with_overrides(duration=args.duration)
    print(json.dumps(result_metrics(simulate_mujoco(scenario)), indent=2))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
