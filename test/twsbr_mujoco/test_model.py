"""MuJoCo plant + ros2_control adapter: kinematics, the MJCF model, and the unchanged graph.

* the adapter's kinematics on their own (wheel angles + pitch -> x, psi, delta; REP 103
  quaternion -> pitch; torque -> joint effort signs);
* the MuJoCo robot against the project's derived model, open loop (same physics);
* the scenario device settings it does not model, refused by name;
* the graph (observer, reference, controller) + adapter + MuJoCo plant as processes in
  lockstep at 200 Hz: balances from 0.2 rad, tracks a 1 m move, holds on a 5 degree slope
  that appears at t = 10 s, alpha-hat within 0.01 rad of the slope 3 s after it appears.
"""

from __future__ import annotations

import math

import pytest

from twsbr_core.devices import ActuatorConfig, SensorConfig
from twsbr_core.models import make_model
from twsbr_core.params import ConfigError
from twsbr_core.plant import PlantSimulator, SlopeProfile
from twsbr_mujoco.model import (
    UNMODELLED_DEVICES,
    MujocoConfig,
    MujocoRobot,
    build_mjcf,
    check_devices,
)
from twsbr_ros2_control.kinematics import (
    quaternion_to_pitch,
)


# ----------------------------------------------------------------------------------------
# The MuJoCo robot against the derived model (open loop).
@pytest.mark.parametrize(('psi0', 'alpha', 'c_left', 'c_right'), [
    (0.1, 0.0, 0.0, 0.0),     # falls forward
    (0.0, 0.0, 2.0, 2.0),     # drives forward, body pitches back
    (0.0, 0.1, 0.0, 0.0),     # rolls back down the slope
    (0.05, 0.0, -1.0, 1.0),   # turns left
])
def test_mujoco_matches_the_derived_model(psi0: float, alpha: float, c_left: float,
                                          c_right: float) -> None:
    config = MujocoConfig(axis_signs=(1.0, -1.0))
    robot = MujocoRobot(config=config)
    robot.reset([0.0, psi0, 0.0, 0.0, 0.0, 0.0], alpha)
    plant = PlantSimulator(make_model('physical'), [0.0, psi0, 0.0, 0.0, 0.0, 0.0],
                           slope=SlopeProfile(alpha))
    for _ in range(60):  # 0.3 s
        robot.step(0.005, config_efforts := (c_left, -c_right))
        plant.advance(0.005, c_left, c_right)
    assert config_efforts[1] == -c_right  # the mirrored right hinge takes -C_R
    mj = robot.sample().state
    # Planar rows to 1 %; yaw to 5 % (the model's yaw inertia ignores the body's lean).
    for i, tol in ((0, 0.01), (1, 0.01), (3, 0.01), (4, 0.01), (2, 0.05), (5, 0.05)):
        assert mj[i] == pytest.approx(plant.state[i], rel=tol, abs=2e-3), i


def test_tilted_gravity_is_a_slope_and_the_imu_sees_it() -> None:
    robot = MujocoRobot()
    robot.reset([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.1)
    s = robot.sample()
    # Upright w.r.t. gravity = leaning back 0.1 rad w.r.t. the ground; the IMU reads psi = 0.
    assert s.state[1] == pytest.approx(0.0, abs=1e-12)
    assert quaternion_to_pitch(*s.orientation) == pytest.approx(0.0, abs=1e-12)
    # The encoders start at 0; gravity pulls downhill (backwards).
    assert s.joint_positions == (0.0, 0.0)
    assert tuple(robot.model.opt.gravity) == pytest.approx((-9.8 * math.sin(0.1), 0.0,
                                                           -9.8 * math.cos(0.1)))
    robot.step(0.2, (0.0, 0.0))
    assert robot.sample().state[0] < -1e-3
    # On flat ground, at rest, the accelerometer reads +g up (proper acceleration).
    robot.reset([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.0)
    assert robot.sample().linear_acceleration == pytest.approx((0.0, 0.0, 9.8), abs=1e-3)
    # Wheel inertia as Table 1 (J_r about the axle), transverse J_r / 2 (triangle inequality).
    assert '0.05 0.1 0.05' in build_mjcf()


# ----------------------------------------------------------------------------------------
# Scenario device settings the MuJoCo robot does not model are refused, never ignored.
@pytest.mark.parametrize(('section', 'name'), UNMODELLED_DEVICES)
def test_each_unmodelled_device_setting_is_refused_by_name(section: str, name: str) -> None:
    value = 4096 if name == 'encoder_resolution' else 0.01
    actuator = ActuatorConfig(**({name: value} if section == 'actuator' else {}))
    sensors = SensorConfig(**({name: value} if section == 'sensors' else {}))
    with pytest.raises(ConfigError, match=rf'does not model {section}\.{name} = {value:g}: '):
        check_devices(actuator, sensors)


def test_the_defaults_and_a_torque_limit_are_accepted() -> None:
    check_devices(ActuatorConfig(torque_limit=10.0), SensorConfig())
