"""MuJoCo plant node: the robot in MuJoCo behind a ros2_control-like interface.

Publishes (stamped with the plant time t_k)
    * ``/joint_states`` (sensor_msgs/JointState): the two wheel joints (``wheel_joints``),
      position = angle relative to the body [rad], velocity [rad/s], effort = applied torque
      [N m], each along the joint axis (``wheel_axis_signs``: +1 = body +y);
    * ``imu`` (sensor_msgs/Imu, frame ``imu_frame_id``): body attitude w.r.t. the
      gravity-aligned frame (so the tilted-gravity slope reads as a real IMU on a slope
      would), body-frame angular velocity [rad/s], proper acceleration [m/s^2];
    * ``ground_truth/state`` (JointState [x, psi, delta], position + velocity) and
      ``ground_truth/slope`` (JointState [alpha]): as the model simulator, for metrics;
    * lockstep only: ``/clock``.

Subscribes ``/<effort_controller>/commands`` (std_msgs/Float64MultiArray): joint efforts
[N m] in the order of ``command_joints`` (a JointGroupEffortController's input).

Modes (``mode``):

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
    After the same barrier, sample 0 is published (again every ``command_timeout``) until the
    first command answers it, which proves the whole loop is connected; then a wall-clock
    timer at ``rate`` integrates with the last command held (zero-order hold, as
    ros2_control's effort interface) and publishes each tick; no ``/clock``. (Starting the
    clock on discovery alone let the robot fall now and then: the command link was matched
    a few samples late, and 0.1 s without torque from a 0.2 rad lean is too much.)

The run ends at the scenario duration or when |psi| > ``FALL_PITCH`` (exit status 0).
Scenario disturbances and measurement noise are not simulated (the plant's own physics is
the perturbation); the slope profile, initial state, duration and rate are the scenario's.
"""

from __future__ import annotations

import math
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Empty, Float64MultiArray

from twsbr_common import topics
from twsbr_common.params import declare_parameters
from twsbr_common.runtime import CLOCK_QOS, DATA_QOS, LATCHED_QOS, run_node, set_stamp
from twsbr_core.loop import FALL_PITCH
from twsbr_core.params import ConfigError
from twsbr_core.timebase import period_ns, sample_count, time_from_ns

from .model import MujocoConfig, MujocoRobot

#: The tunables this node uses (twsbr_core.tunables): its ROS parameters. The scenario gives
#: the slope profile and the initial state (its disturbances and noise are not simulated).
PARAMETERS = (
    'scenario', 'mode', 'rate', 'duration', 'plant.step', 'initial_state',
    'actuator.torque_limit', 'exit_at_end', 'command_timeout', 'wait_for_graph',
    'wait_for_monitor', 'wheel_joints', 'wheel_axis_signs', 'command_joints',
    'effort_controller', 'joint_states_topic', 'imu_topic', 'imu_frame_id', 'friction',
)
#: Seconds the graph must stay connected before step 0 is published.
BARRIER_GRACE_S = 0.5
#: Period [s] of the republication of sample 0 while waiting for the recorder.
PRIMING_PERIOD_S = 0.2
#: Quiet time [s] after the last republication of sample 0 before counting commands.
DRAIN_S = 0.3
#: Period [s] of the steady-clock watchdog.
WATCHDOG_PERIOD_S = 0.05


