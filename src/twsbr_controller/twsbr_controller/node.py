"""Controller node: ROS adapter around the law of ``twsbr_core.loop.build_controller``.

Subscribes ``estimated_state`` (JointState x-hat), ``estimated_slope`` (alpha-hat, used by
F-tilde / G-tilde of the law) and ``reference`` (JointTrajectory); for each stamp t_k for which
all three have arrived it computes the torques and publishes, stamped t_k:

* ``wheel_effort_commands``: std_msgs/Float64MultiArray, data = wheel torques [N m] in the
  order of ``wheel_joints`` (the layout of ros2_control's JointGroupEffortController, so it can
  be remapped to ``/<controller>/commands``);
* ``sliding_variables``: JointState [s_0, s_1(, s_2)], position = the sliding variables;
* ``control_effort``: JointState [psi, delta, <left>, <right>], effort = [C_psi, C_delta,
  C_L, C_R] [N m] as applied (after the per-wheel limit). In lockstep it is what advances
  the simulator.

Order on the wire: ``wheel_effort_commands`` (what a real-time plant applies), then
``control_effort`` (what advances the lockstep simulator), then ``sliding_variables``
(diagnostics), so the next sample starts as early as possible.

Safety (:class:`twsbr_core.safety.TorqueSupervisor`): every input is validated (names,
lengths, NaN/Inf, absurd magnitudes, stamps that go backwards or jump far ahead); a rejected
message is counted by reason and warned about (throttled), never raised. A fault latches, and
the node commands zero torque, when

* the estimate is stale: consecutive control samples more than ``estimate_timeout`` apart
  in sample time (both modes), or, on wall time (realtime) only, no control sample for
  ``estimate_timeout`` wall seconds once the samples have advanced past the first one (a
  priming driver repeats its sample 0 and holds its plant meanwhile; in lockstep the wall
  clock says nothing about the data, so that check is off);
* an estimate is invalid (non-finite or absurd ``estimated_state`` / ``estimated_slope``);
* the robot has fallen: |psi-hat| > ``fall_pitch``.

While latched, every control sample gets zero torque (in lockstep that still advances the
simulator) and on wall time zero is re-sent every 50 ms during an outage. Only
``~/reset`` (``std_srvs/Trigger``) clears it; it refuses while the last estimate says the
robot is down, and the stale checks re-arm with the next control sample. The per-wheel
``control.torque_limit`` is applied to every command (and a non-finite torque becomes a fault
and zero). Status on ``/diagnostics``; with ``control.law: mpc`` also the MPC's solve time
(p50 / p99 / max over the samples since the last status) and its fallbacks to the LQR command
(a failed solve; on wall time, a solve longer than ``mpc_time_budget``).

Recovery: an input stamped far back after a silence of its stream is a restarted driver's new
time base (:class:`twsbr_common.recovery.TimeBase`): the controller drops what it paired from
the old one, starts over from the new stamps (counted as ``time_base_restarts``) and clears a
latched ``stale_estimate`` (the silence of the restart itself); any other fault stays latched.

Start-up (:mod:`twsbr_controller.controller_node`, the process): on wall time the law's
kernels run as plain Python, the same code as compiled (:mod:`twsbr_core.compilation`), at
about 0.1 ms of CPU per sample, so that a restarted controller commands within 1 s; in
lockstep, or in a process that has them compiled already (composed nodes), they are compiled.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from twsbr_common import topics
from twsbr_common.health import (
    ERROR,
    MAX_STAMP_JUMP_S,
    OK,
    NodeHealth,
    create_reset_service,
)
from twsbr_common.params import declare_parameters
from twsbr_common.recovery import TimeBase
from twsbr_common.runtime import (
    DATA_QOS,
    declare_clock_from_stamps,
    set_stamp,
    stamp_ns,
    use_sim_time,
)
from twsbr_core import kernels
from twsbr_core.control import Command, zero_command
from twsbr_core.loop import build_controller
from twsbr_core.reference import ReferenceSample
from twsbr_core.safety import (
    ACCELERATION_LIMITS,
    POSITION_LIMITS,
    RATE_LIMITS,
    SLOPE_LIMIT,
    RejectedInput,
    TorqueSupervisor,
    VectorCheck,
    clamp_torques,
)
from twsbr_core.timebase import time_from_ns

from .design_cache import with_designs

#: Period [s] of the steady-clock estimate watchdog (realtime); while a fault is latched
#: and no sample arrives, zero torque is re-sent at this period.
WATCHDOG_PERIOD_S = 0.05
#: Rejection reasons of an estimate that mean the observer is broken (a latched fault), as
#: opposed to a malformed or out-of-order message (rejected and counted only).
INVALID_ESTIMATE_REASONS = ('non_finite', 'magnitude')


#: The tunables this node uses (twsbr_core.tunables): its ROS parameters.
PARAMETERS = (
    'scenario', 'control.law', 'control.model', 'control.k', 'control.epsilon', 'control.beta',
    'control.lambda', 'control.sliding_poles', 'control.torque_limit', 'control.mpc_horizon',
    'wheel_joints', 'estimate_timeout', 'fall_pitch', 'mpc_time_budget', 'diagnostics_period',
    'clock_from_stamps', 'control.allocation', 'control.lean_fraction', 'control.lean_max',
    'control.speed_max', 'control.saturation_margin', 'control.gain_floor',
    'control.expected_delay',
)

#: Unpaired inputs kept per stream (by stamp); older ones are dropped, so a stream that
#: stops pairing (e.g. the reference node died) cannot grow memory without bound.
MAX_UNPAIRED = 200


def _store(buffer: dict[int, Any], ns: int, value: Any) -> None:
    buffer[ns] = value
    if len(buffer) > MAX_UNPAIRED:
        del buffer[min(buffer)]


class ControllerNode(Node):
    """Sliding-mode controller node (see the module docstring for the topics)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('twsbr_controller', **kwargs)
        params = declare_parameters(self, PARAMETERS)
        self.wheel_joints = list(params['wheel_joints'])
        self.estimate_timeout = params['estimate_timeout']
        self.fall_pitch = params['fall_pitch']
        self._left_index, self._right_index = topics.wheel_order(self.wheel_joints)
        self.scenario = params.scenario
        self._stamp_clock = declare_clock_from_stamps(self)
        self._wall_time = not use_sim_time(self)
        if not self._wall_time:  # lockstep: compiled, as the offline run it must equal
            kernels.compile_kernels()
        # A restart reads the law's design back instead of importing scipy.signal again.
        # Before the subscriptions: inputs queued while the law is built would be answered
        # with commands for samples already past.
        self.controller = with_designs(lambda: build_controller(self.scenario))
        self.torque_limit = self.scenario.controller.torque_limit
        if self._wall_time and hasattr(self.controller, 'time_budget'):
            # The MPC's overrun fallback acts on wall time only (lockstep stays deterministic).
            budget = params['mpc_time_budget']
            budget = 0.5 / self.scenario.control_rate if budget is None else budget
            self.controller.time_budget = budget if budget > 0 else None
        self.supervisor = TorqueSupervisor(self.estimate_timeout, self.fall_pitch)
        self.health = NodeHealth(self, self._status)
        self._state_check = self.health.input(topics.ESTIMATED_STATE, VectorCheck(
            topics.COORDINATES, 6, POSITION_LIMITS + RATE_LIMITS, max_jump=MAX_STAMP_JUMP_S))
        self._slope_check = self.health.input(topics.ESTIMATED_SLOPE, VectorCheck(
            topics.SLOPE, 1, (SLOPE_LIMIT,), max_jump=MAX_STAMP_JUMP_S))
        self._reference_check = self.health.input(topics.REFERENCE, VectorCheck(
            topics.COORDINATES, 9, POSITION_LIMITS + RATE_LIMITS + ACCELERATION_LIMITS,
            max_jump=MAX_STAMP_JUMP_S))
        self._state_base = TimeBase()
        self._slope_base = TimeBase()
        self._reference_base = TimeBase()
        self.time_base_restarts = 0
        self._warned_trips = 0  # latch trips already logged
        self.zero_commands = 0  # control samples answered with zero torque (fault latched)
        self.saturated = 0  # control samples at the torque limit
        self._n_sliding = 2

        self._states: dict[int, tuple[float, ...]] = {}
        self._alphas: dict[int, float] = {}
        self._references: dict[int, ReferenceSample] = {}
        self._last_ns = -1  # stamp of the last computed sample

        self._effort_msg = JointState(name=['psi', 'delta', *self._wheel_names()])
        self._wheel_msg = Float64MultiArray()
        self._sliding_msg = JointState()
        self._wheel_pub = self.create_publisher(
            Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS, DATA_QOS
        )
        self._sliding_pub = self.create_publisher(JointState, topics.SLIDING_VARIABLES, DATA_QOS)
        self._effort_pub = self.create_publisher(JointState, topics.CONTROL_EFFORT, DATA_QOS)
        self.create_subscription(JointState, topics.ESTIMATED_STATE, self._on_state, DATA_QOS)
        self.create_subscription(JointState, topics.ESTIMATED_SLOPE, self._on_slope, DATA_QOS)
        self.create_subscription(JointTrajectory, topics.REFERENCE, self._on_reference, DATA_QOS)
        self._last_publish_wall = time.monotonic()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self._wall_time:
            self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog, clock=self._steady)
        create_reset_service(self, self.reset)

    def _wheel_names(self) -> list[str]:
        """[left joint, right joint] (the control_effort order)."""
        return [self.wheel_joints[self._left_index], self.wheel_joints[self._right_index]]

    # ------------------------------------------------------------------------------------
    def _on_state(self, msg: JointState) -> None:
        start = time.monotonic()
        ns = stamp_ns(msg.header.stamp)
        t = time_from_ns(ns)
        try:
            values = self._admit(self._state_base, ns, start, lambda new: (
                self._state_check.check_parts(
                    (msg.position, msg.velocity), (3, 3), msg.name, t, allow_repeat=True,
                    new_time_base=new)))
        except RejectedInput as exc:
            self._rejected(topics.ESTIMATED_STATE, exc)
            return
        if ns >= self._last_ns:
            _store(self._states, ns, values)
            self._try_compute(ns, start)

    def _on_slope(self, msg: JointState) -> None:
        start = time.monotonic()
        ns = stamp_ns(msg.header.stamp)
        t = time_from_ns(ns)
        try:
            (alpha,) = self._admit(self._slope_base, ns, start, lambda new: (
                self._slope_check.check(
                    msg.position, msg.name, t, allow_repeat=True, new_time_base=new)))
        except RejectedInput as exc:
            self._rejected(topics.ESTIMATED_SLOPE, exc)
            return
        if ns >= self._last_ns:
            _store(self._alphas, ns, alpha)
            self._try_compute(ns, start)

    def _on_reference(self, msg: JointTrajectory) -> None:
        start = time.monotonic()
        ns = stamp_ns(msg.header.stamp)
        check = self._reference_check
        try:
            if len(msg.points) != 1:
                raise check.reject('length', f'expected 1 trajectory point, got {len(msg.points)}')
            pt = msg.points[0]
            p0, p1, p2, v0, v1, v2, a0, a1, a2 = self._admit(
                self._reference_base, ns, start, lambda new: check.check_parts(
                    (pt.positions, pt.velocities, pt.accelerations), (3, 3, 3),
                    msg.joint_names, time_from_ns(ns), allow_repeat=True, new_time_base=new))
        except RejectedInput as exc:
            self._rejected(topics.REFERENCE, exc)
            return
        if ns >= self._last_ns:
            _store(self._references, ns, ReferenceSample(
                time_from_ns(ns), (p0, v0, a0), (p1, v1, a1), (p2, v2, a2)
            ))
            self._try_compute(ns, start)

    def _admit(self, base: TimeBase, ns: int, now: float, check: Any) -> tuple[float, ...]:
        """``check(new_time_base)`` through the stream's :class:`TimeBase`; the first input of
        a new time base behind the last computed sample starts the controller over."""
        values, new = base.admit(time_from_ns(ns), now, check)
        if new and ns < self._last_ns:
            self._follow_new_time_base(ns)
        return values

    def _follow_new_time_base(self, ns: int) -> None:
        """A restarted driver: forget the old time base, clear a stale-estimate fault."""
        self.time_base_restarts += 1
        previous = time_from_ns(self._last_ns)
        for buffer in (self._states, self._alphas, self._references):
            buffer.clear()
        self._last_ns = -1
        latched = self.supervisor.latch.reason
        if latched in (None, 'stale_estimate'):
            # The silence was the restart itself; the stale checks re-arm with the next sample.
            _, outcome = self.supervisor.reset(time.monotonic())
        else:
            outcome = f'fault {latched} stays latched until ~/reset'
        self.get_logger().warning(
            f'input stamped t = {time_from_ns(ns):.3f} s after t = {previous:.3f} s and a '
            f'silence: a restarted driver; starting over on its time base ({outcome})'
        )

    def _rejected(self, topic: str, exc: RejectedInput) -> None:
        """Count and warn; a non-finite or absurd estimate also latches the fault."""
        self.health.rejected(topic, exc)
        estimate = topic in (topics.ESTIMATED_STATE, topics.ESTIMATED_SLOPE)
        if estimate and exc.reason in INVALID_ESTIMATE_REASONS:
            tripped = not self.supervisor.latch.active
            self.supervisor.invalid()
            if tripped:
                self._fault_warning()
                self._publish_zero_wheels()

    def _try_compute(self, ns: int, start: float) -> None:
        state = self._states.get(ns)
        alpha = self._alphas.get(ns)
        ref = self._references.get(ns)
        if state is None or alpha is None or ref is None:
            return
        self._last_ns = ns
        self._stamp_clock.set(ns)
        for buffer in (self._states, self._alphas, self._references):
            for stale in [s for s in buffer if s <= ns]:
                del buffer[stale]
        command = None
        if self.supervisor.on_sample(time_from_ns(ns), state[1], time.monotonic()):
            try:
                command = self.controller.compute(state, alpha, ref)
            except (ValueError, ArithmeticError) as exc:
                self.get_logger().error(f'control law failed: {exc}', throttle_duration_sec=5.0)
                self.supervisor.latch.trip('control_error')
        if command is not None:
            self._n_sliding = len(command.sliding)
            self._publish(ns, command)
        else:
            self._fault_warning()
            self.zero_commands += 1
            self._publish(ns, zero_command(self._n_sliding))
        self.health.latency.add(time.monotonic() - start)

    def _publish(self, ns: int, command: Command) -> None:
        c_left, c_right, changed = clamp_torques(command.c_left, command.c_right,
                                                 self.torque_limit)
        if changed:  # the law limits already: only a non-finite torque gets here
            self.supervisor.latch.trip('invalid_command')
            self._fault_warning()
            command = zero_command(len(command.sliding))
            c_left, c_right = command.c_left, command.c_right
        if command.saturated:
            self.saturated += 1
        wheels = [0.0, 0.0]
        wheels[self._left_index] = c_left
        wheels[self._right_index] = c_right
        self._wheel_msg.data = wheels
        self._wheel_pub.publish(self._wheel_msg)  # the actuation path in realtime
        effort = self._effort_msg
        set_stamp(effort.header.stamp, ns)
        effort.effort = [command.c_psi, command.c_delta, command.c_left, command.c_right]
        self._effort_pub.publish(effort)  # advances the lockstep simulator
        sliding = self._sliding_msg
        if len(sliding.name) != len(command.sliding):
            sliding.name = [f's_{i}' for i in range(len(command.sliding))]
        set_stamp(sliding.header.stamp, ns)
        sliding.position = command.sliding
        self._sliding_pub.publish(sliding)
        self._last_publish_wall = time.monotonic()

    def _publish_zero_wheels(self) -> None:
        """Zero wheel torque on the actuation path (no stamp: no sample to answer)."""
        self._wheel_msg.data = [0.0, 0.0]
        self._wheel_pub.publish(self._wheel_msg)
        self._last_publish_wall = time.monotonic()

    def _fault_warning(self) -> None:
        latch = self.supervisor.latch
        text = f'fault latched ({latch.reason}): commanding zero wheel torque until ~/reset'
        if latch.count != self._warned_trips:  # each trip once, then throttled reminders
            self._warned_trips = latch.count
            self.get_logger().warning(f'{text} (trip {latch.count})')
            return
        self.get_logger().warning(text, throttle_duration_sec=5.0,
                                  throttle_time_source_type=self._steady)

    def _on_watchdog(self) -> None:
        """Wall time only: latch on a stale estimate; keep zero on the wire while latched."""
        now = time.monotonic()
        if self.supervisor.check_clock(now):
            self.get_logger().warning(
                f'no control sample for {self.supervisor.stale_for(now):.3f} s '
                f'(> estimate_timeout {self.estimate_timeout:g} s)',
                throttle_duration_sec=5.0,
                throttle_time_source_type=self._steady,
            )
            self._fault_warning()
        if self.supervisor.latch.active and now - self._last_publish_wall >= WATCHDOG_PERIOD_S:
            self._publish_zero_wheels()

    def reset(self) -> tuple[bool, str]:
        """``~/reset``: clear the latched fault and start pairing afresh (any next stamp).

        Pairing and stamp order start afresh even when the reset is refused (robot down):
        after a restarted simulator its stamps begin again at 0, and the new estimates must
        get through to show that the robot is up, or no reset could ever succeed.
        """
        ok, message = self.supervisor.reset(time.monotonic())
        for buffer in (self._states, self._alphas, self._references):
            buffer.clear()
        for check in (self._state_check, self._slope_check, self._reference_check):
            check.reset()
        self._last_ns = -1
        return ok, message

    def _status(self) -> tuple[bytes, str, dict[str, object]]:
        latch = self.supervisor.latch
        values: dict[str, object] = {
            'fault': latch.reason or 'none',
            'fault_trips': latch.count,
            'zero_torque_samples': self.zero_commands,
            'saturated_samples': self.saturated,
            'time_base_restarts': self.time_base_restarts,
            'torque_limit_Nm': self.torque_limit,
            'kernels': 'compiled' if kernels.compiled() else 'plain Python',
            'last_sample_age_s': f'{self.supervisor.stale_for(time.monotonic()):.3f}',
        }
        if hasattr(self.controller, 'diagnostics'):  # a law's own counters (MPC solve times)
            values.update(self.controller.diagnostics())
        if latch.active:
            return ERROR, f'fault latched: {latch.reason}; zero torque until ~/reset', values
        return OK, '', values
