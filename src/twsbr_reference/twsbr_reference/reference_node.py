"""Reference node: ROS adapter around ``twsbr_core.reference.ReferenceGenerator``.

Subscribes ``estimated_slope`` (JointState [alpha], position = [alpha-hat] [rad]) and, for
each, publishes ``reference`` (trajectory_msgs/JointTrajectory, joint_names [x, psi, delta],
one point: positions / velocities / accelerations = (x_r [m], psi_ref [rad], delta_r [rad])
and their first and second time derivatives, time_from_start 0), stamped with the estimate's
stamp t_k. x_r and delta_r follow the scenario's trapezoidal moves; psi_ref is the
equilibrium pitch for alpha-hat (``exact``) or eq. (18) (``paper``).

Safety: ``estimated_slope`` is validated (name, length, NaN/Inf, |alpha| <= pi/2, stamps
that go backwards or jump far ahead); a rejected message is counted by reason and warned
about (throttled), and no reference goes out for it. Estimates stamped far back after a
silence are a new time base (a restarted driver, :class:`twsbr_common.recovery.TimeBase`) and
accepted (counted as ``time_base_restarts``). ``~/reset`` (``std_srvs/Trigger``) forgets the
last stamp. Status on ``/diagnostics``.
"""

from __future__ import annotations

import time

from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from twsbr_common import topics
from twsbr_common.health import MAX_STAMP_JUMP_S, OK, NodeHealth, create_reset_service
from twsbr_common.params import declare_parameters
from twsbr_common.recovery import TimeBase, sequence_number
from twsbr_common.runtime import (
    DATA_QOS,
    declare_clock_from_stamps,
    run_node,
    set_stamp,
    stamp_ns,
)
from twsbr_core.loop import build_reference
from twsbr_core.safety import SLOPE_LIMIT, RejectedInput, VectorCheck
from twsbr_core.timebase import time_from_ns

#: The tunables this node uses (twsbr_core.tunables): its ROS parameters.
PARAMETERS = (
    'scenario', 'control.model', 'control.psi_reference', 'reference.alpha_limit',
    'diagnostics_period', 'clock_from_stamps',
)


class ReferenceNode(Node):
    """Reference generator node (see the module docstring for the topics)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('twsbr_reference', **kwargs)
        self.scenario = declare_parameters(self, PARAMETERS).scenario
        self.reference = build_reference(self.scenario)
        self._stamp_clock = declare_clock_from_stamps(self)
        self._msg = JointTrajectory(joint_names=list(topics.COORDINATES))
        self._point = JointTrajectoryPoint()
        self._pub = self.create_publisher(JointTrajectory, topics.REFERENCE, DATA_QOS)
        self._slope_base = TimeBase()
        self.health = NodeHealth(self, self._status)
        self._slope_check = self.health.input(topics.ESTIMATED_SLOPE, VectorCheck(
            topics.SLOPE, 1, (SLOPE_LIMIT,), max_jump=MAX_STAMP_JUMP_S))
        self.create_subscription(JointState, topics.ESTIMATED_SLOPE, self._on_slope, DATA_QOS)
        create_reset_service(self, self.reset)

    def _on_slope(self, msg: JointState, info: object = None) -> None:
        start = time.monotonic()
        ns = stamp_ns(msg.header.stamp)
        t = time_from_ns(ns)
        try:
            (alpha,), _ = self._slope_base.admit(
                t, start, sequence_number(info),
                lambda new: self._slope_check.check(
                    msg.position, msg.name, t, allow_repeat=True, new_time_base=new),
            )
        except RejectedInput as exc:
            self.health.rejected(topics.ESTIMATED_SLOPE, exc)
            return
        self._stamp_clock.set(ns)
        sample = self.reference.sample(time_from_ns(ns), alpha)
        positions, rates, accelerations = sample.as_rows()
        point = self._point
        point.positions = positions
        point.velocities = rates
        point.accelerations = accelerations
        set_stamp(self._msg.header.stamp, ns)
        self._msg.points = [point]
        self._pub.publish(self._msg)
        self.health.latency.add(time.monotonic() - start)

    def reset(self) -> tuple[bool, str]:
        """``~/reset``: accept any next stamp (the reference itself is stateless)."""
        self._slope_check.reset()
        self._slope_base.reset()
        return True, 'reference: stamp order reset'

    def _status(self) -> tuple[bytes, str, dict[str, object]]:
        return OK, '', {'time_base_restarts': self._slope_base.restarts}


def main(argv: list[str] | None = None) -> int:
    """Run the reference node; exit status 2 on a bad configuration."""
    return run_node(ReferenceNode, 'twsbr_reference', argv)


if __name__ == '__main__':
    raise SystemExit(main())