class MujocoPlantNode(Node):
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
        self._step_ns = period_ns(sc.control_rate)
        self._period = time_from_ns(self._step_ns)
        self.n_samples = sample_count(sc.duration, sc.control_rate)
        self.done: Future = Future()
        self.k = 0
        self.fell = False
        self._k_ns = 0
        self._running = False
        self._finished = False
        self._priming = False  # sample 0 published, its command not committed yet
        self._republished = False
        self._first_command: tuple[float, float] | None = None
        self._recorder_ready = not self.wait_for_monitor
        self._last_publish = 0.0
        self._last_command = 0.0
        self._last_progress = 0.0
        self._held = (0.0, 0.0)
        self._ready_since: float | None = None
        self._wall_start = 0.0
        self._tick = None

        self._clock_msg = ClockMsg()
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
        self._lockstep = self.mode == 'lockstep'
        if self._lockstep:
            self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, CLOCK_QOS)
            if self.wait_for_monitor:
                self.create_subscription(Empty, topics.RECORDER_READY, self._on_recorder_ready,
                                         LATCHED_QOS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._watchdog = self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog,
                                           clock=self._steady)
        self.get_logger().info(
            f'{sc.name}: MuJoCo {config.timestep * 1e3:g} ms, {self.mode}, '
            f'{sc.control_rate:g} Hz, {self.n_samples} samples ({sc.duration:g} s), '
            f'commands on {self.commands_topic}'
        )

    # ------------------------------------------------------------------------------------
    def _sample(self) -> None:
        """Read the robot at t_k into the outgoing messages."""
        self._k_ns = self.k * self._step_ns
        s = self.robot.sample()
        set_stamp(self._clock_msg.clock, self._k_ns)
        for msg in (self._gt_msg, self._slope_msg, self._joint_msg, self._imu_msg):
            set_stamp(msg.header.stamp, self._k_ns)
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

    def _publish_sample(self) -> None:
        if self._lockstep:
            self._clock_pub.publish(self._clock_msg)
        self._gt_pub.publish(self._gt_msg)
        self._slope_pub.publish(self._slope_msg)
        self._imu_pub.publish(self._imu_msg)
        self._joint_pub.publish(self._joint_msg)
        self._last_publish = time.monotonic()

    def _fallen(self) -> bool:
        return abs(self._psi) > FALL_PITCH or not math.isfinite(self._psi)

    def _advance(self, efforts: tuple[float, float]) -> None:
        """Integrate [t_k, t_{k+1}] under joint efforts (left, right) [N m]; k += 1."""
        t_k = time_from_ns(self.k * self._step_ns)
        self.robot.time = t_k  # exact sample times, no drift from summing periods
        self.robot.step(time_from_ns((self.k + 1) * self._step_ns) - t_k, efforts, self.slope)
        self.k += 1
        self._sample()

    def _finish(self, reason: str) -> None:
        self._running = False
        self._finished = True
        wall = time.monotonic() - self._wall_start
        samples = self.k + 1
        if self.fell:
            self.get_logger().warning(
                f'robot fell at t = {time_from_ns(self._k_ns):.3f} s '
                f'(|psi| = {abs(self._psi):.3f} rad > {FALL_PITCH} rad); stopping'
            )
        self.get_logger().info(
            f'{reason}: {samples} samples, t = {time_from_ns(self._k_ns):.3f} s, wall '
            f'{wall:.2f} s ({samples / wall if wall > 0 else math.inf:.0f} steps/s)'
        )
        if self._tick is not None:
            self._tick.cancel()
        if self.exit_at_end and not self.done.done():
            self.done.set_result(0)

    def _end_reached(self) -> bool:
        if self._fallen():
            self.fell = True
            self._finish('fell')
            return True
        if self.k + 1 >= self.n_samples:
            self._finish('end of scenario')
            return True
        return False

    # ------------------------------------------------------------------------------------
    def _graph_ready(self) -> bool:
        """Adapter, observer, reference, controller (and recorder) in the graph."""
        subs, pubs = self.count_subscribers, self.count_publishers
        if not pubs(self.commands_topic) >= 1:
            return False
        if not self.wait_for_graph:
            return True
        m = 1 if self.wait_for_monitor else 0
        resolve = self.resolve_topic_name
        meas = resolve(topics.MEASURED_POSITIONS)
        wheel = resolve(topics.WHEEL_EFFORT_COMMANDS)
        effort = resolve(topics.CONTROL_EFFORT)
        est = resolve(topics.ESTIMATED_STATE)
        return (
            subs(self._joint_pub.topic_name) >= 1
            and subs(self._imu_pub.topic_name) >= 1
            and subs(self.commands_topic) >= 1
            and pubs(meas) >= 1
            and subs(meas) >= 1 + m
            and pubs(wheel) >= 1
            and subs(wheel) >= 1
            and pubs(effort) >= 1
            and subs(effort) >= 1 + m  # the observer (+ recorder)
            and pubs(est) >= 1
            and subs(est) >= 1 + m
            and subs(resolve(topics.ESTIMATED_SLOPE)) >= 2 + m
            and pubs(resolve(topics.REFERENCE)) >= 1
            and subs(resolve(topics.REFERENCE)) >= 1 + m
            and subs(self._gt_pub.topic_name) >= m
        )

    def _start(self, now: float) -> None:
        self.get_logger().info(f'graph connected; starting {self.mode}')
        self._running = True
        self._wall_start = now
        self._last_progress = now
        self._sample()
        self._publish_sample()
        self._priming = True  # realtime too: the clock starts with the first command

    def _on_watchdog(self) -> None:
        now = time.monotonic()
        if self._finished:
            self._watchdog.cancel()
            return
        if not self._running:
            if not self._graph_ready():
                self._ready_since = None
                self.get_logger().info(
                    f'waiting for the adapter (publisher of {self.commands_topic}) and the graph'
                    + (' and recorder' if self.wait_for_monitor else ''),
                    throttle_duration_sec=5.0, throttle_time_source_type=self._steady,
                )
                return
            if self._ready_since is None:
                self._ready_since = now
            if now - self._ready_since >= BARRIER_GRACE_S:
                self._start(now)
            return
        if self._priming and not self._lockstep:
            if now - self._last_publish > self.command_timeout:
                self.get_logger().warning(
                    f'no command for sample 0 within {self.command_timeout:g} s; republishing',
                    throttle_duration_sec=5.0, throttle_time_source_type=self._steady,
                )
                self._publish_sample()
            return
        if self._priming:
            self._prime(now)
            return
        if now - self._last_progress > self.command_timeout:
            self.get_logger().warning(
                f'no command for t = {time_from_ns(self._k_ns):.3f} s within '
                f'{self.command_timeout:g} s (lockstep: waiting; nothing is republished)',
                throttle_duration_sec=5.0, throttle_time_source_type=self._steady,
            )
            self._last_progress = now

    def _prime(self, now: float) -> None:
        """Sample 0: republish until the recorder and a command are in, then drain."""
        if self._first_command is not None and self._recorder_ready:
            quiet = now - max(self._last_publish, self._last_command)
            if not self._republished or quiet >= DRAIN_S:
                self._commit()
            return
        if not self._recorder_ready and now - self._last_publish > PRIMING_PERIOD_S:
            self._republished = True
            self._publish_sample()
        elif self._first_command is None and now - self._last_publish > self.command_timeout:
            self.get_logger().warning(
                f'no command for sample 0 within {self.command_timeout:g} s; republishing it',
                throttle_duration_sec=5.0, throttle_time_source_type=self._steady,
            )
            self._republished = True
            self._publish_sample()

    def _commit(self) -> None:
        """Sample 0's command is known: start counting."""
        self._priming = False
        command = self._first_command
        assert command is not None
        self._step(command)

    def _on_recorder_ready(self, msg: Empty) -> None:
        self._recorder_ready = True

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
        efforts = self._efforts(msg)
        if not self._lockstep:
            self._held = efforts
            if self._running and self._priming:
                # The whole loop answered sample 0: start the wall clock.
                self._priming = False
                self._watchdog.cancel()
                self._wall_start = time.monotonic()
                self._tick = self.create_timer(self._period, self._on_tick)
            return
        if not self._running:
            return  # before sample 0 or after the end
        self._last_command = time.monotonic()
        if self._priming:
            self._first_command = efforts
            if self._recorder_ready and not self._republished:
                self._commit()
            return
        self._step(efforts)

    def _step(self, efforts: tuple[float, float]) -> None:
        """Sample k is complete: stop, or integrate under ``efforts`` and publish k + 1."""
        self._last_progress = time.monotonic()
        if self._end_reached():
            return
        self._advance(efforts)
        self._publish_sample()

    def _on_tick(self) -> None:
        if self._finished:
            return
        self._advance(self._held)
        self._publish_sample()
        self._end_reached()


def main(argv: list[str] | None = None) -> int:
    """Run the MuJoCo plant node; exit status 0 at the end of the run, 2 on a bad configuration."""
    return run_node(MujocoPlantNode, 'twsbr_mujoco_plant', argv)


if __name__ == '__main__':
    raise SystemExit(main())
