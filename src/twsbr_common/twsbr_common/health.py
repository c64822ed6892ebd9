"""Node health: input checks with counted rejections, ``/diagnostics``, and the reset service.

The checks themselves are ROS-free (:mod:`twsbr_core.safety`); this module is the node side:

* :meth:`NodeHealth.input` registers one :class:`~twsbr_core.safety.VectorCheck` per input
  topic; :meth:`NodeHealth.rejected` logs a rejection (throttled per topic, on the steady
  clock, so a flood of garbage costs one cheap comparison per message, not a log call);
* every ``diagnostics_period`` seconds of wall time a ``diagnostic_msgs/DiagnosticArray``
  with one ``DiagnosticStatus`` named after the node goes to ``/diagnostics`` (absolute, the
  ROS convention that diagnostic aggregators and rqt_robot_monitor expect): per input topic
  the message rate [Hz], accepted / rejected counts and rejections by reason; the mean and
  maximum processing latency [ms] (message in -> output published, wall time); and whatever
  the node adds (fault state, degradation);
* :func:`create_reset_service` offers ``~/reset`` (``std_srvs/Trigger``).

Diagnostics run on a steady (wall) timer in both modes: they report, they never act, so they
cannot change a lockstep run.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_srvs.srv import Trigger

from twsbr_core.safety import MeanMax, RejectedInput, VectorCheck, clamp_torques

#: The diagnostics topic (absolute, as diagnostic_aggregator expects).
DIAGNOSTICS = "/diagnostics"
DIAGNOSTICS_QOS = QoSProfile(depth=10)
#: Seconds between two warnings about rejected messages of one topic.
WARN_PERIOD_S = 5.0
#: A stamp more than this many seconds [sample time] ahead of the last accepted one of the
#: same stream is rejected (``stamp_jump``): at 200 Hz that is 1000 missing samples, far
#: beyond any dropout the watchdogs tolerate, while a far-future stamp from a faulty
#: publisher would otherwise make every later genuine sample look old.
MAX_STAMP_JUMP_S = 5.0

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR

#: What a node adds to its status: (level, message, extra key -> value).
StatusFn = Callable[[], tuple[bytes, str, dict[str, object]]]


class NodeHealth:
    """Rejection bookkeeping and the ``/diagnostics`` publisher of one node.

    Args:
        node: the node.
        status: returns the node's own (level, message, values); level OK means "nothing
            to add" (recent rejections still raise it to WARN).
    """

    def __init__(self, node: Node, status: StatusFn | None = None) -> None:
        self._node = node
        self._status = status
        # Declared by the node with its other parameters (twsbr_common.params).
        self.period = float(node.get_parameter("diagnostics_period").value)
        self.checks: dict[str, VectorCheck] = {}
        self.latency = MeanMax()
        self._last_warn: dict[str, float] = {}
        self._counts: dict[str, int] = {}  # topic -> messages seen at the last report
        self._rejected_at_report: dict[str, int] = {}
        self._last_report = time.monotonic()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pub = None
        if self.period > 0:
            self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
            node.create_timer(self.period, self.publish, clock=self._steady)

    def input(self, topic: str, check: VectorCheck) -> VectorCheck:
        """Register the check of input ``topic`` (reported under that name); returns it."""
        self.checks[topic] = check
        return check

    def rejected(self, topic: str, exc: RejectedInput) -> None:
        """Warn (at most every :data:`WARN_PERIOD_S` per topic) that a message was refused."""
        now = time.monotonic()
        if now - self._last_warn.get(topic, -WARN_PERIOD_S) < WARN_PERIOD_S:
            return
        self._last_warn[topic] = now
        check = self.checks.get(topic)
        counts = dict(check.rejected) if check is not None else {}
        self._node.get_logger().warning(
            f"{topic}: rejected ({exc}); rejected so far by reason: {counts}",
            throttle_duration_sec=WARN_PERIOD_S,
            throttle_time_source_type=self._steady,
        )

    def status(self) -> DiagnosticStatus:
        """The node's current ``DiagnosticStatus`` (rates over the time since the last one)."""
        now = time.monotonic()
        elapsed = max(now - self._last_report, 1e-9)
        self._last_report = now
        values: dict[str, object] = {}
        new_rejections = 0
        for topic, check in self.checks.items():
            seen = check.accepted + check.rejected_total
            values[f"{topic}.rate_hz"] = f"{(seen - self._counts.get(topic, 0)) / elapsed:.1f}"
            self._counts[topic] = seen
            values[f"{topic}.accepted"] = check.accepted
            values[f"{topic}.rejected"] = check.rejected_total
            for reason, count in sorted(check.rejected.items()):
                values[f"{topic}.rejected.{reason}"] = count
            new_rejections += check.rejected_total - self._rejected_at_report.get(topic, 0)
            self._rejected_at_report[topic] = check.rejected_total
        mean, peak = self.latency.take()
        values["processing_latency_ms.mean"] = f"{mean * 1e3:.3f}"
        values["processing_latency_ms.max"] = f"{peak * 1e3:.3f}"
        level, message, extra = self._status() if self._status else (OK, "", {})
        values.update(extra)
        if level == OK and new_rejections:
            level, message = WARN, f"{new_rejections} input message(s) rejected"
        return DiagnosticStatus(
            level=level,
            name=self._node.get_fully_qualified_name(),
            message=message or "ok",
            hardware_id="",
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )

    def publish(self) -> None:
        """Publish the status on ``/diagnostics`` (the timer callback)."""
        if self._pub is None:
            return
        msg = DiagnosticArray(status=[self.status()])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)


class TorqueClamp:
    """The per-wheel torque limit of a node that drives the actuators: clamps, counts, warns.

    Args:
        node: the node (for its logger).
        limit: |C_L|, |C_R| limit [N m]; 0 = no limit.
    """

    def __init__(self, node: Node, limit: float) -> None:
        self._node = node
        self.limit = limit
        self.count = 0  # commands clamped
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

    def __call__(self, c_left: float, c_right: float) -> tuple[float, float]:
        """(C_L, C_R) [N m] within the limit (finite inputs: the callers validated them)."""
        if self.limit <= 0:
            return c_left, c_right
        c_left, c_right, changed = clamp_torques(c_left, c_right, self.limit)
        if changed:
            self.count += 1
            self._node.get_logger().warning(
                f"command over the torque limit {self.limit:g} N m: clamped ({self.count} so far)",
                throttle_duration_sec=WARN_PERIOD_S,
                throttle_time_source_type=self._steady,
            )
        return c_left, c_right


def create_reset_service(
    node: Node, reset: Callable[[], tuple[bool, str]], name: str = "~/reset"
) -> None:
    """``name`` (``std_srvs/Trigger``): calls ``reset()`` -> (success, message), logs it."""

    def on_reset(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = reset()
        # Two call sites: rclpy refuses a second severity at one call site.
        if response.success:
            node.get_logger().info(f"reset: {response.message}")
        else:
            node.get_logger().warning(f"reset: {response.message}")
        return response

    node.create_service(Trigger, name, on_reset)


def values_of(status: DiagnosticStatus) -> dict[str, str]:
    """key -> value of a ``DiagnosticStatus`` (for tools and tests)."""
    return {kv.key: kv.value for kv in status.values}


def statuses_named(arrays: Iterable[DiagnosticArray], name: str) -> list[DiagnosticStatus]:
    """The statuses whose name ends with ``name`` (e.g. ``twsbr_controller``), in order."""
    return [s for a in arrays for s in a.status if s.name.endswith(name)]
