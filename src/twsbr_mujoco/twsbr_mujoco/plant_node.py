"""MuJoCo plant node: the robot in MuJoCo behind a ros2_control-like interface.

Publishes (stamped with the plant time t_k)
    * ``/joint_states`` (sensor_msgs/JointState): the two wheel joints (``wheel_joints``),
      position = angle relative to the body [rad], velocity [rad/s], effort = applied torque
      [N m], each along the joint axis (``wheel_axis_signs``: +1 = body +y);
    * ``imu`` (sensor_msgs/Imu, frame ``imu_frame_id``): body attitude w.r.t. the
      gravity-aligned frame (so the tilted-gravity slope reads as a real IMU on a slope
      would), body-frame angular velocity [rad/s], proper acceleration [m/s^2];
    * ``ground_truth/state`` (JointState [x, psi, delta], position + velocity),
      ``ground_truth/slope`` (JointState [alpha]) and ``ground_truth/effort`` (the wheel
      torques [C_L, C_R] each step was integrated with): as the model simulator, for metrics;
    * lockstep only: ``/clock``.

Subscribes ``/<effort_controller>/commands`` (std_msgs/Float64MultiArray): joint efforts
[N m] in the order of ``command_joints`` (a JointGroupEffortController's input).

A :class:`~twsbr_common.plant_driver.PlantDriver` (start-up barrier, primed start, watchdog,
end of the run: :mod:`twsbr_common.driver_logic`), with unstamped commands. Modes (``mode``):

``lockstep``
    For each sample k: publish ``/clock`` = t_k, ground truth, ``/joint_states`` and ``imu``;
    the next command received is the one for sample k (commands are unstamped, so they are
    paired by count); integrate [t_k, t_{k+1}] under it and publish k + 1. Start-up barrier:
    wait until the adapter and the graph are connected (as ``twsbr_sim``), plus a grace
    period; with ``wait_for_monitor``, republish sample 0 until the recorder reports
    ``recorder_ready``. Sample 0 is republished too when no command comes within
    ``command_timeout``. Each republication yields one more command for sample 0, so once
    sample 0 has been republished the node waits for a quiet ``DRAIN_S`` and drops those
    duplicates before counting. After sample 0 nothing is ever republished (a duplicate
    would shift the count); a stall is only logged.
``realtime``
    After the same barrier, sample 0 is published (again every 0.1 s, within the adapter's
    0.2 s ``hold_timeout``) with the robot held, until ``control_effort`` stamped t_0 has come
    back (the loop adapter -> observer -> reference -> controller is matched) and, with
    ``wait_for_monitor``, ``recorder_ready``, and then a command from the adapter (whose own
    gate forwards zero effort until it has seen the loop closed); on that command a
    wall-clock timer at
    ``rate`` integrates with the last command held (zero-order hold, as ros2_control's
    effort interface) and publishes each tick; no ``/clock``. (Starting the clock on
    discovery alone let the robot fall now and then: the command link was matched a few
    samples late, and 0.1 s without torque from a 0.2 rad lean is too much.)

The run ends at the scenario duration or when |psi| > ``FALL_PITCH`` (exit status 0).
Scenario disturbances and measurement noise are not simulated (the plant's own physics is
the perturbation); the slope profile, initial state, duration and rate are the scenario's. A
scenario's actuator delay, lag or torque-speed curve and its sensor models are not modelled
either: the node refuses to start with one of them set
(:func:`~twsbr_mujoco.model.check_devices`, exit status 2).
"""

from __future__ import annotations

import math

from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from twsbr_common import topics
from twsbr_common.driver_logic import BARRIER_GRACE_S
from twsbr_common.params import declare_parameters
from twsbr_common.plant_driver import DriverSettings, PlantDriver
from twsbr_common.runtime import DATA_QOS, run_node, set_stamp
from twsbr_core.loop import FALL_PITCH
from twsbr_core.params import ConfigError
from twsbr_core.timebase import period_ns, sample_count

from .model import MujocoConfig, MujocoRobot, check_devices

