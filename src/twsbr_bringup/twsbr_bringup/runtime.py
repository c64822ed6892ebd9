"""Runtime glue shared by the twsbr nodes: QoS profiles, stamps, and the ``main`` wrapper.

QoS of the graph (see the package README / report):

* data path (measurements, estimates, reference, commands, ground truth, sliding
  variables): reliable, volatile, keep-last depth 100 -- in lockstep nothing may be dropped,
  and a depth of 100 rides out a slow subscriber without blocking the publisher;
* ``/clock``: reliable, keep-last depth 10.
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Sequence

import rclpy
import rclpy.logging
from builtin_interfaces.msg import Time
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from twsbr_core.params import ConfigError
from twsbr_core.timebase import NS_PER_S, split_ns

from .executors import make_executor

#: Lockstep data path: nothing dropped.
DATA_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
)

#: Simulated clock.
CLOCK_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
)

#: One-shot status messages (recorder_ready): late joiners get the last one.
LATCHED_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
)

#: Longest single executor call [s] of :func:`spin_until` (bounds the reaction to SIGINT).
SPIN_SLICE_S = 0.2

#: Exit status of a node whose parameters or scenario are invalid.
EXIT_CONFIG_ERROR = 2

#: Errors that mean "bad configuration" (reported, exit non-zero, never spin).
CONFIG_ERRORS = (ConfigError, ValueError, TypeError, ParameterException)


def stamp_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp: Time, ns: int) -> None:
    """Write integer nanoseconds ``ns`` into ``stamp`` in place."""
    stamp.sec, stamp.nanosec = split_ns(ns)


def use_sim_time(node: Node) -> bool:
    """Whether the node runs on ``/clock`` (lockstep) rather than wall time."""
    return bool(node.get_parameter('use_sim_time').value)


def spin_until(
    executor: Executor, done: Future, context: Context, stop: Callable[[], bool] | None = None
) -> None:
    """Spin ``executor`` until ``done`` completes, ``context`` shuts down or ``stop()``.

    Spins in bounded slices: with the rclpy 7.1 wheels, the EventsExecutor's ``spin()`` and
    an unbounded ``spin_until_future_complete`` busy-wait and miss a context shutdown,
    while a bounded ``spin_until_future_complete`` returns as soon as the future completes.
    """
    while not done.done() and context.ok() and not (stop is not None and stop()):
        executor.spin_until_future_complete(done, timeout_sec=SPIN_SLICE_S)


def run_node(factory: Callable[[], Node], logger_name: str, argv: Sequence[str] | None) -> int:
    """Init rclpy, build the node, spin it with :func:`make_executor`, return an exit status.

    The node may define ``done`` (an ``rclpy.task.Future``): then spinning stops when it
    completes and its result (an int) is the exit status. A configuration error raised while
    building the node is logged and gives :data:`EXIT_CONFIG_ERROR` without spinning.
    SIGINT / SIGTERM stop the spinning between callbacks (never inside one, so no publish
    hits a shut-down context) and give 0.
    """
    rclpy.init(
        args=list(argv) if argv is not None else None,
        signal_handler_options=SignalHandlerOptions.NO,
    )
    signals: list[int] = []
    previous = {
        s: signal.signal(s, lambda signum, frame: signals.append(signum))
        for s in (signal.SIGINT, signal.SIGTERM)
    }
    node: Node | None = None
    try:
        try:
            node = factory()
        except CONFIG_ERRORS as exc:
            rclpy.logging.get_logger(logger_name).error(f'invalid configuration: {exc}')
            return EXIT_CONFIG_ERROR
        executor = make_executor()
        executor.add_node(node)
        done = getattr(node, 'done', None) or Future()
        try:
            spin_until(executor, done, node.context, lambda: bool(signals))
            return int(done.result()) if done.done() else 0
        except (KeyboardInterrupt, ExternalShutdownException):
            return 0
        finally:
            executor.shutdown(timeout_sec=1.0)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
