"""Plant simulator node: the true robot of a scenario (``twsbr_core.plant.PlantSimulator``).

Modes (parameter ``mode``):

``lockstep`` (deterministic, as fast as the CPU allows)
    For each control sample k at t_k = k T (T = 1 / rate, integer nanoseconds): publish
    ``/clock`` = t_k, ``measured_positions``, then ``ground_truth/state`` and
    ``ground_truth/slope`` (all stamped t_k); wait for ``control_effort`` stamped t_k, take
    its wheel torques (C_L, C_R) [N m], integrate the plant over [t_k, t_{k+1}] and go on
    with k + 1. Stepping is driven from the command callback (no timers). Before step 0 the
    node waits until the observer, reference and controller (and, with ``wait_for_monitor``,
    a recorder) are connected, then a short grace period; if no command arrives within
    ``command_timeout`` the current sample is published again (downstream is idempotent).
    This is the per-sample order of :func:`twsbr_offline.simulation.simulate`, so the graph
    reproduces the offline run.

``realtime``
    A wall-clock timer at the control rate integrates the plant with the last
    ``wheel_effort_commands`` held (zero-order hold, ros2_control-like) and publishes the
    measurement and ground truth each tick; no ``/clock``. Stamps are the plant time t_k
    (seconds since the start of the run).

Safety: a command that is malformed (length, names), non-finite or absurd (> 1e4 N m) is
rejected and counted; one over ``actuator.torque_limit`` (per wheel; unset: the controller's
``control.torque_limit``) is clamped to it and counted. In real time, with no valid command
for ``hold_timeout`` wall seconds the held torque becomes zero (a dead controller must not
leave the last torque on). Status on ``/diagnostics``.

The run ends at the scenario duration or when |psi| exceeds
:data:`twsbr_core.loop.FALL_PITCH` (a fall is logged; the exit status is 0 either way).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, Float64MultiArray

from twsbr_common import topics
from twsbr_common.health import ERROR, OK, WARN, NodeHealth, TorqueClamp
from twsbr_common.params import declare_parameters
from twsbr_common.runtime import (
    CLOCK_QOS,
    DATA_QOS,
    LATCHED_QOS,
    StampClock,
    run_node,
    set_stamp,
    stamp_ns,
)
from twsbr_core.loop import FALL_PITCH, build_plant, fallen
from twsbr_core.safety import EFFORT_LIMIT, RejectedInput, VectorCheck, Watchdog
from twsbr_core.timebase import period_ns, sample_count, time_from_ns

#: The tunables this node uses (twsbr_core.tunables): its ROS parameters.
PARAMETERS = (
    'scenario', 'mode', 'rate', 'duration', 'plant.model', 'plant.step', 'noise.power',
    'noise.seed', 'actuator.torque_limit', 'exit_at_end', 'command_timeout', 'hold_timeout',
    'wait_for_graph', 'wait_for_monitor', 'wheel_joints', 'diagnostics_period',
)
#: Seconds the graph must stay connected before step 0 is published (lets the matching of
#: every publisher/subscriber pair finish, which the graph counts do not guarantee).
BARRIER_GRACE_S = 0.5
#: Period [s] of the republication of sample 0 while waiting for the recorder.
PRIMING_PERIOD_S = 0.2
#: Period [s] of the steady-clock watchdog (start-up barrier, command timeout).
WATCHDOG_PERIOD_S = 0.05


class SimNode(Node):
    """ROS adapter around :class:`twsbr_core.plant.PlantSimulator`.

    ``done`` completes (with exit status 0) when the run is over and ``exit_at_end`` is true.
    """

    def __init__(self, **kwargs: object) -> None:
        super().__init__('twsbr_sim', **kwargs)
        params = declare_parameters(self, PARAMETERS)
        self.mode = params['mode']
        self.exit_at_end = params['exit_at_end']
        self.command_timeout = params['command_timeout']
        self.wait_for_monitor = params['wait_for_monitor']
        self.wait_for_graph = params['wait_for_graph']
        self.hold_timeout = params['hold_timeout']
        self._left_index, self._right_index = topics.wheel_order(params['wheel_joints'])
        self.scenario = params.scenario
        self.plant = build_plant(self.scenario)
        self.torque_limit = params['actuator.torque_limit']  # unset: the controller's limit
        self.health = NodeHealth(self, self._status)
        self._limited = TorqueClamp(self, self.torque_limit)
        self.max_applied = 0.0  # largest |C_L|, |C_R| [N m] the plant was integrated with
        self.hold_timeouts = 0  # realtime: outages after which the torque went to zero
        self._command_dog = Watchdog(self.hold_timeout)
        self._hold_expired = False
        self._step_ns = period_ns(self.scenario.control_rate)
        self._period = time_from_ns(self._step_ns)
        # Same sample count as the offline simulator.
        self.n_samples = sample_count(self.scenario.duration, self.scenario.control_rate)
        self.done: Future = Future()
        self.k = 0
        self.fell = False
        self._running = False
        self._finished = False
        self._held = (0.0, 0.0)  # realtime: (C_L, C_R) [N m], zero-order hold
        self._k_ns = 0
        self._t = 0.0

        # Messages are allocated once and refilled each sample.
        self._clock_msg = ClockMsg()
        self._gt_msg = JointState(name=list(topics.COORDINATES))
        self._slope_msg = JointState(name=list(topics.SLOPE))
        self._meas_msg = JointState(name=list(topics.COORDINATES))

        self._gt_pub = self.create_publisher(JointState, topics.GROUND_TRUTH_STATE, DATA_QOS)
        self._slope_pub = self.create_publisher(JointState, topics.GROUND_TRUTH_SLOPE, DATA_QOS)
        self._meas_pub = self.create_publisher(JointState, topics.MEASURED_POSITIONS, DATA_QOS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._lockstep = self.mode == 'lockstep'
        # Lockstep: this node is the /clock source; with use_sim_time its own clock follows
        # the samples directly instead of a subscription to the /clock it publishes.
        self._stamp_clock = StampClock(self, self._lockstep)
        if self._lockstep:
            self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, CLOCK_QOS)
            self._effort_sub = self.create_subscription(
                JointState, topics.CONTROL_EFFORT, self._on_control_effort, DATA_QOS
            )
            # [C_psi, C_delta, C_L, C_R]; the wheel names are the controller's: only the first
            # two names are checked.
            self._command_check = self.health.input(topics.CONTROL_EFFORT, VectorCheck(
                ('psi', 'delta'), 4, (EFFORT_LIMIT,) * 4))
            # With a recorder: hold sample 0 until it reports it saw all of it.
            self._priming = self.wait_for_monitor
            self._recorder_ready = not self.wait_for_monitor
            self._first_command: tuple[float, float] | None = None
            if self.wait_for_monitor:
                self._ready_sub = self.create_subscription(
                    Empty, topics.RECORDER_READY, self._on_recorder_ready, LATCHED_QOS
                )
        else:
            self._priming = False
            self._cmd_sub = self.create_subscription(
                Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS, self._on_wheel_command, DATA_QOS
            )
            self._command_check = self.health.input(
                topics.WHEEL_EFFORT_COMMANDS, VectorCheck((), 2, (EFFORT_LIMIT,) * 2))
        self._tick = None
        self._ready_since: float | None = None
        self._last_progress = 0.0
        # Start-up barrier (both modes) and, in lockstep, the command timeout.
        self._watchdog = self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog, clock=self._steady)
        self._wall_start = 0.0
        self.get_logger().info(
            f'{self.scenario.name}: {self.mode}, {self.scenario.control_rate:g} Hz, '
            f'{self.n_samples} samples ({self.scenario.duration:g} s)'
        )

    # ------------------------------------------------------------------------------------
    # Sampling (both modes).
    def _sample(self) -> None:
        """Measure at t_k and fill the outgoing messages (consumes one noise draw)."""
        self._k_ns = self.k * self._step_ns
        self._t = time_from_ns(self._k_ns)
        plant = self.plant
        plant.time = self._t  # exact sample times, as the offline loop does
        y = plant.measure(self._period)
        s = plant.state
        set_stamp(self._clock_msg.clock, self._k_ns)
        self._stamp_clock.set(self._k_ns)
        for msg in (self._gt_msg, self._slope_msg, self._meas_msg):
            set_stamp(msg.header.stamp, self._k_ns)
        self._gt_msg.position = s[:3]
        self._gt_msg.velocity = s[3:]
        self._slope_msg.position = [plant.alpha]
        self._meas_msg.position = y

    def _publish_sample(self, *, with_clock: bool) -> None:
        if with_clock:
            self._clock_pub.publish(self._clock_msg)
        # The measurement right after the clock: it starts the observer -> reference ->
        # controller chain, while the ground truth (for recorders only) goes out meanwhile.
        self._meas_pub.publish(self._meas_msg)
        self._gt_pub.publish(self._gt_msg)
        self._slope_pub.publish(self._slope_msg)

    def _fallen(self) -> bool:
        s = self.plant.state
        return fallen(s[1])

    def _finish(self, reason: str) -> None:
        self._running = False
        self._finished = True
        wall = time.monotonic() - self._wall_start
        samples = self.k + 1
        rate = samples / wall if wall > 0 else math.inf
        if self.fell:
            self.get_logger().warning(
                f'robot fell at t = {self._t:.3f} s (|psi| = {abs(self.plant.state[1]):.3f} rad '
                f'> {FALL_PITCH} rad); stopping'
            )
        self.get_logger().info(
            f'{reason}: {samples} samples, t = {self._t:.3f} s, wall {wall:.2f} s '
            f'({rate:.0f} steps/s)'
        )
        if self.exit_at_end and not self.done.done():
            self.done.set_result(0)

    # ------------------------------------------------------------------------------------
    # Lockstep.
    def _graph_ready(self) -> bool:
        """Whether observer, reference, controller (and recorder) are all in the graph."""
        if not self.wait_for_graph:
            return True
        m = 1 if self.wait_for_monitor else 0
        resolve = self.resolve_topic_name
        subs = self.count_subscribers
        pubs = self.count_publishers
        effort = resolve(topics.CONTROL_EFFORT)
        # lockstep: the sim's own subscription + the observer (+ recorder)
        effort_subs = (2 if self._lockstep else 1) + m
        return (
            subs(self._meas_pub.topic_name) >= 1 + m
            and subs(effort) >= effort_subs
            and pubs(effort) >= 1
            and subs(resolve(topics.ESTIMATED_STATE)) >= 1 + m
            and pubs(resolve(topics.ESTIMATED_STATE)) >= 1
            # reference + controller (+ recorder)
            and subs(resolve(topics.ESTIMATED_SLOPE)) >= 2 + m
            and subs(resolve(topics.REFERENCE)) >= 1 + m
            and pubs(resolve(topics.REFERENCE)) >= 1
            and subs(self._gt_pub.topic_name) >= m
            and (self._lockstep or subs(resolve(topics.WHEEL_EFFORT_COMMANDS)) >= 1)
        )

    def _on_watchdog(self) -> None:
        now = time.monotonic()
        if self._finished:
            self._watchdog.cancel()
            return
        if not self._running:
            if not self._graph_ready():
                self._ready_since = None
                self.get_logger().info(
                    'waiting for observer, reference, controller'
                    + (' and recorder' if self.wait_for_monitor else ''),
                    throttle_duration_sec=5.0,
                    throttle_time_source_type=self._steady,
                )
                return
            if self._ready_since is None:
                self._ready_since = now
            if self.wait_for_graph and now - self._ready_since < BARRIER_GRACE_S:
                return
            self.get_logger().info(f'graph connected; starting {self.mode}')
            self._running = True
            self._wall_start = now
            self._last_progress = now
            self._sample()
            if self._lockstep:
                self._publish_sample(with_clock=True)
            else:
                self._publish_sample(with_clock=False)
                self._watchdog.cancel()
                self._tick = self.create_timer(self._period, self._on_tick)
            return
        if self._priming:
            # Sample 0 again until the recorder has seen every topic of it (idempotent
            # downstream): proves that every link the recorder needs is matched.
            if now - self._last_progress > PRIMING_PERIOD_S:
                self._last_progress = now
                self._publish_sample(with_clock=True)
            return
        if now - self._last_progress > self.command_timeout:
            self.get_logger().warning(
                f'no control_effort for t = {self._t:.3f} s within {self.command_timeout:g} s; '
                'republishing the sample',
                throttle_duration_sec=5.0,
                throttle_time_source_type=self._steady,
            )
            self._last_progress = now
            self._publish_sample(with_clock=True)

    def _on_control_effort(self, msg: JointState) -> None:
        try:
            _, _, c_left, c_right = self._command_check.check(msg.effort, msg.name[:2])
        except RejectedInput as exc:
            self.health.rejected(topics.CONTROL_EFFORT, exc)
            return
        if not self._running or stamp_ns(msg.header.stamp) != self._k_ns:
            return  # before start, after the end, or a stale / duplicate command
        c_left, c_right = self._limited(c_left, c_right)
        if self._priming:
            self._first_command = (c_left, c_right)
            if not self._recorder_ready:
                return
            self._priming = False
        self._step(c_left, c_right)

    def _on_recorder_ready(self, msg: Empty) -> None:
        self._recorder_ready = True
        if self._priming and self._first_command is not None:
            self._priming = False
            self._step(*self._first_command)

    def _step(self, c_left: float, c_right: float) -> None:
        """Sample k is complete: stop, or integrate under (C_L, C_R) [N m] and publish k + 1."""
        self._last_progress = time.monotonic()
        if self._fallen():
            self.fell = True
            self._finish('fell')
            return
        if self.k + 1 >= self.n_samples:
            self._finish('end of scenario')
            return
        self.max_applied = max(self.max_applied, abs(c_left), abs(c_right))
        self.plant.advance(time_from_ns((self.k + 1) * self._step_ns) - self._t, c_left, c_right)
        self.k += 1
        self._sample()
        self._publish_sample(with_clock=True)

    # ------------------------------------------------------------------------------------
    # Realtime.
    def _on_wheel_command(self, msg: Float64MultiArray) -> None:
        try:
            data: Sequence[float] = self._command_check.check(msg.data)
        except RejectedInput as exc:
            self.health.rejected(topics.WHEEL_EFFORT_COMMANDS, exc)
            return
        self._held = self._limited(data[self._left_index], data[self._right_index])
        self._command_dog.feed(time.monotonic())
        self._hold_expired = False

    def _on_tick(self) -> None:
        if self._finished:
            return
        if self.hold_timeout > 0 and self._command_dog.expired(time.monotonic()):
            if not self._hold_expired and self._command_dog.last is not None:
                self.hold_timeouts += 1
                self.get_logger().warning(
                    f'no valid wheel_effort_commands for {self.hold_timeout:g} s; zero torque',
                    throttle_duration_sec=5.0, throttle_time_source_type=self._steady,
                )
            self._hold_expired = True
            self._held = (0.0, 0.0)
        self.max_applied = max(self.max_applied, *(abs(c) for c in self._held))
        self.plant.advance(time_from_ns((self.k + 1) * self._step_ns) - self._t, *self._held)
        self.k += 1
        self._sample()
        self._publish_sample(with_clock=False)
        if self._fallen():
            self.fell = True
            self._finish('fell')
        elif self.k + 1 >= self.n_samples:
            self._finish('end of scenario')
        if self._finished and self._tick is not None:
            self._tick.cancel()


    def _status(self) -> tuple[bytes, str, dict[str, object]]:
        values: dict[str, object] = {
            'sample': self.k,
            't_s': f'{self._t:.3f}',
            'fell': self.fell,
            'finished': self._finished,
            'commands_clamped': self._limited.count,
            'max_applied_torque_Nm': f'{self.max_applied:.6f}',
            'torque_limit_Nm': self.torque_limit,
        }
        if not self._lockstep:
            values['hold_timeouts'] = self.hold_timeouts
            values['command_age_s'] = f'{self._command_dog.age(time.monotonic()):.3f}'
            values['held_torque_Nm'] = f'{self._held[0]:.3f}, {self._held[1]:.3f}'
        if self.fell:
            return ERROR, f'robot fell at t = {self._t:.3f} s', values
        if self._running and self._hold_expired:
            return WARN, f'no valid command for > {self.hold_timeout:g} s: zero torque', values
        return OK, '', values


def main(argv: list[str] | None = None) -> int:
    """Run the simulator node; exit status 0 at the end of the run, 2 on a bad configuration."""
    return run_node(SimNode, 'twsbr_sim', argv)


if __name__ == '__main__':
    raise SystemExit(main())
