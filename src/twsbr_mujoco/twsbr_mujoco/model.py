"""The robot as a MuJoCo model (MJCF), and a ROS-free wrapper that steps it and reads it.

Geometry and frames (REP 103)
-----------------------------
The MuJoCo world frame is the *terrain* frame: the plane z = 0 is the ground, x is the
robot's forward direction at delta = 0. The body ``chassis`` (free joint) has its origin on
the wheel axle, midway between the wheels; its frame is x forward, y left (along the axle),
z up. Its mass M_p sits L above the axle with ``diaginertia = (J_roll, J_p, J_delta - 2 J_w)``
(J_p about the pitch axis y at the COM, the yaw inertia about z; ``J_w`` is the wheels'
transverse inertia, taken off the body so that the total yaw inertia is the model's). Two
child bodies ``left_wheel`` / ``right_wheel`` at y = +-D/2 carry a hinge about +-y (the
axis signs are parameters, as a URDF would have them), a cylinder of radius R (visual),
mass M_r and inertia J_r about the axle. The ground contact of each wheel is an ellipsoid
with the cylinder's radius (a tyre: one contact point under the axle). A cylinder's contact
with a plane is two points at the rim edges; with the friction needed here they forbid the
slight scrub of turning, and yaw locked up (10x slower than the model). The contact is stiff
(``contact_timeconst``) with elliptic friction cones and MuJoCo's no-slip pass. One
``motor`` actuator per hinge applies the joint torque between chassis and wheel, so its
reaction pitches the body: a positive torque about +y drives the wheel forward and pitches
the body back.

Unlike the project's model, the wheels can leave the ground: the normal force is
(M_p + 2 M_r) g + M_p d^2(L cos psi)/dt^2, and a violent recovery (large psi'^2, psi'')
makes it negative. From psi(0) = 0.2 rad the wheels lift 0.1 mm for about 20 ms; in
paper_scenario_1 (psi(0) = 0.5 rad, 100 N m) the model's trajectory needs the ground to pull
the wheels down with up to 1.2 kN for 0.13 s, and the MuJoCo robot hops and falls.

The slope as tilted gravity
---------------------------
A plane inclined by alpha under vertical gravity and a flat plane under gravity tilted by
alpha are the same mechanical problem seen from two frames (the terrain frame is the inertial
frame rotated by -alpha about y; all forces except gravity are frame-independent). So the
ground stays flat and the slope is ``model.opt.gravity = g (-sin alpha, 0, -cos alpha)`` in
the terrain frame: positive alpha pulls backwards, i.e. driving forward (+x, at delta = 0)
goes uphill, the project's convention. This lets alpha change during a run without moving
the ground under the wheels. What a *real* IMU measures is relative to gravity, so
:meth:`MujocoRobot.imu_quaternion` reports the body attitude in the gravity-aligned frame
G = R_y(-alpha) applied to the terrain frame, and the accelerometer sees the tilted gravity.

Table 1 quirk: J_r = 0.1 kg m^2 for a 0.42 kg wheel of radius 0.106 m is physically
impossible (a solid disc has M_r R^2 / 2 = 0.0024 kg m^2, a thin rim at most M_r R^2 =
0.0047): it is a ring of radius 0.49 m. MuJoCo accepts it because the inertia is given
explicitly and only checks the triangle inequality, which forces the transverse wheel inertia
to at least J_r / 2 each (used here, axisymmetric). The 2 J_r / R^2 = 17.8 kg of equivalent
translational mass is in the project's model too, so controller and plant agree on it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields

import mujoco
import numpy as np

from twsbr_core.devices import ActuatorConfig, SensorConfig
from twsbr_core.params import TABLE_1, ConfigError, RobotParameters

#: The scenario's device settings the MuJoCo robot models, (section, field): the per-wheel
#: torque clamp (:attr:`MujocoConfig.effort_limit`).
MODELLED_DEVICES = (('actuator', 'torque_limit'),)
#: Every other device setting, (section, field): its motors apply each command at once,
#: exactly, at any speed; its joint angles and IMU are exact and sampled on time. Each must
#: keep its default 0 (:func:`check_devices`). Read off the dataclasses, so a device model
#: added to them is refused here until the MuJoCo robot models it.
UNMODELLED_DEVICES = tuple(
    (section, f.name)
    for section, config in (('actuator', ActuatorConfig), ('sensors', SensorConfig))
    for f in fields(config) if (section, f.name) not in MODELLED_DEVICES
)


def check_devices(actuator: ActuatorConfig, sensors: SensorConfig) -> None:
    """Refuse (:class:`ConfigError`, one line naming each) device settings of a scenario
    that the MuJoCo robot would otherwise ignore (:data:`UNMODELLED_DEVICES`); the per-wheel
    ``actuator.torque_limit`` is modelled (:attr:`MujocoConfig.effort_limit`)."""
    sections = {'actuator': actuator, 'sensors': sensors}
    ignored = [f'{section}.{name} = {getattr(sections[section], name):g}'
               for section, name in UNMODELLED_DEVICES if getattr(sections[section], name) != 0]
    if ignored:
        raise ConfigError(f'the MuJoCo plant does not model {", ".join(ignored)}: set '
                          f'{"it" if len(ignored) == 1 else "them"} to 0 or run the model '
                          f'simulator (twsbr_sim)')


#: Default names of the wheel joints (the project's ros2_control joint names).
DEFAULT_WHEEL_JOINTS = ('left_wheel_joint', 'right_wheel_joint')


@dataclass(frozen=True)
class MujocoConfig:
    """Simulation settings of the MuJoCo robot (SI units).

    Attributes:
        timestep: MuJoCo integration step [s].
        friction: sliding friction coefficient of the wheel/ground contact (the Table 1 wheel
            inertia needs a lot of traction under large torques: see the module docstring).
        wheel_width: cylinder width [m] (contact geometry only; mass and inertia are Table 1).
        axis_signs: (left, right) direction of each hinge axis along the body y axis
            (+1: +y, the wheel's forward rolling direction; -1: -y).
        wheel_joints: (left, right) joint names.
        effort_limit: |joint torque| clamp of the actuators [N m] (0 = unlimited).
        roll_inertia: body inertia about its forward axis at the COM [kg m^2] (not in
            Table 1; the two wheels on the ground hold the roll).
        noslip_iterations: MuJoCo's no-slip solver passes (removes the soft-contact creep).
        contact_timeconst: ``solref`` time constant of the wheel/ground contact [s] (a stiff
            tyre: the static sink, which shortens the rolling radius, scales with its square;
            0.005 s gives about 0.04 mm under Table 1 loads). At least 2 timesteps.
    """

    timestep: float = 5e-4
    friction: float = 2.0
    wheel_width: float = 0.04
    axis_signs: tuple[float, float] = (1.0, 1.0)
    wheel_joints: tuple[str, str] = DEFAULT_WHEEL_JOINTS
    effort_limit: float = 0.0
    roll_inertia: float = 1.0
    noslip_iterations: int = 10
    contact_timeconst: float = 0.005

    def __post_init__(self) -> None:
        if not (math.isfinite(self.timestep) and self.timestep > 0):
            raise ValueError(f'timestep must be > 0, got {self.timestep!r}')
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise ValueError(f'friction must be > 0, got {self.friction!r}')
        if len(self.axis_signs) != 2 or any(s not in (1.0, -1.0) for s in self.axis_signs):
            raise ValueError(f'axis_signs must be two of +1 / -1, got {self.axis_signs!r}')
        if len(self.wheel_joints) != 2 or len(set(self.wheel_joints)) != 2:
            raise ValueError(f'wheel_joints must be two distinct names, got {self.wheel_joints!r}')
        if not (math.isfinite(self.contact_timeconst)
                and self.contact_timeconst >= 2 * self.timestep):
            raise ValueError(
                f'contact_timeconst must be >= 2 timesteps, got {self.contact_timeconst!r}'
            )
        if not (math.isfinite(self.effort_limit) and self.effort_limit >= 0):
            raise ValueError(f'effort_limit must be >= 0, got {self.effort_limit!r}')


def _f(v: float) -> str:
    return repr(float(v))


def wheel_transverse_inertia(robot: RobotParameters) -> float:
    """Transverse inertia [kg m^2] of one wheel: J_r / 2, the triangle-inequality minimum."""
    return 0.5 * robot.J_r


def build_mjcf(robot: RobotParameters = TABLE_1, config: MujocoConfig = MujocoConfig()) -> str:
    """MJCF text of the robot on a flat plane (gravity set for alpha = 0).

    Raises:
        ValueError: the body yaw inertia left after the wheels' share is not positive, or the
            body inertia violates the triangle inequality.
    """
    p = robot
    j_w = wheel_transverse_inertia(p)
    j_yaw_body = p.J_delta - 2.0 * j_w
    i_body = (config.roll_inertia, p.J_p, j_yaw_body)
    if j_yaw_body <= 0:
        raise ValueError(
            f'J_delta = {p.J_delta} is smaller than the wheels\' transverse inertia 2 x {j_w}'
        )
    a, b, c = sorted(i_body)
    if a + b < c:
        raise ValueError(f'body inertia {i_body} violates the triangle inequality')
    hw = 0.5 * config.wheel_width
    half_d = 0.5 * p.D
    left, right = config.wheel_joints
    s_l, s_r = config.axis_signs
    limit = (
        f'ctrllimited="true" ctrlrange="{_f(-config.effort_limit)} {_f(config.effort_limit)}"'
        if config.effort_limit > 0 else 'ctrllimited="false"'
    )
    friction = f'{_f(config.friction)} 0.005 0.0001'
    # Box of the body, for looks only (no collision, no mass: the inertial element rules).
    box_h = 2.0 * p.L
    return f"""<mujoco model="twsbr">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_f(config.timestep)}" gravity="0 0 {_f(-p.g)}" integrator="implicitfast"
          cone="elliptic" impratio="10" noslip_iterations="{config.noslip_iterations}"/>
  <default>
    <geom condim="3" friction="{friction}" solref="{_f(config.contact_timeconst)} 1"/>
  </default>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 1" friction="{friction}"/>
    <body name="chassis" pos="0 0 {_f(p.R)}">
      <freejoint name="chassis_free"/>
      <inertial pos="0 0 {_f(p.L)}" mass="{_f(p.M_p)}"
                diaginertia="{_f(i_body[0])} {_f(i_body[1])} {_f(i_body[2])}"/>
      <geom name="body_box" type="box" size="0.08 {_f(0.8 * half_d)} {_f(0.5 * box_h)}"
            pos="0 0 {_f(0.5 * box_h)}" contype="0" conaffinity="0" rgba="0.3 0.5 0.8 0.6"/>
      <site name="imu" pos="0 0 0"/>
      <body name="left_wheel" pos="0 {_f(half_d)} 0">
        <joint name="{left}" type="hinge" axis="0 {_f(s_l)} 0"/>
        <inertial pos="0 0 0" mass="{_f(p.M_r)}" diaginertia="{_f(j_w)} {_f(p.J_r)} {_f(j_w)}"/>
        <geom name="left_wheel_visual" type="cylinder" size="{_f(p.R)} {_f(hw)}" zaxis="0 1 0"
              contype="0" conaffinity="0" rgba="0.2 0.2 0.2 1"/>
        <geom name="left_tire" type="ellipsoid" size="{_f(p.R)} {_f(hw)} {_f(p.R)}"
              rgba="0.1 0.1 0.1 0.3"/>
      </body>
      <body name="right_wheel" pos="0 {_f(-half_d)} 0">
        <joint name="{right}" type="hinge" axis="0 {_f(s_r)} 0"/>
        <inertial pos="0 0 0" mass="{_f(p.M_r)}" diaginertia="{_f(j_w)} {_f(p.J_r)} {_f(j_w)}"/>
        <geom name="right_wheel_visual" type="cylinder" size="{_f(p.R)} {_f(hw)}" zaxis="0 1 0"
              contype="0" conaffinity="0" rgba="0.2 0.2 0.2 1"/>
        <geom name="right_tire" type="ellipsoid" size="{_f(p.R)} {_f(hw)} {_f(p.R)}"
              rgba="0.1 0.1 0.1 0.3"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="{left}_motor" joint="{left}" gear="1" {limit}/>
    <motor name="{right}_motor" joint="{right}" gear="1" {limit}/>
  </actuator>
  <sensor>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accel" site="imu"/>
  </sensor>
