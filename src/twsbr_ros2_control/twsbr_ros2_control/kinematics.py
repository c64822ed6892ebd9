"""ROS-free kinematics of the ros2_control adapter: encoders + IMU -> (x, psi, delta), torques.

Conventions (REP 103 body frame: x forward, y left, z up; SI units)
------------------------------------------------------------------
* ``psi`` is the body pitch from the gravity vertical, positive leaning forward: a positive
  rotation about the body's +y axis. An IMU's ``orientation`` (REP 145: the body attitude in
  a gravity-aligned, z-up frame) gives it as the pitch of the yaw-pitch-roll (ZYX)
  decomposition, ``psi = asin(2 (w y - x z))``; ``angular_velocity.y`` is its rate (exact
  without roll and yaw rate).
* A wheel encoder measures the wheel angle *relative to the body*, along its joint axis.
  ``sign`` (+1 / -1) is the direction of that axis along the body's +y, so ``sign * encoder``
  is the relative angle in the forward rolling direction (rolling forward = rotation about +y).
  The wheel's rolling angle (relative to the ground) is that plus the body pitch:
  ``phi = sign * encoder + psi``.
* ``x = R (phi_L + phi_R) / 2`` [m] (axle travel), ``delta = R (phi_R - phi_L) / D`` [rad]
  (counter-clockwise positive), each plus an offset chosen at the first sample (so that a
  robot switched on leaning, with its encoders at 0, starts at the configured x, delta).
* Torques: ``C_L = C_psi - C_delta``, ``C_R = C_psi + C_delta`` drive the wheels forward;
  the joint effort is along the joint axis, i.e. ``effort = sign * C``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass


def quaternion_to_pitch(x: float, y: float, z: float, w: float) -> float:
    """Pitch [rad] of a unit quaternion (geometry_msgs order x, y, z, w), ZYX convention.

    Positive is a rotation about +y (REP 103: nose down, i.e. the robot leaning forward).
    The quaternion need not be normalized.
    """
    norm2 = x * x + y * y + z * z + w * w
    if not (math.isfinite(norm2) and norm2 > 0.0):
        raise ValueError('quaternion must be finite and non-zero')
    s = 2.0 * (w * y - x * z) / norm2
    return math.asin(max(-1.0, min(1.0, s)))


def quaternion_to_rpy(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of a quaternion (x, y, z, w): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    norm2 = x * x + y * y + z * z + w * w
    if not (math.isfinite(norm2) and norm2 > 0.0):
        raise ValueError('quaternion must be finite and non-zero')
    roll = math.atan2(2.0 * (w * x + y * z), norm2 - 2.0 * (x * x + y * y))
    pitch = quaternion_to_pitch(x, y, z, w)
    yaw = math.atan2(2.0 * (w * z + x * y), norm2 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def pitch_quaternion(psi: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a pure pitch psi [rad] about +y (for tests and simulators)."""
    return 0.0, math.sin(0.5 * psi), 0.0, math.cos(0.5 * psi)


@dataclass(frozen=True)
class WheelGeometry:
    """Wheel radius R [m], track D [m] and the (left, right) encoder axis signs."""

    radius: float = 0.106
    track: float = 0.438
    left_sign: float = 1.0
    right_sign: float = 1.0

    def __post_init__(self) -> None:
        for name in ('radius', 'track'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be > 0, got {value!r}')
        for name in ('left_sign', 'right_sign'):
            if getattr(self, name) not in (1.0, -1.0):
                raise ValueError(f'{name} must be +1 or -1, got {getattr(self, name)!r}')

    def rolling_angles(
        self, left_encoder: float, right_encoder: float, psi: float
    ) -> tuple[float, float]:
        """(phi_L, phi_R) [rad]: each wheel's rotation relative to the ground, forward > 0."""
        return self.left_sign * left_encoder + psi, self.right_sign * right_encoder + psi

    def travel_and_yaw(self, phi_left: float, phi_right: float) -> tuple[float, float]:
        """(x [m], delta [rad]) of rolling angles, without offsets."""
        return (
            0.5 * self.radius * (phi_left + phi_right),
            self.radius * (phi_right - phi_left) / self.track,
        )

    def rates(
        self, left_rate: float, right_rate: float, psi_rate: float
    ) -> tuple[float, float]:
        """(x' [m/s], delta' [rad/s]) from encoder rates [rad/s] and the pitch rate [rad/s]."""
        return self.travel_and_yaw(*self.rolling_angles(left_rate, right_rate, psi_rate))

    def joint_efforts(self, c_left: float, c_right: float) -> tuple[float, float]:
        """(left, right) joint efforts [N m] along the joint axes for wheel torques C_L, C_R."""
        return self.left_sign * c_left, self.right_sign * c_right


class Odometry:
    """x, psi, delta from encoder angles and the IMU pitch, zeroed at the first sample.

    Args:
        geometry: wheel radius, track and axis signs.
        x_initial: x [m] reported at the first sample (with ``zero_at_start``).
        delta_initial: delta [rad] reported at the first sample (with ``zero_at_start``).
        zero_at_start: True: offsets make the first sample read (x_initial, delta_initial);
            False: x = R mean(phi) + x_initial, delta = R (phi_R - phi_L) / D + delta_initial.
        pitch_offset: added to the IMU pitch [rad] (mounting / COM calibration).
    """

    def __init__(
        self,
        geometry: WheelGeometry,
        *,
        x_initial: float = 0.0,
        delta_initial: float = 0.0,
        zero_at_start: bool = True,
        pitch_offset: float = 0.0,
    ) -> None:
        self.geometry = geometry
        self.x_initial = float(x_initial)
        self.delta_initial = float(delta_initial)
        self.zero_at_start = zero_at_start
        self.pitch_offset = float(pitch_offset)
        self._offsets: tuple[float, float] | None = None

    def reset(self) -> None:
        """Forget the offsets: the next sample is the new start."""
        self._offsets = None

    def pitch(self, orientation: Sequence[float]) -> float:
        """psi [rad] from an IMU orientation (x, y, z, w)."""
        return quaternion_to_pitch(*orientation) + self.pitch_offset

    def update(
        self,
        left_encoder: float,
        right_encoder: float,
        orientation: Sequence[float],
        pitch_lead: float = 0.0,
    ) -> tuple[float, float, float]:
        """(x [m], psi [rad], delta [rad]) from encoder angles [rad] and the IMU quaternion.

        ``pitch_lead`` [rad] is added to the IMU pitch: the pitch rate times the time from the
        IMU sample to the encoder sample, when the two are not simultaneous.
        """
        psi = self.pitch(orientation) + pitch_lead
        travel, yaw = self.geometry.travel_and_yaw(
            *self.geometry.rolling_angles(left_encoder, right_encoder, psi)
        )
        if self._offsets is None:
            if self.zero_at_start:
                self._offsets = (self.x_initial - travel, self.delta_initial - yaw)
            else:
                self._offsets = (self.x_initial, self.delta_initial)
        return travel + self._offsets[0], psi, yaw + self._offsets[1]


def joint_indices(names: Sequence[str], wanted: Sequence[str]) -> list[int] | None:
    """Index in ``names`` of each of ``wanted`` (None when one is missing)."""
    where: Mapping[str, int] = {n: i for i, n in enumerate(names)}
    try:
        return [where[w] for w in wanted]
    except KeyError:
        return None


def command_array(
    efforts: Mapping[str, float], order: Sequence[str]
) -> list[float]:
    """The effort controller's ``data`` in the order of its ``joints``.

    Raises:
        KeyError: a joint of ``order`` has no effort.
    """
    return [float(efforts[name]) for name in order]
