"""Observer node: ROS adapter around ``twsbr_core.observer.AdaptiveObserver`` (eq. (7)-(8)).

With ``observer.disturbance_model.*`` frequencies it runs
``twsbr_core.disturbance_observer.DisturbanceObserver`` instead (the same topics).

Subscribes ``measured_positions`` (JointState x [m], psi [rad], delta [rad]) and
``control_effort`` (JointState effort [C_psi, C_delta, C_L, C_R] [N m]); publishes, stamped
with the measurement's stamp t_k:

* ``estimated_state``: JointState [x, psi, delta], position + velocity = x-hat (SI);
* ``estimated_slope``: JointState [alpha], position = [alpha-hat] [rad], effort = [P], the
  scalar adaptation gain P of (7) (a covariance-like gain, rad^2 per unit of Y^T Y).

The observer integrates [t_{k-1}, t_k] with the torques applied over that interval, i.e. the
``control_effort`` stamped t_{k-1} (with ``control.expected_delay``: the commands as they
act, each by its stamp: the observer's command queue). With ``use_sim_time`` (lockstep) a
measurement waits for that command (buffered; at most ``command_wait_timeout`` seconds of
wall time, then the latest command is used); on wall time (realtime) the latest command
received is used. A measurement with the stamp of the previous one is a resend: the last
estimate is published again.

Safety: both inputs are validated (names, lengths, NaN/Inf, absurd magnitudes, stamps that go
backwards or jump far ahead); a rejected message is counted by reason, warned about
(throttled) and otherwise ignored, so it is a dropout. The observer integrates across
dropouts (the model runs open-loop over the gap) and flags itself *degraded* for 1 s of sample
time after a gap of more than 1.5 periods (:class:`twsbr_core.safety.DropoutMonitor`). An
estimate that comes out non-finite or beyond sane bounds is never published: the observer is
reset to its initial estimate at that measurement (counted, degraded).

Recovery: a restarted driver stamps from its own start again. A measurement stamped far back
after its stream went quiet (:class:`twsbr_common.recovery.TimeBase`) is a new time base: the
observer re-initialises from it as at its own start (counted as ``time_base_restarts``), and
``control_effort`` follows the new time base the same way. ``~/reset`` (``std_srvs/Trigger``)
resets the observer and forgets the last stamp, but refuses while the loop runs healthily
(:func:`twsbr_common.recovery.observer_reset_refusal`); ``~/force_reset`` resets it anyway
(``twsbr-reset --observer``). Status on ``/diagnostics``.
"""

from __future__ import annotations

import math
import time
from collections import deque

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from twsbr_common import topics
from twsbr_common.health import MAX_STAMP_JUMP_S, OK, WARN, NodeHealth, create_reset_service
from twsbr_common.params import declare_parameters
from twsbr_common.recovery import TimeBase, observer_reset_refusal
from twsbr_common.runtime import (
    DATA_QOS,
    declare_clock_from_stamps,
    run_node,
    set_stamp,
    stamp_ns,
    use_sim_time,
)
from twsbr_core.loop import build_observer
from twsbr_core.observer import Estimate
from twsbr_core.safety import (
    EFFORT_LIMIT,
    POSITION_LIMITS,
    RATE_LIMITS,
    SLOPE_LIMIT,
    DropoutMonitor,
    RejectedInput,
    VectorCheck,
)
from twsbr_core.timebase import time_from_ns

#: Period [s] of the steady-clock check of a measurement waiting for its command.
WAIT_CHECK_PERIOD_S = 0.1
#: |P| beyond which the adaptation gain of (7) is absurd (it starts at P(0) and decays).
GAIN_LIMIT = 1.0e6
#: Diagnostics: no measurement for this long [s, wall clock] after the first is a warning.
SILENCE_WARN_S = 1.0

#: Most measurements waiting for their command, and commands kept for pairing (lockstep).
MAX_BUFFERED = 200

