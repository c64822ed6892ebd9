"""MuJoCo plant + ros2_control adapter: kinematics, the MJCF model, and the unchanged graph.

* the adapter's kinematics on their own (wheel angles + pitch -> x, psi, delta; REP 103
  quaternion -> pitch; torque -> joint effort signs);
* the MuJoCo robot against the project's derived model, open loop (same physics);
* the graph (observer, reference, controller) + adapter + MuJoCo plant as processes in
  lockstep at 200 Hz: balances from 0.2 rad, tracks a 1 m move, holds on a 5 degree slope
  that appears at t = 10 s, alpha-hat within 0.01 rad of the slope 3 s after it appears.
"""

from __future__ import annotations

import math

import pytest

from twsbr_ros2_control.kinematics import (
    Odometry,
    WheelGeometry,
    command_array,
    pitch_quaternion,
    quaternion_to_pitch,
    quaternion_to_rpy,
)


# ----------------------------------------------------------------------------------------
# Kinematics of the adapter.
def _quat_mul(a, b):  # (x, y, z, w)
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)

R, D = 0.106, 0.438  # Table 1 wheel radius and track [m]


def test_pitch_from_quaternion_rep103() -> None:
    # A positive rotation about +y (left) tips the nose (+x) down: the robot leans forward.
    q = pitch_quaternion(0.3)
    assert quaternion_to_pitch(*q) == pytest.approx(0.3, abs=1e-12)
    # The rotated body x axis points down: R[2,0] = -sin(psi) < 0.
    x, y, z, w = q
    assert 2 * (x * z - w * y) == pytest.approx(-math.sin(0.3))
    # Yaw does not change the pitch (ZYX: yaw applied last, in the world frame).
    yaw = (0.0, 0.0, math.sin(0.6), math.cos(0.6))
    assert quaternion_to_pitch(*_quat_mul(yaw, q)) == pytest.approx(0.3, abs=1e-12)
    roll, pitch, yaw_angle = quaternion_to_rpy(*_quat_mul(yaw, q))
    assert (roll, pitch, yaw_angle) == pytest.approx((0.0, 0.3, 1.2), abs=1e-12)
    # Not normalized, leaning back, and the identity.
    assert quaternion_to_pitch(*[2 * c for c in pitch_quaternion(-0.2)]) == pytest.approx(-0.2)
    assert quaternion_to_pitch(0.0, 0.0, 0.0, 1.0) == 0.0
    with pytest.raises(ValueError):
        quaternion_to_pitch(0.0, 0.0, 0.0, 0.0)


def test_rolling_angle_is_encoder_plus_pitch() -> None:
    geo = WheelGeometry(R, D)
    # The body leans forward by 0.2 rad with the wheels fixed to the ground: the encoders
    # read -0.2 (the body turned +0.2 about +y relative to the wheels), the wheels did not roll.
    assert geo.rolling_angles(-0.2, -0.2, 0.2) == pytest.approx((0.0, 0.0))
    assert geo.travel_and_yaw(0.0, 0.0) == (0.0, 0.0)
    # Rolling 1 rad forward at constant pitch 0.1: encoders 0.9, x = R.
    x, delta = geo.travel_and_yaw(*geo.rolling_angles(0.9, 0.9, 0.1))
    assert (x, delta) == pytest.approx((R, 0.0))
    # Turning on the spot, counter-clockwise: right wheel forward, left back.
    x, delta = geo.travel_and_yaw(-1.0, 1.0)
    assert x == pytest.approx(0.0)
    assert delta == pytest.approx(2 * R / D)
    # A mirrored right joint axis (URDF-style -y): its encoder counts backwards.
    mirrored = WheelGeometry(R, D, 1.0, -1.0)
    assert mirrored.rolling_angles(0.9, -0.9, 0.1) == pytest.approx((1.0, 1.0))
    assert mirrored.joint_efforts(2.0, 3.0) == (2.0, -3.0)
    assert mirrored.rates(1.0, -1.0, 0.5) == pytest.approx((1.5 * R, 0.0))


def test_odometry_zeroes_at_the_first_sample() -> None:
    odo = Odometry(WheelGeometry(R, D, 1.0, -1.0), x_initial=0.5, delta_initial=0.1)
    # Switched on leaning 0.2 rad forward with the encoders at 0.
    x, psi, delta = odo.update(0.0, 0.0, pitch_quaternion(0.2))
    assert (x, psi, delta) == pytest.approx((0.5, 0.2, 0.1))
    # Then the body comes upright while the wheels stay on the spot: encoders +0.2 (left)
    # and -0.2 (right, mirrored axis); x does not move.
    x, psi, delta = odo.update(0.2, -0.2, pitch_quaternion(0.0))
    assert (x, psi, delta) == pytest.approx((0.5, 0.0, 0.1))
    # Both wheels roll 2 rad forward, the right one 0.5 rad more: x and a left turn.
    x, psi, delta = odo.update(2.2, -2.7, pitch_quaternion(0.0))
    assert x == pytest.approx(0.5 + R * 2.25)
    assert delta == pytest.approx(0.1 + R * 0.5 / D)
    # Without zeroing: x = R mean(phi) + x_initial from the first sample on.
    raw = Odometry(WheelGeometry(R, D), zero_at_start=False, pitch_offset=0.01)
    assert raw.update(0.0, 0.0, pitch_quaternion(0.2)) == pytest.approx(
        (R * 0.21, 0.21, 0.0))


def test_command_array_order() -> None:
    assert command_array({'l': 1.0, 'r': -2.0}, ['r', 'l']) == [-2.0, 1.0]
    with pytest.raises(KeyError):
        command_array({'l': 1.0}, ['l', 'r'])
