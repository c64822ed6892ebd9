"""The lockstep loop of the MuJoCo graph without ROS: plant, adapter kinematics, observer,
reference and controller in one process, sample by sample in the graph's order.

It is :class:`twsbr_core.loop.ClosedLoop` on :class:`MujocoPlant` (the robot seen through the
adapter's odometry), so it computes what ``mujoco_plant_node`` + ``adapter_node`` + the three
nodes compute in lockstep (same floats): the graph's reference run, and a quick way to try a
scenario on the MuJoCo plant::

    python -m twsbr_mujoco.offline --scenario paper_scenario_1 --duration 25
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence

from twsbr_core.loop import ClosedLoop
from twsbr_core.params import ConfigError
from twsbr_core.plant import SlopeProfile
from twsbr_core.scenario import Scenario, load_scenario
from twsbr_offline.metrics import result_metrics
from twsbr_offline.simulation import SimulationResult
from twsbr_ros2_control.kinematics import Odometry, WheelGeometry

from .model import MujocoConfig, MujocoRobot, Sample, check_devices


class MujocoPlant:
    """The MuJoCo robot as a :class:`twsbr_core.loop.Plant`: measured by the adapter's
    odometry (encoders + IMU), driven by wheel torques through the joints' axis signs.

    Args:
        robot: the MuJoCo robot, already reset to its initial state.
        odometry: the adapter's kinematics (its geometry maps wheel torques to joint efforts).
        slope: alpha(t), followed at the MuJoCo step.
    """

    def __init__(self, robot: MujocoRobot, odometry: Odometry, slope: SlopeProfile) -> None:
        self.robot = robot
        self.odometry = odometry
        self.slope = slope
        self._sample: Sample = robot.sample()

    @property
    def time(self) -> float:
        return self.robot.time

    @time.setter
    def time(self, value: float) -> None:
        self.robot.time = value  # exact sample times, no drift from summing MuJoCo steps

    @property
    def state(self) -> tuple[float, ...]:
        return self._sample.state

    @property
    def alpha(self) -> float:
        return self._sample.alpha

    def measure(self, period: float) -> tuple[float, float, float]:
        """(x, psi, delta) as the adapter computes them from the joint angles and the IMU."""
        del period  # no noise model here
        return self.odometry.update(*self._sample.joint_positions, self._sample.orientation)

    def advance(self, duration: float, c_left: float, c_right: float) -> None:
        efforts = self.odometry.geometry.joint_efforts(c_left, c_right)
        self.robot.step(duration, efforts, self.slope)
        self._sample = self.robot.sample()


def simulate_mujoco(scenario: Scenario, config: MujocoConfig | None = None) -> SimulationResult:
    """Run ``scenario`` on the MuJoCo robot (disturbance and noise are not simulated; device
    settings it does not model are refused: :func:`~twsbr_mujoco.model.check_devices`).

    Without ``config``: the scenario's plant step, and its ``actuator.torque_limit`` (unset,
    the scenario resolves it to ``control.torque_limit``) as the actuators' clamp (as
    ``mujoco_plant_node``).
    """
    start = time.perf_counter()
    check_devices(scenario.actuator, scenario.sensors)
    config = config or MujocoConfig(timestep=scenario.plant_step,
                                    effort_limit=scenario.actuator.torque_limit)
    robot = MujocoRobot(scenario.true_robot, config)
    robot.reset(scenario.initial_state, scenario.slope(0.0))
    odometry = Odometry(
        WheelGeometry(scenario.robot.R, scenario.robot.D, *config.axis_signs),
        x_initial=scenario.initial_state[0], delta_initial=scenario.initial_state[2],
    )
    loop = ClosedLoop.from_scenario(scenario, MujocoPlant(robot, odometry, scenario.slope))
    rows = loop.run()
    return SimulationResult(scenario, rows, loop.fell, time.perf_counter() - start)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the metrics of a scenario run on the MuJoCo plant (no ROS)."""
    parser = argparse.ArgumentParser(prog='twsbr_mujoco.offline',
                                     description='Run a scenario on the MuJoCo plant, no ROS.')
    parser.add_argument('--scenario', default='paper_scenario_1',
                        help='shipped scenario name or YAML file (default: %(default)s)')
    parser.add_argument('--duration', type=float, help='run length [s] (default: scenario)')
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario).with_overrides(duration=args.duration)
        result = simulate_mujoco(scenario)
    except ConfigError as exc:  # a bad scenario, or one the MuJoCo plant cannot run
        parser.exit(2, f'{parser.prog}: error: {" ".join(str(exc).split())}\n')
    print(json.dumps(result_metrics(result), indent=2))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
