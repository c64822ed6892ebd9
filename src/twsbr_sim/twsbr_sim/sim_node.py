"""Plant simulator node: the true robot of a scenario (``twsbr_core.plant.PlantSimulator``).

A :class:`~twsbr_common.plant_driver.PlantDriver`: the start-up barrier, the primed start,
the watchdog, the hold timeout and the end of the run are the base's (see
:mod:`twsbr_common.driver_logic`); this node measures, publishes and integrates.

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
    After the same barrier, sample 0 is published (again every 0.1 s) with the plant held and
    no torque applied, until ``control_effort`` stamped t_0 has come back (and, with
    ``wait_for_monitor``, ``recorder_ready``) and then a ``wheel_effort_commands``, on which
    the clock starts: the whole loop is matched end to end, whatever the order in
    which the nodes were started. Then a wall-clock timer at the control rate integrates the
    plant with the last ``wheel_effort_commands`` held (zero-order hold, ros2_control-like),
    starting with the command for sample 0, and publishes the measurement and ground truth
    each tick; no ``/clock``. Stamps are the plant time t_k (seconds since the start of the
    run).

Both modes publish ``ground_truth/effort``: the (C_L, C_R) [N m] each step was integrated with.

Safety: a command that is malformed (length, names), non-finite or absurd (> 1e4 N m) is
rejected and counted; one over ``actuator.torque_limit`` (per wheel; unset: the controller's
``control.torque_limit``) is clamped to it and counted. In real time, with no valid command
for ``hold_timeout`` wall seconds the held torque becomes zero (a dead controller must not
leave the last torque on). Status on ``/diagnostics``.

The run ends at the scenario duration or when |psi| exceeds
:data:`twsbr_core.loop.FALL_PITCH` (a fall is logged; the exit status is 0 either way).
"""

from __future__ import annotations

from collections.abc import Sequence

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from twsbr_common import topics
from twsbr_common.driver_logic import BARRIER_GRACE_S, Phase
from twsbr_common.health import ERROR, OK, WARN, NodeHealth, TorqueClamp
from twsbr_common.params import declare_parameters
from twsbr_common.plant_driver import DriverSettings, PlantDriver
from twsbr_common.runtime import DATA_QOS, StampClock, publish_if_heard, run_node, set_stamp
from twsbr_core.loop import build_plant, fallen
from twsbr_core.safety import EFFORT_LIMIT, RejectedInput, VectorCheck
from twsbr_core.timebase import period_ns, sample_count

#: The tunables this node uses (twsbr_core.tunables): its ROS parameters.
PARAMETERS = (
    'scenario', 'mode', 'rate', 'duration', 'plant.model', 'plant.step', 'noise.power',
    'noise.seed', 'actuator.torque_limit', 'exit_at_end', 'command_timeout', 'hold_timeout',
    'wait_for_graph', 'wait_for_monitor', 'wheel_joints', 'diagnostics_period',
    'actuator.delay', 'actuator.time_constant', 'actuator.no_load_speed',
    'sensors.encoder_resolution', 'sensors.pitch_noise_std', 'sensors.pitch_bias',
    'sensors.sample_jitter_std',
)


