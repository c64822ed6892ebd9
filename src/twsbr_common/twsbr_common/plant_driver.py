"""Base of the plant nodes: start-up barrier, primed start, watchdog, hold timeout, finish.

A plant node (``twsbr_sim``, the MuJoCo plant) derives from :class:`PlantDriver`, declares its
parameters, builds its plant and messages, then calls :meth:`PlantDriver.init_driver`. The
base runs :class:`~twsbr_common.driver_logic.DriverLogic` (the ROS-free decisions) on ROS:

* a steady-clock watchdog (``WATCHDOG_PERIOD_S``) for the start-up barrier (the node's
  :meth:`graph_links` all hold for the grace period), the republication of sample 0 while
  priming, and the lockstep command timeout;
* lockstep: ``/clock`` = t_k before each sample, and the step under the command for sample k;
  stamped commands arrive on ``control_effort`` (checked here), unstamped ones through
  :meth:`command_received`;
* real time: ``control_effort`` stamped t_0 is the answer of the primed round trip (the
  subscription is dropped once running); then a wall-clock timer at the sample rate
  integrates under the latest command (zero-order hold; zero after ``hold_timeout`` without
  one, when set);
* ``recorder_ready`` (``wait_for_monitor``) in both modes;
* ``ground_truth/effort`` (JointState of the two wheel joints, effort = [C_L, C_R] [N m]) for
  each integrated step [t_k, t_{k+1}], stamped t_k: what the plant really got;
* the end: scenario duration or a fall (``fallen``), logged; ``done`` completes with 0 when
  ``exit_at_end``.

Subclasses provide :meth:`measure` (fill the outgoing messages for sample ``k``),
:meth:`publish_measurement`, :meth:`integrate`, :meth:`fallen`, :meth:`pitch`,
:meth:`graph_links` and, when their commands are not wheel torques, :meth:`wheel_torques`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty

from twsbr_core.loop import FALL_PITCH
from twsbr_core.safety import EFFORT_LIMIT, RejectedInput, VectorCheck, Watchdog
from twsbr_core.timebase import time_from_ns

from . import topics
from .driver_logic import BARRIER_GRACE_S, Do, DriverLogic, DriverRules, Phase, missing_text
from .health import NodeHealth
from .qos import CLOCK_QOS, DATA_QOS, LATCHED_QOS
from .runtime import publish_if_heard, set_stamp, stamp_ns

MODES = ('lockstep', 'realtime')
#: Period [s] of the steady-clock watchdog (start-up barrier, priming, command timeout).
WATCHDOG_PERIOD_S = 0.05
#: Seconds between two repetitions of a start-up or stall message.
LOG_PERIOD_S = 5.0

Command = tuple[float, float]


@dataclass(frozen=True)
class DriverSettings:
    """The parameters of a plant driver (declared by the node itself).

    Attributes:
        mode: ``lockstep`` or ``realtime``.
        step_ns: sample period [ns].
        n_samples: samples of the run (t_0 ... t_{n-1}).
        exit_at_end: complete ``done`` at the end of the run or on a fall.
        command_timeout: [s, wall] lockstep: republish (stamped) / report (unstamped) a sample
            without a command for this long.
        wait_for_graph: start-up barrier on :meth:`PlantDriver.graph_links` and, in real time,
            the primed round trip; False starts at once (the plant alone, open loop).
        wait_for_monitor: also wait for ``recorder_ready``.
        stamped_commands: lockstep commands are ``control_effort`` (stamped) rather than
            unstamped commands given to :meth:`PlantDriver.command_received`.
        wheel_joints: (left, right) joint names of ``ground_truth/effort``.
        hold_timeout: [s, wall] real time: zero torque after this long without a command
            (0 = hold the last one forever).
        grace: [s] how long the graph must be ready before sample 0.
    """

    mode: str
    step_ns: int
    n_samples: int
    exit_at_end: bool
    command_timeout: float
    wait_for_graph: bool
    wait_for_monitor: bool
    stamped_commands: bool
    wheel_joints: tuple[str, str]
    hold_timeout: float = 0.0
    grace: float = BARRIER_GRACE_S

    def rules(self) -> DriverRules:
        return DriverRules(
            lockstep=self.mode == 'lockstep',
            stamped_commands=self.stamped_commands,
            wait_for_answer=self.wait_for_graph,
            wait_for_recorder=self.wait_for_monitor,
            command_timeout=self.command_timeout,
            grace=self.grace,
        )


class PlantDriver(Node):
    """Base of the plant nodes (see the module docstring)."""

    # -- what subclasses provide ------------------------------------------------------------
    def measure(self) -> None:
        """Fill the outgoing messages with sample ``self.k`` at ``self.t`` (stamp ``k_ns``)."""
        raise NotImplementedError

    def publish_measurement(self) -> None:
        """Publish the messages of the current sample (after ``/clock`` in lockstep)."""
        raise NotImplementedError

    def integrate(self, t: float, dt: float, command: Command) -> None:
        """Integrate the plant over [t, t + dt] [s] under ``command``."""
        raise NotImplementedError

    def fallen(self) -> bool:
        """Whether the current sample ends the run as a fall."""
        raise NotImplementedError

    def pitch(self) -> float:
        """psi [rad] of the current sample (for the log)."""
        raise NotImplementedError

    def graph_links(self) -> list[tuple[str, bool]]:
        """(what, present) for every endpoint of the loop the barrier waits for."""
        raise NotImplementedError

    def loop_links(self, recorders: int) -> list[tuple[str, bool]]:
        """The part of :meth:`graph_links` every plant shares: the controller's
        ``control_effort`` and the observer -> reference -> controller links; ``recorders``
        (0 or 1) more subscribers of each topic, and of ``ground_truth/state``."""
        subs, pubs, resolve = self.count_subscribers, self.count_publishers, self.resolve_topic_name
        m = recorders
        est = resolve(topics.ESTIMATED_STATE)
        ref = resolve(topics.REFERENCE)
        return [
            ('the controller (publisher of control_effort)',
             pubs(resolve(topics.CONTROL_EFFORT)) >= 1),
            ('the observer (publisher of estimated_state)', pubs(est) >= 1),
            ('the controller (subscriber of estimated_state)', subs(est) >= 1 + m),
            ('the reference or the controller (subscriber of estimated_slope)',
             subs(resolve(topics.ESTIMATED_SLOPE)) >= 2 + m),
            ('the reference (publisher of reference)', pubs(ref) >= 1),
            ('the controller (subscriber of reference)', subs(ref) >= 1 + m),
            ('a recorder (subscriber of ground_truth/state)',
             subs(resolve(topics.GROUND_TRUTH_STATE)) >= m),
        ]

    def wheel_torques(self, command: Command) -> Command:
        """(C_L, C_R) [N m] of a command (commands are wheel torques unless overridden)."""
        return command

    def limit_command(self, c_left: float, c_right: float) -> Command:
        """A stamped lockstep command's (C_L, C_R) as applied (e.g. clamped)."""
        return c_left, c_right

    # -- set-up -----------------------------------------------------------------------------
    def init_driver(self, settings: DriverSettings, health: NodeHealth | None = None) -> None:
        """Create the driver's publishers, subscriptions and watchdog (end of the node's
        constructor). ``health`` registers the ``control_effort`` check (counted rejections);
        without it rejections are only logged."""
        if settings.mode not in MODES:
            raise ValueError(f"parameter 'mode' must be one of {MODES}, got {settings.mode!r}")
        self.settings = settings
        self.logic = DriverLogic(settings.rules())
        self.lockstep = settings.mode == 'lockstep'
        self.step_ns = settings.step_ns
        self.period = time_from_ns(settings.step_ns)
        self.n_samples = settings.n_samples
        self.done: Future = Future()
        self.k = 0
        self.k_ns = 0
        self.t = 0.0
        self.fell = False
        self.finished = False
        self.max_applied = 0.0  # largest |C_L|, |C_R| [N m] the plant was integrated with
        self.held: Command = (0.0, 0.0)  # real time: zero-order hold
        self.hold_timeouts = 0  # real time: outages after which the torque went to zero
        self.hold_expired = False
        self.command_dog = Watchdog(settings.hold_timeout)
        self._wall_start = 0.0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._health = health
        self._effort_check = VectorCheck(('psi', 'delta'), 4, (EFFORT_LIMIT,) * 4)
        if health is not None:
            self._effort_check = health.input(topics.CONTROL_EFFORT, self._effort_check)

        self._clock_msg = ClockMsg()
        self._effort_msg = JointState(name=list(settings.wheel_joints))
        self._effort_pub = self.create_publisher(JointState, topics.GROUND_TRUTH_EFFORT,
                                                 DATA_QOS)
        if self.lockstep:
            self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, CLOCK_QOS)
        self._answer_sub = None
        if (self.lockstep and settings.stamped_commands) or (
                not self.lockstep and settings.wait_for_graph):
            self._answer_sub = self.create_subscription(
                JointState, topics.CONTROL_EFFORT, self._on_control_effort, DATA_QOS)
        if settings.wait_for_monitor:
            self.create_subscription(Empty, topics.RECORDER_READY, self._on_recorder_ready,
                                     LATCHED_QOS)
        self._tick = None
        self._watchdog = self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog,
                                           clock=self._steady)

    # -- inputs -----------------------------------------------------------------------------
    def command_received(self, command: Command) -> None:
        """An unstamped command (real time: wheel torques to hold; lockstep: the next one)."""
        now = time.monotonic()
        if not self.lockstep and self.logic.phase is not Phase.FINISHED:
            self.held = command
            self.command_dog.feed(now)
            self.hold_expired = False
        self._act(self.logic.on_command(now, command, None, self.k_ns))

    def _on_control_effort(self, msg: JointState) -> None:
        try:
            _, _, c_left, c_right = self._effort_check.check(msg.effort, msg.name[:2])
        except RejectedInput as exc:
            self._rejected(topics.CONTROL_EFFORT, exc)
            return
        now = time.monotonic()
        ns = stamp_ns(msg.header.stamp)
        if not self.lockstep:
            self._act(self.logic.on_answer(now, ns, self.k_ns))
            return
        if not self.logic.accepts(ns, self.k_ns):
            return  # before start, after the end, or a stale / duplicate command
        command = self.limit_command(c_left, c_right)
        self._act(self.logic.on_command(now, command, ns, self.k_ns))

    def _on_recorder_ready(self, msg: Empty) -> None:
        self._act(self.logic.on_recorder_ready(time.monotonic()))

    def _rejected(self, topic: str, exc: RejectedInput) -> None:
        if self._health is not None:
            self._health.rejected(topic, exc)
        else:
            self.get_logger().warning(f'{topic} rejected ({exc.reason}): {exc}',
                                      throttle_duration_sec=LOG_PERIOD_S,
                                      throttle_time_source_type=self._steady)

    # -- decisions --------------------------------------------------------------------------
    def _on_watchdog(self) -> None:
        logic = self.logic
        if logic.phase is Phase.FINISHED:
            self._watchdog.cancel()
            return
        ready = True
        if logic.phase is Phase.WAITING:
            missing = [what for what, present in self.graph_links() if not present]
            ready = not missing
            if missing:
                self._log_waiting('waiting for ' + missing_text(missing))
        do = logic.on_watchdog(time.monotonic(), ready)
        if do is Do.NOTHING and logic.phase is Phase.PRIMING:
            self._log_waiting('sample 0 published (plant held, zero torque); waiting for '
                              + ', '.join(logic.waiting_for()))
        self._act(do)

    def _log_waiting(self, text: str) -> None:
        self.get_logger().info(text, throttle_duration_sec=LOG_PERIOD_S,
                               throttle_time_source_type=self._steady)

    def _act(self, do: Do) -> None:
        actions: dict[Do, Callable[[], None]] = {
            Do.PUBLISH_FIRST: self._publish_first,
            Do.RESEND: self._publish_sample,
            Do.RESEND_STALLED: self._resend_stalled,
            Do.WARN_STALLED: self._warn_stalled,
            Do.STEP: self._step,
            Do.START_CLOCK: self._start_clock,
        }
        action = actions.get(do)
        if action is not None:
            action()

    def _publish_first(self) -> None:
        self.get_logger().info(
            f'graph connected; starting {self.settings.mode}'
            + (': sample 0 published, plant held until the loop answers it'
               if self.settings.rules().wait_for_answer and not self.lockstep else ''))
        self._wall_start = time.monotonic()
        self.k = 0
        self.measure_sample()
        self._publish_sample()

    def _resend_stalled(self) -> None:
        self.get_logger().warning(
            f'no command for t = {self.t:.3f} s within {self.settings.command_timeout:g} s; '
            'republishing the sample',
            throttle_duration_sec=LOG_PERIOD_S, throttle_time_source_type=self._steady)
        self._publish_sample()

    def _warn_stalled(self) -> None:
        self.get_logger().warning(
            f'no command for t = {self.t:.3f} s within {self.settings.command_timeout:g} s '
            '(unstamped commands: waiting; nothing is republished)',
            throttle_duration_sec=LOG_PERIOD_S, throttle_time_source_type=self._steady)

    def _start_clock(self) -> None:
        """Real time: the loop answered sample 0; integrate from now on the wall clock."""
        if self._answer_sub is not None:
            self.destroy_subscription(self._answer_sub)
            self._answer_sub = None
        if self.logic.command is not None:
            self.held = self.logic.command
        if self.settings.wait_for_graph:
            c_left, c_right = self.wheel_torques(self.held)
            # The torque the first step is integrated with, from the plant itself: a recorder
            # of ground_truth/effort may be matched a few steps late (volatile, no barrier).
            self.get_logger().info(
                'loop closed (control_effort for sample 0 came back, then a command): '
                f'starting the wall clock, holding (C_L, C_R) = ({c_left:.9g}, {c_right:.9g}) '
                'N m')
        self._watchdog.cancel()
        self._wall_start = time.monotonic()
        self._tick = self.create_timer(self.period, self._on_tick)

    # -- sampling and stepping --------------------------------------------------------------
    def measure_sample(self) -> None:
        """Sample ``k``: its stamp and time, then the subclass's measurement."""
        self.k_ns = self.k * self.step_ns
        self.t = time_from_ns(self.k_ns)
        set_stamp(self._clock_msg.clock, self.k_ns)
        self.measure()

    def _publish_sample(self) -> None:
        if self.lockstep:
            publish_if_heard(self._clock_pub, self._clock_msg)
        self.publish_measurement()

    def _advance(self, command: Command) -> None:
        """Integrate [t_k, t_{k+1}] under ``command``, measure sample k + 1 and publish it,
        then ``ground_truth/effort`` of the step (after the measurement, which the loop waits
        for)."""
        c_left, c_right = self.wheel_torques(command)
        self.max_applied = max(self.max_applied, abs(c_left), abs(c_right))
        msg = self._effort_msg
        set_stamp(msg.header.stamp, self.k_ns)
        msg.effort = [c_left, c_right]
        self.integrate(self.t, time_from_ns((self.k + 1) * self.step_ns) - self.t, command)
        self.k += 1
        self.measure_sample()
        self._publish_sample()
        publish_if_heard(self._effort_pub, msg)

    def _end_reached(self) -> bool:
        if self.fallen():
            self.fell = True
            self._finish('fell')
            return True
        if self.k + 1 >= self.n_samples:
            self._finish('end of scenario')
            return True
        return False

    def _step(self) -> None:
        """Lockstep: sample k is complete: stop, or integrate and publish k + 1."""
        if self._end_reached():
            return
        command = self.logic.command
        assert command is not None
        self._advance(command)

    def _on_tick(self) -> None:
        if self.finished:
            return
        timeout = self.settings.hold_timeout
        if timeout > 0 and self.command_dog.expired(time.monotonic()):
            if not self.hold_expired and self.command_dog.last is not None:
                self.hold_timeouts += 1
                self.get_logger().warning(
                    f'no valid command for {timeout:g} s; zero torque',
                    throttle_duration_sec=LOG_PERIOD_S, throttle_time_source_type=self._steady)
            self.hold_expired = True
            self.held = (0.0, 0.0)
        self._advance(self.held)
        self._end_reached()

    def _finish(self, reason: str) -> None:
        self.finished = True
        self.logic.finish()
        wall = time.monotonic() - self._wall_start
        samples = self.k + 1
        rate = samples / wall if wall > 0 else math.inf
        if self.fell:
            self.get_logger().warning(
                f'robot fell at t = {self.t:.3f} s (|psi| = {abs(self.pitch()):.3f} rad '
                f'> {FALL_PITCH} rad); stopping'
            )
        self.get_logger().info(
            f'{reason}: {samples} samples, t = {self.t:.3f} s, wall {wall:.2f} s '
            f'({rate:.0f} steps/s)'
        )
        if self._tick is not None:
            self._tick.cancel()
        if self.settings.exit_at_end and not self.done.done():
            self.done.set_result(0)

    # -- status -----------------------------------------------------------------------------
    def driver_values(self) -> dict[str, object]:
        """Diagnostics values of the driver (sample, phase, what start-up waits for)."""
        values: dict[str, object] = {
            'sample': self.k,
            't_s': f'{self.t:.3f}',
            'phase': self.logic.phase.value,
            'fell': self.fell,
            'finished': self.finished,
            'max_applied_torque_Nm': f'{self.max_applied:.6f}',
        }
        waiting = self.logic.waiting_for()
        if waiting:
            values['waiting_for'] = ', '.join(waiting)
        if not self.lockstep:
            values['hold_timeouts'] = self.hold_timeouts
            values['command_age_s'] = f'{self.command_dog.age(time.monotonic()):.3f}'
            values['held_torque_Nm'] = f'{self.held[0]:.3f}, {self.held[1]:.3f}'
        return values
