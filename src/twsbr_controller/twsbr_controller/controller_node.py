"""Controller node: ROS adapter around ``twsbr_core.control.SlidingModeController``.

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

On wall time (realtime), if no estimate has produced a command for ``estimate_timeout``
seconds, zero wheel torques are commanded (once per outage) and a warning is logged.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from twsbr_bringup import topics
from twsbr_bringup.params import declare, declare_scenario, positive_range, scenario_from_parameters
from twsbr_bringup.runtime import (
    DATA_QOS,
    declare_clock_from_stamps,
    run_node,
    set_stamp,
    stamp_ns,
    use_sim_time,
)
from twsbr_core.control import Command, zero_command
from twsbr_core.reference import ReferenceSample
from twsbr_core.simulation import build_controller
from twsbr_core.timebase import time_from_ns

#: Period [s] of the steady-clock estimate watchdog (realtime).
WATCHDOG_PERIOD_S = 0.05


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
        scenario_name = declare_scenario(self)
        law = declare(self, 'law', '', "Control law: coupled | paper ('' = scenario).")
        model = declare(self, 'model', '', "Internal model: physical | paper ('' = scenario).")
        pos = positive_range()
        changes = {
            'k': declare(self, 'k', 0.0, 'Reaching gain k of (21) [torque units] '
                         '(0 = scenario).', float_range=pos),
            'epsilon': declare(self, 'epsilon', 0.0, 'Boundary-layer width eps of (21) '
                               '(0 = scenario).', float_range=pos),
            'beta': declare(self, 'beta', 0.0, 'Linear reaching gain beta [1/s] (0 = scenario).',
                            float_range=pos),
            'lam': declare(self, 'lambda', 0.0, 'lambda of the sliding variable (19) [1/s] '
                           '(0 = scenario).', float_range=pos),
            'sliding_poles': declare(self, 'sliding_poles', [],
                                     'Coupled law: 3 distinct negative poles [1/s] of the '
                                     'sliding x/psi dynamics (empty = scenario).'),
            'torque_limit': declare(self, 'torque_limit', 0.0, 'Per-wheel |C_L|, |C_R| limit '
                                    '[N m] (0 = scenario).', float_range=pos),
        }
        self.wheel_joints = list(declare(
            self, 'wheel_joints', list(topics.DEFAULT_WHEEL_JOINTS),
            'Joint order of wheel_effort_commands data (one name with left, one with right).',
        ))
        self.estimate_timeout = declare(
            self, 'estimate_timeout', 0.5,
            'Realtime: command zero torque after this long without an estimate '
            '[s, wall clock] (0 = never).', float_range=(0.0, 3600.0),
        )
        self._left_index, self._right_index = topics.wheel_order(self.wheel_joints)
        self.scenario = scenario_from_parameters(
            scenario_name, law=law, control_model=model, controller=changes
        )
        self.controller = build_controller(self.scenario)
        self._stamp_clock = declare_clock_from_stamps(self)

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
        self._last_command_wall = time.monotonic()
        self._zeroed = False
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        if not use_sim_time(self) and self.estimate_timeout > 0:
            self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog, clock=self._steady)

    def _wheel_names(self) -> list[str]:
        """[left joint, right joint] (the control_effort order)."""
        return [self.wheel_joints[self._left_index], self.wheel_joints[self._right_index]]

    # ------------------------------------------------------------------------------------
    def _on_state(self, msg: JointState) -> None:
        if len(msg.position) < 3 or len(msg.velocity) < 3:
            self.get_logger().error('estimated_state needs 3 positions and 3 velocities',
                                    throttle_duration_sec=5.0)
            return
        ns = stamp_ns(msg.header.stamp)
        if ns >= self._last_ns:
            p, v = msg.position, msg.velocity
            _store(self._states, ns, (p[0], p[1], p[2], v[0], v[1], v[2]))
            self._try_compute(ns)

    def _on_slope(self, msg: JointState) -> None:
        if len(msg.position) < 1:
            self.get_logger().error('estimated_slope needs position [alpha-hat]',
                                    throttle_duration_sec=5.0)
            return
        ns = stamp_ns(msg.header.stamp)
        if ns >= self._last_ns:
            _store(self._alphas, ns, msg.position[0])
            self._try_compute(ns)

    def _on_reference(self, msg: JointTrajectory) -> None:
        if not msg.points or min(len(msg.points[0].positions), len(msg.points[0].velocities),
                                 len(msg.points[0].accelerations)) < 3:
            self.get_logger().error('reference needs one point with 3 positions, velocities '
                                    'and accelerations', throttle_duration_sec=5.0)
            return
        ns = stamp_ns(msg.header.stamp)
        if ns >= self._last_ns:
            pt = msg.points[0]
            p, v, a = pt.positions, pt.velocities, pt.accelerations
            _store(self._references, ns, ReferenceSample(
                time_from_ns(ns), (p[0], v[0], a[0]), (p[1], v[1], a[1]), (p[2], v[2], a[2])
            ))
            self._try_compute(ns)

    def _try_compute(self, ns: int) -> None:
        state = self._states.get(ns)
        alpha = self._alphas.get(ns)
        ref = self._references.get(ns)
        if state is None or alpha is None or ref is None:
            return
        command = self.controller.compute(state, alpha, ref)
        self._last_ns = ns
        self._stamp_clock.set(ns)
        for buffer in (self._states, self._alphas, self._references):
            for stale in [s for s in buffer if s <= ns]:
                del buffer[stale]
        self._publish(ns, command)

    def _publish(self, ns: int, command: Command) -> None:
        wheels = [0.0, 0.0]
        wheels[self._left_index] = command.c_left
        wheels[self._right_index] = command.c_right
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
        self._last_command_wall = time.monotonic()
        self._zeroed = False

    def _on_watchdog(self) -> None:
        if self._zeroed or time.monotonic() - self._last_command_wall < self.estimate_timeout:
            return
        self.get_logger().warning(
            f'no estimate for {self.estimate_timeout:g} s; commanding zero wheel torque',
            throttle_duration_sec=5.0,
            throttle_time_source_type=self._steady,
        )
        zero = zero_command()
        self._wheel_msg.data = [zero.c_left, zero.c_right]
        self._wheel_pub.publish(self._wheel_msg)
        self._zeroed = True


def main(argv: list[str] | None = None) -> int:
    """Run the controller node; exit status 2 on a bad configuration."""
    return run_node(ControllerNode, 'twsbr_controller', argv)


if __name__ == '__main__':
    raise SystemExit(main())