class SimNode(PlantDriver):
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
        wheel_joints = params['wheel_joints']
        self._left_index, self._right_index = topics.wheel_order(wheel_joints)
        self.scenario = params.scenario
        self.plant = build_plant(self.scenario)
        self.torque_limit = params['actuator.torque_limit']  # unset: the controller's limit
        self.health = NodeHealth(self, self._status)
        self._limited = TorqueClamp(self, self.torque_limit)
        step_ns = period_ns(self.scenario.control_rate)

        # Messages are allocated once and refilled each sample.
        self._gt_msg = JointState(name=list(topics.COORDINATES))
        self._slope_msg = JointState(name=list(topics.SLOPE))
        self._meas_msg = JointState(name=list(topics.COORDINATES))
        self._gt_pub = self.create_publisher(JointState, topics.GROUND_TRUTH_STATE, DATA_QOS)
        self._slope_pub = self.create_publisher(JointState, topics.GROUND_TRUTH_SLOPE, DATA_QOS)
        self._meas_pub = self.create_publisher(JointState, topics.MEASURED_POSITIONS, DATA_QOS)
        # Lockstep: this node is the /clock source; with use_sim_time its own clock follows
        # the samples directly instead of a subscription to the /clock it publishes.
        self._stamp_clock = StampClock(self, self.mode == 'lockstep')
        if self.mode != 'lockstep':
            self._cmd_sub = self.create_subscription(
                Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS, self._on_wheel_command, DATA_QOS
            )
            self._command_check = self.health.input(
                topics.WHEEL_EFFORT_COMMANDS, VectorCheck((), 2, (EFFORT_LIMIT,) * 2))
        self.init_driver(DriverSettings(
            mode=self.mode,
            step_ns=step_ns,
            n_samples=sample_count(self.scenario.duration, self.scenario.control_rate),
            exit_at_end=self.exit_at_end,
            command_timeout=self.command_timeout,
            wait_for_graph=self.wait_for_graph,
            wait_for_monitor=self.wait_for_monitor,
            stamped_commands=True,
            wheel_joints=(wheel_joints[self._left_index], wheel_joints[self._right_index]),
            hold_timeout=self.hold_timeout,
            grace=BARRIER_GRACE_S if self.wait_for_graph else 0.0,
        ), self.health)
        if self.lockstep:
            # [C_psi, C_delta, C_L, C_R]; the wheel names are the controller's: only the first
            # two names are checked (registered by the base).
            self._command_check = self.health.checks[topics.CONTROL_EFFORT]
        self.get_logger().info(
            f'{self.scenario.name}: {self.mode}, {self.scenario.control_rate:g} Hz, '
            f'{self.n_samples} samples ({self.scenario.duration:g} s)'
        )

    # ------------------------------------------------------------------------------------
    # The plant (hooks of PlantDriver).
    def measure(self) -> None:
        """Measure at t_k and fill the outgoing messages (consumes one noise draw)."""
        plant = self.plant
        plant.time = self.t  # exact sample times, as the offline loop does
        y = plant.measure(self.period)
        s = plant.state
        self._stamp_clock.set(self.k_ns)
        for msg in (self._gt_msg, self._slope_msg, self._meas_msg):
            set_stamp(msg.header.stamp, self.k_ns)
        self._gt_msg.position = s[:3]
        self._gt_msg.velocity = s[3:]
        self._slope_msg.position = [plant.alpha]
        self._meas_msg.position = y

    def publish_measurement(self) -> None:
        # The measurement right after the clock: it starts the observer -> reference ->
        # controller chain, while the ground truth (for recorders only) goes out meanwhile.
        self._meas_pub.publish(self._meas_msg)
        publish_if_heard(self._gt_pub, self._gt_msg)
        publish_if_heard(self._slope_pub, self._slope_msg)

    def integrate(self, t: float, dt: float, command: tuple[float, float]) -> None:
        self.plant.advance(dt, *command)

    def fallen(self) -> bool:
        s = self.plant.state
        return fallen(s[1])

    def pitch(self) -> float:
        return float(self.plant.state[1])

    def limit_command(self, c_left: float, c_right: float) -> tuple[float, float]:
        return self._limited(c_left, c_right)

    def graph_links(self) -> list[tuple[str, bool]]:
        """Observer, reference, controller (and recorder) in the graph."""
        if not self.wait_for_graph:
            return []
        m = 1 if self.wait_for_monitor else 0
        resolve = self.resolve_topic_name
        subs = self.count_subscribers
        pubs = self.count_publishers
        effort = resolve(topics.CONTROL_EFFORT)
        links = [
            ('the observer (subscriber of measured_positions)',
             subs(self._meas_pub.topic_name) >= 1 + m),
            # this node's own subscription + the observer's (+ recorder)
            ('the observer (subscriber of control_effort)', subs(effort) >= 2 + m),
            *self.loop_links(m),
        ]
        if not self.lockstep:
            links.append(('the controller (publisher of wheel_effort_commands)',
                          pubs(resolve(topics.WHEEL_EFFORT_COMMANDS)) >= 1))
        return links

    # ------------------------------------------------------------------------------------
    # Realtime commands.
    def _on_wheel_command(self, msg: Float64MultiArray) -> None:
        try:
            data: Sequence[float] = self._command_check.check(msg.data)
        except RejectedInput as exc:
            self.health.rejected(topics.WHEEL_EFFORT_COMMANDS, exc)
            return
        self.command_received(self._limited(data[self._left_index], data[self._right_index]))

    def _status(self) -> tuple[bytes, str, dict[str, object]]:
        values = self.driver_values()
        values['commands_clamped'] = self._limited.count
        values['torque_limit_Nm'] = self.torque_limit
        if self.fell:
            return ERROR, f'robot fell at t = {self.t:.3f} s', values
        if self.logic.phase is Phase.RUNNING and self.hold_expired:
            return WARN, f'no valid command for > {self.hold_timeout:g} s: zero torque', values
        return OK, '', values


def main(argv: list[str] | None = None) -> int:
    """Run the simulator node; exit status 0 at the end of the run, 2 on a bad configuration."""
    return run_node(SimNode, 'twsbr_sim', argv)


if __name__ == '__main__':
    raise SystemExit(main())