#: The tunables this node uses (twsbr_core.tunables): its ROS parameters. The scenario gives
#: the slope profile and the initial state (its disturbances and noise are not simulated).
PARAMETERS = (
    'scenario', 'mode', 'rate', 'duration', 'plant.step', 'initial_state',
    'actuator.torque_limit', 'exit_at_end', 'command_timeout', 'wait_for_graph',
    'wait_for_monitor', 'wheel_joints', 'wheel_axis_signs', 'command_joints',
    'effort_controller', 'joint_states_topic', 'imu_topic', 'imu_frame_id', 'friction',
)

class MujocoPlantNode(PlantDriver):
    """ROS wrapper of :class:`twsbr_mujoco.model.MujocoRobot` (see the module docstring)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('twsbr_mujoco_plant', **kwargs)
        params = declare_parameters(self, PARAMETERS)
        self.mode = params['mode']
        self.exit_at_end = params['exit_at_end']
        self.command_timeout = params['command_timeout']
        self.wait_for_monitor = params['wait_for_monitor']
        self.wait_for_graph = params['wait_for_graph']
        self.wheel_joints = list(params['wheel_joints'])
        signs = list(params['wheel_axis_signs'])
        command_joints = list(params['command_joints'])
        self.effort_controller = params['effort_controller']
        self.joint_states_topic = params['joint_states_topic']
        imu_topic = params['imu_topic']
        self.imu_frame_id = params['imu_frame_id']
        left, right = topics.wheel_order(self.wheel_joints)
        if any(s not in (1.0, -1.0) for s in signs):
            raise ConfigError(f'wheel_axis_signs must be two of +1.0 / -1.0, got {signs!r}')
        if sorted(command_joints) != sorted(self.wheel_joints):
            raise ConfigError(f'command_joints {command_joints!r} must be the wheel_joints '
                              f'{self.wheel_joints!r} in some order')
        # MuJoCo actuator order is (left, right); the command data is in command_joints order.
        names = (self.wheel_joints[left], self.wheel_joints[right])
        self._command_slots = (command_joints.index(names[0]), command_joints.index(names[1]))
        self.scenario = sc = params.scenario
        check_devices(sc.actuator, sc.sensors)
        state = list(sc.initial_state)
        self.slope = sc.slope
        config = MujocoConfig(
            timestep=sc.plant_step,
            friction=params['friction'],
            axis_signs=(signs[left], signs[right]),
            wheel_joints=names,
            effort_limit=params['actuator.torque_limit'],  # unset: the controller's limit
        )
        self.robot = MujocoRobot(sc.true_robot, config)
        self.robot.reset(state, self.slope(0.0))
        step_ns = period_ns(sc.control_rate)
        self._axis_signs = config.axis_signs
        self._psi = float(state[1])

        self._gt_msg = JointState(name=list(topics.COORDINATES))
        self._slope_msg = JointState(name=list(topics.SLOPE))
        self._joint_msg = JointState(name=list(names))
        self._imu_msg = Imu()
        self._imu_msg.header.frame_id = self.imu_frame_id
        self._gt_pub = self.create_publisher(JointState, topics.GROUND_TRUTH_STATE, DATA_QOS)
        self._slope_pub = self.create_publisher(JointState, topics.GROUND_TRUTH_SLOPE, DATA_QOS)
        self._joint_pub = self.create_publisher(JointState, self.joint_states_topic, DATA_QOS)
        self._imu_pub = self.create_publisher(Imu, imu_topic, DATA_QOS)
        self.commands_topic = f'/{self.effort_controller}/commands'
        self._cmd_sub = self.create_subscription(
            Float64MultiArray, self.commands_topic, self._on_command, DATA_QOS
        )
        self.init_driver(DriverSettings(
            mode=self.mode,
            step_ns=step_ns,
            n_samples=sample_count(sc.duration, sc.control_rate),
            exit_at_end=self.exit_at_end,
            command_timeout=self.command_timeout,
            wait_for_graph=self.wait_for_graph,
            wait_for_monitor=self.wait_for_monitor,
            stamped_commands=False,
            wheel_joints=names,
            grace=BARRIER_GRACE_S,
        ))
        self.get_logger().info(
            f'{sc.name}: MuJoCo {config.timestep * 1e3:g} ms, {self.mode}, '
            f'{sc.control_rate:g} Hz, {self.n_samples} samples ({sc.duration:g} s), '
            f'commands on {self.commands_topic}'
        )

    # ------------------------------------------------------------------------------------
    # The plant (hooks of PlantDriver).
    def measure(self) -> None:
        """Read the robot at t_k into the outgoing messages."""
        s = self.robot.sample()
        for msg in (self._gt_msg, self._slope_msg, self._joint_msg, self._imu_msg):
            set_stamp(msg.header.stamp, self.k_ns)
        self._gt_msg.position = list(s.state[:3])
        self._gt_msg.velocity = list(s.state[3:])
        self._slope_msg.position = [s.alpha]
        self._joint_msg.position = list(s.joint_positions)
        self._joint_msg.velocity = list(s.joint_velocities)
        self._joint_msg.effort = list(s.joint_efforts)
        imu = self._imu_msg
        imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = (
            s.orientation
        )
        imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = (
            s.angular_velocity
        )
        (imu.linear_acceleration.x, imu.linear_acceleration.y,
         imu.linear_acceleration.z) = s.linear_acceleration
        self._psi = s.state[1]

    def publish_measurement(self) -> None:
        self._gt_pub.publish(self._gt_msg)
        self._slope_pub.publish(self._slope_msg)
        self._imu_pub.publish(self._imu_msg)
        self._joint_pub.publish(self._joint_msg)

    def integrate(self, t: float, dt: float, command: tuple[float, float]) -> None:
        """Joint efforts (left, right) [N m] over [t, t + dt]."""
        self.robot.time = t  # exact sample times, no drift from summing periods
        self.robot.step(dt, command, self.slope)

    def wheel_torques(self, command: tuple[float, float]) -> tuple[float, float]:
        """(C_L, C_R) [N m] from joint efforts: each hinge axis is +-y."""
        return command[0] * self._axis_signs[0], command[1] * self._axis_signs[1]

    def fallen(self) -> bool:
        return abs(self._psi) > FALL_PITCH or not math.isfinite(self._psi)

    def pitch(self) -> float:
        return float(self._psi)

    def graph_links(self) -> list[tuple[str, bool]]:
        """Adapter, observer, reference, controller (and recorder) in the graph."""
        subs, pubs = self.count_subscribers, self.count_publishers
        links = [(f'the adapter (publisher of {self.commands_topic})',
                  pubs(self.commands_topic) >= 1)]
        if not self.wait_for_graph:
            return links
        m = 1 if self.wait_for_monitor else 0
        # Real time: this node and the adapter also take control_effort (the start handshake).
        answer = 0 if self.lockstep else 2
        resolve = self.resolve_topic_name
        meas = resolve(topics.MEASURED_POSITIONS)
        wheel = resolve(topics.WHEEL_EFFORT_COMMANDS)
        effort = resolve(topics.CONTROL_EFFORT)
        return links + [
            ('the adapter (subscriber of joint states)', subs(self._joint_pub.topic_name) >= 1),
            ('the adapter (subscriber of imu)', subs(self._imu_pub.topic_name) >= 1),
            ('this node (subscriber of the commands)', subs(self.commands_topic) >= 1),
            ('the adapter (publisher of measured_positions)', pubs(meas) >= 1),
            ('the observer (subscriber of measured_positions)', subs(meas) >= 1 + m),
            ('the controller (publisher of wheel_effort_commands)', pubs(wheel) >= 1),
            ('the adapter (subscriber of wheel_effort_commands)', subs(wheel) >= 1),
            ('the observer (subscriber of control_effort)',
             subs(effort) >= 1 + answer + m),
            *self.loop_links(m),
        ]

    # ------------------------------------------------------------------------------------
    def _efforts(self, msg: Float64MultiArray) -> tuple[float, float]:
        data = msg.data
        if len(data) != 2 or not all(math.isfinite(v) for v in data):
            self.get_logger().error(
                f'{self.commands_topic} needs 2 finite efforts [N m]; using zero',
                throttle_duration_sec=5.0, throttle_time_source_type=self._steady,
            )
            return 0.0, 0.0
        return float(data[self._command_slots[0]]), float(data[self._command_slots[1]])

    def _on_command(self, msg: Float64MultiArray) -> None:
        self.command_received(self._efforts(msg))


def main(argv: list[str] | None = None) -> int:
    """Run the MuJoCo plant node; exit status 0 at the end of the run, 2 on a bad configuration."""
    return run_node(MujocoPlantNode, 'twsbr_mujoco_plant', argv)


if __name__ == '__main__':
    raise SystemExit(main())