#: The tunables this node uses (twsbr_core.tunables): its ROS parameters. ``rate`` sizes the
#: dropout monitor (a gap is more than 1.5 periods), so it must be the simulator's rate.
PARAMETERS = (
    'scenario', 'rate', 'control.model', 'control.law', 'observer.theta', 'observer.p0',
    'observer.output_gain', 'observer.max_substep', 'observer.initial_estimate',
    'observer.initial_alpha', 'observer.start_at_measurement',
    'observer.disturbance_model.x', 'observer.disturbance_model.psi',
    'observer.disturbance_model.delta', 'command_wait_timeout', 'diagnostics_period',
    'clock_from_stamps', 'control.expected_delay',
)


class ObserverNode(Node):
    """Adaptive observer node (see the module docstring for the topics)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('twsbr_observer', **kwargs)
        params = declare_parameters(self, PARAMETERS)
        self.scenario = params.scenario
        self.command_wait_timeout = params['command_wait_timeout']
        self.observer = build_observer(self.scenario)
        self.wait_for_command = use_sim_time(self) and self.command_wait_timeout > 0
        self._stamp_clock = declare_clock_from_stamps(self)

        self._last_ns: int | None = None  # stamp of the last processed measurement
        # Both bounded by MAX_BUFFERED, so a flood of plausible messages cannot grow them.
        self._pending: deque[tuple[int, tuple[float, float, float], float]] = deque()
        self._controls: dict[int, tuple[float, float]] = {}  # stamp -> (C_psi, C_delta)
        self._latest_control = (0.0, 0.0)
        self._latest_control_ns: int | None = None  # its stamp
        self._have_estimate = False
        self.health = NodeHealth(self, self._status)
        self._measurement_check = self.health.input(topics.MEASURED_POSITIONS, VectorCheck(
            topics.COORDINATES, 3, POSITION_LIMITS, max_jump=MAX_STAMP_JUMP_S))
        # Only C_psi, C_delta are used; the wheel names depend on the robot, so only the first
        # two names are checked.
        self._control_check = self.health.input(topics.CONTROL_EFFORT, VectorCheck(
            ('psi', 'delta'), 4, (EFFORT_LIMIT,) * 4, max_jump=MAX_STAMP_JUMP_S))
        # Bounds of what is published: x-hat, alpha-hat, P.
        self._estimate_check = VectorCheck(
            (), 8, POSITION_LIMITS + RATE_LIMITS + (SLOPE_LIMIT, GAIN_LIMIT))
        self._measurement_base = TimeBase()
        self._control_base = TimeBase()
        self.dropouts = DropoutMonitor(period=1.0 / self.scenario.control_rate)
        self.estimate_resets = 0
        self.resets = 0
        self._last_measurement_wall: float | None = None

        self._state_msg = JointState(name=list(topics.COORDINATES))
        self._slope_msg = JointState(name=list(topics.SLOPE))
        self._state_pub = self.create_publisher(JointState, topics.ESTIMATED_STATE, DATA_QOS)
        self._slope_pub = self.create_publisher(JointState, topics.ESTIMATED_SLOPE, DATA_QOS)
        self.create_subscription(
            JointState, topics.MEASURED_POSITIONS, self._on_measurement, DATA_QOS
        )
        self.create_subscription(JointState, topics.CONTROL_EFFORT, self._on_control, DATA_QOS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.wait_for_command:
            self.create_timer(WAIT_CHECK_PERIOD_S, self._on_wait_check, clock=self._steady)
        create_reset_service(self, self.reset)
        create_reset_service(self, lambda: self.reset(force=True), '~/force_reset')

    # ------------------------------------------------------------------------------------
    def _on_measurement(self, msg: JointState) -> None:
        start = time.monotonic()
        ns = stamp_ns(msg.header.stamp)
        if len(self._pending) >= MAX_BUFFERED:  # a legitimate graph has one or two waiting
            self.health.rejected(topics.MEASURED_POSITIONS, self._measurement_check.reject(
                'queue_full', f'{MAX_BUFFERED} samples already wait for their commands'))
            return
        t = time_from_ns(ns)
        try:
            # Equal stamps pass: a resend (lockstep republishes a sample) is answered below.
            (x, psi, delta), restarted = self._measurement_base.admit(
                t, start,
                lambda new: self._measurement_check.check(
                    msg.position, msg.name, t, allow_repeat=True, new_time_base=new),
            )
        except RejectedInput as exc:
            self.health.rejected(topics.MEASURED_POSITIONS, exc)
            return
        if restarted:
            before = time_from_ns(self._last_ns or 0)
            self.get_logger().warning(
                f'measurement stamped t = {t:.3f} s after t = {before:.3f} s and a silence: '
                'a restarted driver; re-initialising from it '
                f'({self._measurement_base.restarts} so far)'
            )
            self._start_over()
            # The new time base starts at this stamp: the next measurement is checked against
            # it (forgetting it would let a garbage stamp years ahead through as a "first" one,
            # and the observer would then integrate those years).
            self._measurement_check.reset(t)
        self._last_measurement_wall = start
        if self._last_ns is not None and ns <= self._last_ns:
            if ns == self._last_ns and self._have_estimate:
                self._publish()  # resend of the last sample: idempotent
            return
        if any(p[0] == ns for p in self._pending):
            return  # resend of a sample still waiting for its command
        self._pending.append((ns, (x, psi, delta), start))
        self._process()

    def _on_control(self, msg: JointState) -> None:
        ns = stamp_ns(msg.header.stamp)
        t = time_from_ns(ns)
        try:
            (c_psi, c_delta, _, _), _ = self._control_base.admit(
                t, time.monotonic(),
                lambda new: self._control_check.check(
                    msg.effort, msg.name[:2], t, allow_repeat=True, new_time_base=new),
            )
        except RejectedInput as exc:
            self.health.rejected(topics.CONTROL_EFFORT, exc)
            return
        control = (c_psi, c_delta)
        self._latest_control = control
        self._latest_control_ns = ns
        if self._last_ns is None or ns >= self._last_ns:
            self._controls[ns] = control
            if len(self._controls) > MAX_BUFFERED:  # commands for samples never measured
                del self._controls[min(self._controls)]
        if self._pending:
            self._process()

    def _on_wait_check(self) -> None:
        if not self._pending:
            return
        waited = time.monotonic() - self._pending[0][2]
        if waited > self.command_wait_timeout:
            self.get_logger().warning(
                f'no control_effort for t = {time_from_ns(self._last_ns or 0):.3f} s after '
                f'{waited:.1f} s; using the latest command',
                throttle_duration_sec=5.0,
                throttle_time_source_type=self._steady,
            )
            self._process(force=True)

    def _process(self, *, force: bool = False) -> None:
        """Feed buffered measurements to the observer, in order, as their inputs are known."""
        while self._pending:
            ns, y, _ = self._pending[0]
            control_ns = self._last_ns  # the command of the previous sample
            if self._last_ns is None:
                control = self._latest_control  # first sample: only sets the time origin
            elif self.wait_for_command and not force:
                found = self._controls.get(self._last_ns)
                if found is None:
                    return  # wait for the command of the previous sample
                control = found
            elif self._last_ns in self._controls:
                control = self._controls[self._last_ns]
            else:
                control, control_ns = self._latest_control, self._latest_control_ns
            force = False
            _, _, received = self._pending.popleft()
            estimate = self._update(ns, y, control, control_ns)
            if estimate is None:
                continue
            self.dropouts.observe(time_from_ns(ns))
            self._last_ns = ns
            self._stamp_clock.set(ns)
            for stale in [s for s in self._controls if s < ns]:
                del self._controls[stale]
            self._fill(ns, estimate)
            self._publish()
            self.health.latency.add(time.monotonic() - received)

    def _update(
        self, ns: int, y: tuple[float, float, float], control: tuple[float, float],
        control_ns: int | None = None,
    ) -> Estimate | None:
        """observer.update (``control`` stamped ``control_ns``, for its command queue), with
        the estimate checked against sane bounds.

        An estimate out of bounds (or an update that fails) resets the observer, which then
        starts again from its initial estimate at this measurement; None if even that fails.
        """
        t = time_from_ns(ns)
        control_time = None if control_ns is None else time_from_ns(control_ns)
        try:
            estimate = self.observer.update(t, y, control, control_time)
            self._check_estimate(estimate)
            return estimate
        except (ValueError, ArithmeticError) as exc:  # RejectedInput is a ValueError
            self.estimate_resets += 1
            self.dropouts.flag(t)
            self.get_logger().warning(
                f'estimate at t = {t:.3f} s out of bounds or failed ({exc}); '
                'resetting the observer to its initial estimate',
                throttle_duration_sec=5.0,
                throttle_time_source_type=self._steady,
            )
        self.observer.reset()
        try:
            estimate = self.observer.update(t, y, control)  # the first sample again
            self._check_estimate(estimate)
            return estimate
        except (ValueError, ArithmeticError):
            self.observer.reset()
            return None

    def _check_estimate(self, estimate: Estimate) -> None:
        """Raise RejectedInput unless x-hat, alpha-hat and P are finite and within bounds."""
        gain = estimate.adaptation_gain
        if math.isnan(gain):
            gain = 0.0  # the linear baseline observer has no adaptation gain (NaN by design)
        self._estimate_check.check((*estimate.state, estimate.alpha, gain))

    def reset(self, *, force: bool = False) -> tuple[bool, str]:
        """``~/reset``: back to the initial estimate; the next measurement starts over.

        Refused while the loop runs healthily unless ``force`` (``~/force_reset``).
        """
        last = self._last_measurement_wall
        age = None if last is None else time.monotonic() - last
        refusal = observer_reset_refusal(age, self._have_estimate, self.dropouts.degraded)
        if refusal is not None and not force:
            return False, refusal
        self._start_over()
        self._measurement_base.reset()
        self.resets += 1
        return True, 'observer reset to its initial estimate'

    def _start_over(self) -> None:
        """Initial estimate, no stamps, no commands: the next measurement is a first one."""
        self.observer.reset()
        self._last_ns = None
        self._pending.clear()
        self._controls.clear()
        self._latest_control = (0.0, 0.0)
        self._have_estimate = False
        for check in (self._measurement_check, self._control_check):
            check.reset()
        self._control_base.reset()
        self.dropouts.reset()

    def _status(self) -> tuple[bytes, str, dict[str, object]]:
        values: dict[str, object] = {
            'degraded': self.dropouts.degraded,
            'dropouts': self.dropouts.gaps,
            'missing_samples': self.dropouts.missing,
            'estimate_resets': self.estimate_resets,
            'resets': self.resets,
            'time_base_restarts': self._measurement_base.restarts,
            'pending_measurements': len(self._pending),
        }
        last = self._last_measurement_wall
        if last is not None and time.monotonic() - last > SILENCE_WARN_S:
            return WARN, f'no measurement for {time.monotonic() - last:.1f} s', values
        if self.dropouts.degraded:
            return WARN, (f'degraded: {self.dropouts.missing} samples missing in '
                          f'{self.dropouts.gaps} dropouts so far'), values
        return OK, '', values

    def _fill(self, ns: int, estimate: Estimate) -> None:
        set_stamp(self._state_msg.header.stamp, ns)
        set_stamp(self._slope_msg.header.stamp, ns)
        self._state_msg.position = estimate.state[:3]
        self._state_msg.velocity = estimate.state[3:]
        self._slope_msg.position = [estimate.alpha]
        self._slope_msg.effort = [estimate.adaptation_gain]
        self._have_estimate = True

    def _publish(self) -> None:
        # Slope first: the reference node waits for it, the controller for both.
        self._slope_pub.publish(self._slope_msg)
        self._state_pub.publish(self._state_msg)


def main(argv: list[str] | None = None) -> int:
    """Run the observer node; exit status 2 on a bad configuration."""
    return run_node(ObserverNode, 'twsbr_observer', argv)


if __name__ == '__main__':
    raise SystemExit(main())