</mujoco>
"""


def gravity_vector(g: float, alpha: float) -> tuple[float, float, float]:
    """Gravity [m/s^2] in the terrain frame for a slope alpha [rad] (uphill forward > 0)."""
    return (-g * math.sin(alpha), 0.0, -g * math.cos(alpha))


def pitch_from_matrix(rot: np.ndarray) -> float:
    """Pitch [rad] of a rotation matrix (ZYX / yaw-pitch-roll): positive nose down (+y)."""
    return math.asin(max(-1.0, min(1.0, -float(rot[2, 0]))))


@dataclass
class Sample:
    """Everything the plant publishes at one instant (SI, signs as documented)."""

    #: Ground truth [x, psi, delta, x', psi', delta'].
    state: tuple[float, ...]
    #: Slope alpha [rad].
    alpha: float
    #: Wheel joint angles relative to the body [rad], (left, right), along each joint axis.
    joint_positions: tuple[float, float]
    joint_velocities: tuple[float, float]
    #: Applied joint torques [N m] along each joint axis.
    joint_efforts: tuple[float, float]
    #: Body attitude w.r.t. the gravity-aligned frame, (x, y, z, w) as in geometry_msgs.
    orientation: tuple[float, float, float, float]
    #: Body-frame angular velocity [rad/s] and proper acceleration [m/s^2].
    angular_velocity: tuple[float, float, float]
    linear_acceleration: tuple[float, float, float]


class MujocoRobot:
    """The MuJoCo robot: reset to an initial state, step under held joint torques, sample.

    Ground-truth ``x`` is the travel of the axle centre integrated along the heading (the
    path length the project's model calls x), ``delta`` the heading in the terrain plane,
    ``psi`` the body pitch from the gravity vertical (as the IMU reports it).
    """

    def __init__(
        self, robot: RobotParameters = TABLE_1, config: MujocoConfig = MujocoConfig()
    ) -> None:
        self.robot = robot
        self.config = config
        self.xml = build_mjcf(robot, config)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, 'chassis')
        self._qadr = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]
                      for j in config.wheel_joints]
        self._vadr = [m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]
                      for j in config.wheel_joints]
        self._gyro = m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, 'imu_gyro')]
        self._accel = m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, 'imu_accel')]
        self.alpha = 0.0
        self.time = 0.0
        self._x = 0.0
        self._yaw_turns = 0.0  # unwrapping of the heading
        self._last_yaw = 0.0
        self._yaw_offset = 0.0
        self.reset()

    # ------------------------------------------------------------------------------------
    def set_slope(self, alpha: float) -> None:
        """Incline the terrain to alpha [rad] (tilts gravity; takes effect at the next step)."""
        self.alpha = float(alpha)
        self.model.opt.gravity[:] = gravity_vector(self.robot.g, self.alpha)

    def reset(self, initial_state: Sequence[float] = (0.0,) * 6, alpha: float = 0.0) -> None:
        """Start from [x, psi, delta, x', psi', delta'] on slope alpha, wheel encoders at 0.

        The wheels touch the ground (the contact's static sink is settled first, with the body
        held). Initial velocities are applied along the heading / pitch axis / plane normal.
        """
        x0, psi0, delta0, v0, w0, r0 = (float(v) for v in initial_state)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.set_slope(alpha)
        theta = psi0 + alpha  # pitch from the terrain normal (exact at delta = 0)
        qz = np.array([math.cos(delta0 / 2), 0.0, 0.0, math.sin(delta0 / 2)])
        qy = np.array([math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0])
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, qz, qy)
        d.qpos[0:3] = (x0 * math.cos(delta0), x0 * math.sin(delta0), self.robot.R)
        d.qpos[3:7] = quat
        # Settle the contact sink with the pose held (only z moves), then restart the clock.
        settle = max(1, round(20 * self.config.contact_timeconst / m.opt.timestep))
        for _ in range(settle):
            vz = d.qvel[2]
            d.qvel[:] = 0.0
            d.qvel[2] = vz
            mujoco.mj_step(m, d)
            d.qpos[0:2] = (x0 * math.cos(delta0), x0 * math.sin(delta0))
            d.qpos[3:7] = quat
            d.qpos[self._qadr] = 0.0
        d.qvel[:] = 0.0
        heading = np.array([math.cos(delta0), math.sin(delta0), 0.0])
        d.qvel[0:3] = v0 * heading
        # Free-joint angular velocity is in the body frame: pitch rate about y, yaw about z.
        d.qvel[3:6] = (0.0, w0, r0)
        # Rolling without slip: the wheels turn at v/R (absolute) minus the body's pitch rate.
        for k, side in enumerate((-1.0, 1.0)):  # left wheel slower when turning CCW
            rolling = (v0 + side * 0.5 * self.robot.D * r0) / self.robot.R
            d.qvel[self._vadr[k]] = self.config.axis_signs[k] * (rolling - w0)
        d.time = 0.0
        mujoco.mj_forward(m, d)
        self.time = 0.0
        self._x = x0
        self._yaw_turns = 0.0
        self._last_yaw = self._heading()
        self._yaw_offset = delta0 - self._last_yaw

    def _heading_vector(self) -> tuple[float, float]:
        """(R[0,0], R[1,0]) of the body attitude from qpos (current, unlike xmat after a step)."""
        w, x, y, z = self.data.qpos[3:7]
        return 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z)

    def _heading(self) -> float:
        hx, hy = self._heading_vector()
        return math.atan2(hy, hx)

    def step(
        self,
        duration: float,
        torques: Sequence[float],
        slope: Callable[[float], float] | None = None,
    ) -> None:
        """Integrate ``duration`` [s] with joint torques (left, right) [N m] held.

        The torques are along each joint's axis (the ros2_control effort interface).
        ``slope(t)`` [rad], when given, is evaluated at the start of every MuJoCo step, so a
        ramp of the terrain is followed at the physics rate.
        """
        m, d = self.model, self.data
        d.ctrl[:] = torques
        dt = m.opt.timestep
        n = max(1, round(duration / dt))
        t0 = self.time
        for i in range(n):
            if slope is not None:
                alpha = slope(t0 + i * dt)
                if alpha != self.alpha:
                    self.set_slope(alpha)
            v_before = self._forward_speed()
            mujoco.mj_step(m, d)
            # Trapezoidal integration of the forward speed: ground-truth travel x.
            self._x += 0.5 * (v_before + self._forward_speed()) * dt
            yaw = self._heading()
            jump = yaw - self._last_yaw
            if jump > math.pi:
                self._yaw_turns -= 2 * math.pi
            elif jump < -math.pi:
                self._yaw_turns += 2 * math.pi
            self._last_yaw = yaw
        self.time = t0 + n * dt
        if slope is not None:
            self.set_slope(slope(self.time))
        mujoco.mj_forward(m, d)  # positions, sensors and forces at the new time

    def _forward_speed(self) -> float:
        qvel = self.data.qvel
        hx, hy = self._heading_vector()
        norm = math.hypot(hx, hy)
        return (qvel[0] * hx + qvel[1] * hy) / norm if norm > 0 else 0.0

    # ------------------------------------------------------------------------------------
    def gravity_quaternion(self) -> np.ndarray:
        """Rotation G <- terrain, (w, x, y, z): -alpha about y."""
        return np.array([math.cos(-self.alpha / 2), 0.0, math.sin(-self.alpha / 2), 0.0])

    def imu_quaternion(self) -> np.ndarray:
        """Body attitude in the gravity-aligned frame, MuJoCo order (w, x, y, z)."""
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, self.gravity_quaternion(), self.data.xquat[self._body])
        return q

    def sample(self) -> Sample:
        """The current ground truth and sensor readings."""
        d = self.data
        q = self.imu_quaternion()
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, q)
        psi = pitch_from_matrix(rot.reshape(3, 3))
        xmat = d.xmat[self._body].reshape(3, 3)
        omega_body = d.qvel[3:6]
        omega_world = xmat @ omega_body
        psi_dot = float(omega_body[1])
        delta_dot = float(omega_world[2])
        delta = self._heading() + self._yaw_turns + self._yaw_offset
        gyro = d.sensordata[self._gyro:self._gyro + 3]
        accel = d.sensordata[self._accel:self._accel + 3]
        return Sample(
            state=(self._x, psi, delta, self._forward_speed(), psi_dot, delta_dot),
            alpha=self.alpha,
            joint_positions=(float(d.qpos[self._qadr[0]]), float(d.qpos[self._qadr[1]])),
            joint_velocities=(float(d.qvel[self._vadr[0]]), float(d.qvel[self._vadr[1]])),
            joint_efforts=(float(d.actuator_force[0]), float(d.actuator_force[1])),
            orientation=(float(q[1]), float(q[2]), float(q[3]), float(q[0])),
            angular_velocity=(float(gyro[0]), float(gyro[1]), float(gyro[2])),
            linear_acceleration=(float(accel[0]), float(accel[1]), float(accel[2])),
        )
