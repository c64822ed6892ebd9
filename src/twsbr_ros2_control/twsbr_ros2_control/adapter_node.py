"""Adapter node between the twsbr graph and a robot under ros2_control.

Robot side (the ros2_control interface)
    * subscribes ``/joint_states`` (sensor_msgs/JointState, e.g. from a
      ``joint_state_broadcaster``): the two wheel joints' angles [rad] (and rates [rad/s]),
      which encoders measure *relative to the body*, each along its joint axis;
    * subscribes ``imu`` (sensor_msgs/Imu, e.g. from an ``imu_sensor_broadcaster``): the body
      attitude w.r.t. a gravity-aligned frame (REP 145) and the body-frame angular velocity;
    * publishes ``/<effort_controller>/commands`` (std_msgs/Float64MultiArray, the
      ``JointGroupEffortController`` input): joint efforts [N m] in the order of
      ``command_joints``, each along its joint axis.

Graph side (the twsbr driver contract)
    * publishes ``measured_positions`` (JointState [x, psi, delta], position [m, rad, rad],
      velocity [m/s, rad/s, rad/s] as a bonus, stamped with the joint_states stamp);
    * subscribes ``wheel_effort_commands`` (Float64MultiArray [C_L, C_R] [N m] in the order of
      ``wheel_joints``; positive drives the wheel forward).

Kinematics (:mod:`twsbr_ros2_control.kinematics`): psi = IMU pitch (+ ``pitch_offset``);
rolling angle phi = sign * encoder + psi; x = R mean(phi), delta = R (phi_R - phi_L) / D, both
offset so that the first sample reads (``x_initial``, ``delta_initial``).

Pairing of joint_states and imu (parameter ``pairing``): ``exact`` publishes once both
messages of one stamp are in (lockstep simulators stamp both with the sample time);
``latest`` publishes on each joint_states with the latest imu if their stamps differ by at
most ``max_imu_age`` (real drivers, whose broadcasters are not synchronized); the IMU pitch is
then moved to the joint_states stamp with the gyro rate (``psi + psi' dt``): pairing encoders
with a pitch one sample old, uncorrected, puts R psi' T of error into x and a sample of delay
into psi, which was enough to make the MuJoCo robot fall in real time. Default: exact with
``use_sim_time``, latest otherwise.

Start-up (wall time only): the adapter cannot hold a real robot, so it forwards zero effort
until the loop is closed, i.e. until a ``control_effort`` comes back stamped with one of the
measurements it published (measurement -> observer -> reference -> controller matched end to
end, whatever the start order). A wheel command that arrives before that is kept back for at
most 50 ms: forwarded as it is when the ``control_effort`` of the same controller output
closes the loop, else as zeros (:class:`twsbr_common.driver_logic.LoopGate`). The reason is
logged (throttled) while waiting.

Safety (wall time only): with no ``wheel_effort_commands`` for ``hold_timeout`` seconds the
adapter commands zero efforts once per outage (an effort controller holds its last command
forever). Every command is forwarded one-to-one (an invalid one as zeros), so lockstep
drivers can pair commands with samples by count. A command that is malformed, non-finite or
absurd (> 1e4 N m) is rejected (counted by reason, forwarded as zeros); one over
``actuator.torque_limit`` is clamped to it (counted). Status, with the rejected measurements, on
``/diagnostics``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from twsbr_common import topics
from twsbr_common.driver_logic import LoopGate
from twsbr_common.health import OK, WARN, NodeHealth, TorqueClamp
from twsbr_common.params import declare_parameters
from twsbr_common.runtime import DATA_QOS, run_node, stamp_ns, use_sim_time
from twsbr_core.params import ConfigError
from twsbr_core.safety import EFFORT_LIMIT, RejectedInput, VectorCheck

from .kinematics import Odometry, WheelGeometry, joint_indices

#: The tunables this node uses (twsbr_core.tunables): its ROS parameters. ``robot.R`` and
#: ``robot.D`` unset: Table 1's (the adapter has no scenario).
PARAMETERS = (
    'wheel_joints', 'wheel_axis_signs', 'command_joints', 'effort_controller',
    'joint_states_topic', 'imu_topic', 'robot.R', 'robot.D', 'x_initial', 'delta_initial',
    'zero_at_start', 'pitch_offset', 'pairing', 'max_imu_age', 'hold_timeout',
    'actuator.torque_limit', 'sensor_qos', 'diagnostics_period',
)
#: Period [s] of the steady-clock command watchdog (and of the start-up gate's check).
WATCHDOG_PERIOD_S = 0.05
#: Unpaired exact-pairing messages kept (older stamps are dropped).
MAX_PENDING = 50


class AdapterNode(Node):
    """ros2_control adapter (see the module docstring)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('twsbr_ros2_control_adapter', **kwargs)
        params = declare_parameters(self, PARAMETERS)
        self.wheel_joints = list(params['wheel_joints'])
        signs = list(params['wheel_axis_signs'])
        self.command_joints = list(params['command_joints'])
        self.effort_controller = params['effort_controller']
        self.pairing = params['pairing'] or ('exact' if use_sim_time(self) else 'latest')
        self.max_imu_age = params['max_imu_age']
        self.hold_timeout = params['hold_timeout']
        self.torque_limit = params['actuator.torque_limit']  # unset: control.torque_limit
        sensor_qos = params['sensor_qos']
        self._left, self._right = topics.wheel_order(self.wheel_joints)
        if any(s not in (1.0, -1.0) for s in signs):
            raise ConfigError(f'wheel_axis_signs must be two of +1.0 / -1.0, got {signs!r}')
        if sorted(self.command_joints) != sorted(self.wheel_joints):
            raise ConfigError(
                f'command_joints {self.command_joints!r} must be the wheel_joints '
                f'{self.wheel_joints!r} in some order'
            )
        if not self.effort_controller or '/' in self.effort_controller:
            raise ConfigError(
                f'effort_controller must be a plain name, got {self.effort_controller!r}'
            )
        self.geometry = WheelGeometry(
            params['robot.R'], params['robot.D'], signs[self._left], signs[self._right]
        )
        self.odometry = Odometry(
            self.geometry, x_initial=params['x_initial'], delta_initial=params['delta_initial'],
            zero_at_start=params['zero_at_start'], pitch_offset=params['pitch_offset'],
        )
        # Joint efforts: name -> sign, and the position of each in the command array.
        self._command_slots = [self.command_joints.index(self.wheel_joints[i])
                               for i in (self._left, self._right)]
        self._state_names = [self.wheel_joints[self._left], self.wheel_joints[self._right]]
        self._state_index_cache: tuple[tuple[str, ...], list[int] | None] = ((), None)

        self._joint_states: dict[int, JointState] = {}
        self._imus: dict[int, Imu] = {}
        self._latest_imu: Imu | None = None

        self._meas_msg = JointState(name=list(topics.COORDINATES))
        self._cmd_msg = Float64MultiArray()
        self._meas_pub = self.create_publisher(JointState, topics.MEASURED_POSITIONS, DATA_QOS)
        self.commands_topic = f'/{self.effort_controller}/commands'
        self._cmd_pub = self.create_publisher(Float64MultiArray, self.commands_topic, DATA_QOS)
        qos = DATA_QOS if sensor_qos == 'reliable' else QoSProfile(
            depth=DATA_QOS.depth, reliability=ReliabilityPolicy.BEST_EFFORT
        )
        self.create_subscription(
            JointState, params['joint_states_topic'], self._on_joint_states, qos
        )
        self.create_subscription(Imu, params['imu_topic'], self._on_imu, qos)
        self.create_subscription(Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS,
                                 self._on_wheel_command, DATA_QOS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.health = NodeHealth(self, self._status)
        self._command_check = self.health.input(
            topics.WHEEL_EFFORT_COMMANDS, VectorCheck((), 2, (EFFORT_LIMIT,) * 2))
        self._limited = TorqueClamp(self, self.torque_limit)
        self.measurements_rejected = 0  # joint_states / imu pairs that gave no measurement
        self._last_command_wall: float | None = None
        self._zeroed = False
        # Wall time: zero effort until the loop is closed (lockstep plants hold themselves).
        self._gate = None if use_sim_time(self) else LoopGate(hold=WATCHDOG_PERIOD_S)
        self._answer_sub = None
        if self._gate is not None:
            self._answer_check = self.health.input(topics.CONTROL_EFFORT, VectorCheck(
                ('psi', 'delta'), 4, (EFFORT_LIMIT,) * 4))
            self._answer_sub = self.create_subscription(
                JointState, topics.CONTROL_EFFORT, self._on_control_effort, DATA_QOS)
            self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog, clock=self._steady)
        self.get_logger().info(
            f'wheels {self._state_names} (signs {self.geometry.left_sign:+g}, '
            f'{self.geometry.right_sign:+g}), R = {self.geometry.radius:g} m, '
            f'D = {self.geometry.track:g} m, '
            f'{self.pairing} pairing -> {self.commands_topic} {self.command_joints}'
        )

    # ------------------------------------------------------------------------------------
    # Measurements.
    def _wheel_indices(self, names: Sequence[str]) -> list[int] | None:
        key = tuple(names)
        if key != self._state_index_cache[0]:
            self._state_index_cache = (key, joint_indices(key, self._state_names))
        return self._state_index_cache[1]

    def _on_joint_states(self, msg: JointState) -> None:
        ns = stamp_ns(msg.header.stamp)
        if self.pairing == 'latest':
            imu = self._latest_imu
            if imu is None:
                return
            age = abs(ns - stamp_ns(imu.header.stamp)) * 1e-9
            if age > self.max_imu_age:
                self.get_logger().warning(
                    f'imu is {age:.3f} s away from joint_states (> {self.max_imu_age:g} s); '
                    'no measurement', throttle_duration_sec=5.0,
                    throttle_time_source_type=self._steady,
                )
                return
            self._emit(msg, imu)
            return
        imu = self._imus.pop(ns, None)
        if imu is None:
            self._joint_states[ns] = msg
            self._prune(self._joint_states)
        else:
            self._emit(msg, imu)

    def _on_imu(self, msg: Imu) -> None:
        if self.pairing == 'latest':
            self._latest_imu = msg
            return
        ns = stamp_ns(msg.header.stamp)
        joints = self._joint_states.pop(ns, None)
        if joints is None:
            self._imus[ns] = msg
            self._prune(self._imus)
        else:
            self._emit(joints, msg)

    @staticmethod
    def _prune(buffer: dict) -> None:
        while len(buffer) > MAX_PENDING:
            del buffer[min(buffer)]

    def _emit(self, joints: JointState, imu: Imu) -> None:
        idx = self._wheel_indices(joints.name)
        if idx is None or len(joints.position) < len(joints.name):
            self.measurements_rejected += 1
            self.get_logger().error(
                f'joint_states needs positions of {self._state_names}, got {list(joints.name)}',
                throttle_duration_sec=5.0, throttle_time_source_type=self._steady,
            )
            return
        q = imu.orientation
        enc_l, enc_r = joints.position[idx[0]], joints.position[idx[1]]
        psi_rate = imu.angular_velocity.y
        # Latest pairing: bring the IMU pitch to the encoders' instant with its rate.
        lead = (stamp_ns(joints.header.stamp) - stamp_ns(imu.header.stamp)) * 1e-9
        try:
            if not all(math.isfinite(v) for v in (enc_l, enc_r, psi_rate)):
                raise ValueError('wheel angles and pitch rate must be finite')
            x, psi, delta = self.odometry.update(enc_l, enc_r, (q.x, q.y, q.z, q.w),
                                                 pitch_lead=psi_rate * lead)
        except ValueError as exc:
            self.measurements_rejected += 1
            self.get_logger().error(f'measurement rejected: {exc}', throttle_duration_sec=5.0,
                                    throttle_time_source_type=self._steady)
            return
        msg = self._meas_msg
        msg.header.stamp = joints.header.stamp
        msg.position = [x, psi, delta]
        if len(joints.velocity) == len(joints.name):
            x_rate, delta_rate = self.geometry.rates(
                joints.velocity[idx[0]], joints.velocity[idx[1]], psi_rate
            )
            msg.velocity = [x_rate, psi_rate, delta_rate]
        else:
            msg.velocity = []
        self._meas_pub.publish(msg)
        if self._gate is not None:
            self._gate.measured(stamp_ns(msg.header.stamp))

    # ------------------------------------------------------------------------------------
    # Commands.
    def _publish_efforts(self, c_left: float, c_right: float) -> None:
        efforts = [0.0, 0.0]
        e_left, e_right = self.geometry.joint_efforts(c_left, c_right)
        efforts[self._command_slots[0]] = e_left
        efforts[self._command_slots[1]] = e_right
        self._cmd_msg.data = efforts
        self._cmd_pub.publish(self._cmd_msg)

    def _on_wheel_command(self, msg: Float64MultiArray) -> None:
        now = time.monotonic()
        self._last_command_wall = now
        self._zeroed = False
        try:
            data = self._command_check.check(msg.data)
            command = self._limited(data[self._left], data[self._right])
        except RejectedInput as exc:
            self.health.rejected(topics.WHEEL_EFFORT_COMMANDS, exc)
            command = (0.0, 0.0)  # forwarded one-to-one all the same
        if self._gate is None:
            self._publish_efforts(*command)
            return
        for out in self._gate.command(now, command):
            self._publish_efforts(*out)
        if not self._gate.closed:
            self.get_logger().info(
                'loop not closed yet: forwarding zero effort until a control_effort stamped '
                f'with one of our measurements comes back ({self._gate.zeroed} zeroed so far)',
                throttle_duration_sec=5.0, throttle_time_source_type=self._steady,
            )

    def _on_control_effort(self, msg: JointState) -> None:
        """Wall time, until the loop is closed: is this the answer to one of ours?"""
        try:
            self._answer_check.check(msg.effort, msg.name[:2])
        except RejectedInput as exc:
            self.health.rejected(topics.CONTROL_EFFORT, exc)
            return
        gate = self._gate
        if gate is None or gate.closed:
            return
        for out in gate.answer(stamp_ns(msg.header.stamp)):
            self._publish_efforts(*out)
        if gate.closed:
            self.get_logger().info(
                'loop closed: control_effort for one of our measurements came back; '
                f'forwarding wheel_effort_commands ({gate.zeroed} zeroed before)')
            if self._answer_sub is not None:
                self.destroy_subscription(self._answer_sub)
                self._answer_sub = None

    def _status(self) -> tuple[bytes, str, dict[str, object]]:
        last = self._last_command_wall
        values: dict[str, object] = {
            'commands_clamped': self._limited.count,
            'measurements_rejected': self.measurements_rejected,
            'torque_limit_Nm': self.torque_limit,
            'command_age_s': 'inf' if last is None else f'{time.monotonic() - last:.3f}',
            'zeroed_by_timeout': self._zeroed,
        }
        if self._gate is not None:
            values['loop_closed'] = self._gate.closed
            values['zeroed_before_loop_closed'] = self._gate.zeroed
            if not self._gate.closed:
                return WARN, 'loop not closed yet: zero effort', values
        if self._zeroed:
            return WARN, f'no command for > {self.hold_timeout:g} s: zero effort', values
        return OK, '', values

    def _on_watchdog(self) -> None:
        now = time.monotonic()
        if self._gate is not None:
            for out in self._gate.tick(now):
                self._publish_efforts(*out)
        last = self._last_command_wall
        if (self.hold_timeout <= 0 or last is None or self._zeroed
                or now - last < self.hold_timeout):
            return
        self.get_logger().warning(
            f'no wheel_effort_commands for {self.hold_timeout:g} s; commanding zero effort',
            throttle_duration_sec=5.0, throttle_time_source_type=self._steady,
        )
        self._publish_efforts(0.0, 0.0)
        self._zeroed = True


def main(argv: list[str] | None = None) -> int:
    """Run the adapter node; exit status 2 on a bad configuration."""
    return run_node(AdapterNode, 'twsbr_ros2_control_adapter', argv)


if __name__ == '__main__':
    raise SystemExit(main())
