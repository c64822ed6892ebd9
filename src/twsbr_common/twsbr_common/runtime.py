"""Runtime glue shared by the twsbr nodes: QoS profiles, stamps, and the ``main`` wrapper.

QoS of the graph (see the package README / report):

* data path (measurements, estimates, reference, commands, ground truth, sliding
  variables): reliable, volatile, keep-last depth 1000 -- in lockstep nothing may be dropped,
  and a depth of 1000 (5 s at 200 Hz) rides out a slow recorder without blocking the publisher;
* ``/clock``: reliable, keep-last depth 1000 (as deep as the data path: a recorder that
  falls behind must not lose ``/clock`` samples first);
* subscribers on another machine than the robot (recorder, echo, live view on a laptop):
  best effort, :data:`~twsbr_common.qos.MONITOR_QOS` (see :mod:`twsbr_common.qos`).

A node waits at exit until its reliable subscribers acknowledged what it published
(:func:`wait_for_acknowledgements`), so the last samples reach a recorder.

A node that does not stop: ``kill -USR1 <pid>`` prints the Python stack of each of its
threads to its stderr (:mod:`faulthandler`), so a hang says where it is.

Simulated time without ``/clock`` callbacks: every sample of the graph carries its time in the
header stamp, and the nodes only ever need the time of the sample they process. With
``use_sim_time`` the observer, reference and controller therefore drop the ``/clock``
subscription rclpy creates and move their ROS clock to the stamp of each sample they process
(:class:`StampClock`; parameter ``clock_from_stamps``, default true). The clock reads what
``/clock`` would have made it read, and a lockstep sample costs one DDS delivery and one Python
callback less per node (the simulator, which publishes ``/clock``, never subscribes to it).
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import re
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import rclpy
import rclpy.logging
import yaml
from builtin_interfaces.msg import Time
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.time import Time as RclpyTime
from rosgraph_msgs.msg import Clock as ClockMsg

from twsbr_core.params import ConfigError
from twsbr_core.timebase import NS_PER_S, split_ns

from . import intraprocess
from .executors import check_environment, make_executor
from .qos import (  # noqa: F401 - the QoS profiles are re-exported for the nodes
    CLOCK_QOS,
    DATA_QOS,
    LATCHED_QOS,
    use_fastdds_profiles,
)

#: The simulated-time topic (absolute).
CLOCK_TOPIC = '/clock'

#: Longest single executor call [s] of :func:`spin_until` (bounds the reaction to SIGINT).
SPIN_SLICE_S = 0.2

#: Period [s] of the no-op wake-up timer of :func:`run_node` (bounds the reaction to signals).
WAKE_PERIOD_S = 0.1


#: Longest wait [s] at exit for the reliable subscribers to acknowledge every message a node
#: published. A sample lost on the way (a reader's process descheduled, a shared-memory queue
#: full) is repaired only after the writer's next heartbeat (Fast DDS default: 3 s; 100 ms
#: with :data:`~twsbr_common.qos.FASTDDS_PROFILES_FILE`), and a writer destroyed before
#: that takes the repair, and every later sample the reader holds back until the gap is
#: filled, with it: a recorder then misses the tail of the run.
ACK_WAIT_S = 4.0
#: Longest wait [s] for the executor to stop at exit (its callbacks in flight).
EXECUTOR_SHUTDOWN_S = 1.0
#: Longest a node's own exit waits [s] (the executor, then the acknowledgements) before it
#: destroys its nodes: whoever stops a node gives it longer than this
#: (:data:`twsbr_bringup.processes.SIGINT_TIMEOUT_S`).
EXIT_WAITS_S = EXECUTOR_SHUTDOWN_S + ACK_WAIT_S


def _no_op() -> None:
    """Callback of the wake-up timer."""


def wait_for_acknowledgements(nodes: Sequence[Node], timeout_s: float = ACK_WAIT_S
                              ) -> list[tuple[Node, list[str]]]:
    """Wait until every reliable subscriber acknowledged what ``nodes`` published.

    Returns each node with topics still unacknowledged after ``timeout_s`` in all, for all
    the nodes together (a subscriber that died without leaving the graph never acknowledges;
    a process of composed nodes waits no longer than one node).
    """
    deadline = time.monotonic() + timeout_s
    late = []
    for node in nodes:
        topics_late = []
        for pub in list(node.publishers):
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                topics_late.append(pub.topic_name)
        if topics_late:
            late.append((node, topics_late))
    return late


#: Exit status of a node whose parameters or scenario are invalid.
EXIT_CONFIG_ERROR = 2

#: What ``rclpy.init`` raises on bad ROS arguments (e.g. an unparsable ``-p``).
RCLError = _rclpy.RCLError

#: Errors that mean "bad configuration" (reported, exit non-zero, never spin).
CONFIG_ERRORS = (ConfigError, ValueError, TypeError, ParameterException)


def stamp_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp: Time, ns: int) -> None:
    """Write integer nanoseconds ``ns`` into ``stamp`` in place."""
    stamp.sec, stamp.nanosec = split_ns(ns)


def publish_if_heard(publisher: Publisher, msg: object) -> None:
    """Publish ``msg`` unless ``publisher`` has no subscriber: for the volatile topics only
    recorders read (``/clock``, ground truth), which then cost one count (about 2 us) instead
    of a serialization and a write (12-18 us, bench/hot_path.py) on every step. A volatile
    subscriber that joins later misses the earlier messages either way."""
    if publisher.get_subscription_count():
        publisher.publish(msg)


def use_sim_time(node: Node) -> bool:
    """Whether the node runs on ``/clock`` (lockstep) rather than wall time."""
    return bool(node.get_parameter('use_sim_time').value)


class StampClock:
    """A node's ROS clock driven by the stamps of the samples it processes (see the module doc).

    ``StampClock(node, enabled)``: when ``enabled`` and the node has ``use_sim_time``, the
    ``/clock`` subscription of the node's time source is destroyed and :meth:`set` moves the
    node clock to a stamp; otherwise :meth:`set` does nothing and ``/clock`` (or wall time)
    drives the clock as usual.
    """

    def __init__(self, node: Node, enabled: bool = True) -> None:
        self.active = bool(enabled) and use_sim_time(node)
        self._clock = node.get_clock()
        self._last_ns = -1
        if self.active:
            for sub in list(node.subscriptions):
                if sub.topic_name == CLOCK_TOPIC and sub.msg_type is ClockMsg:
                    node.destroy_subscription(sub)

    def set(self, ns: int) -> None:
        """Move the ROS clock to ``ns`` [ns] (a sample stamp), never backwards."""
        if self.active and ns > self._last_ns:
            self._last_ns = ns
            self._clock.set_ros_time_override(
                RclpyTime(nanoseconds=ns, clock_type=ClockType.ROS_TIME)
            )


def declare_clock_from_stamps(node: Node) -> StampClock:
    """The node's :class:`StampClock`, per its (declared) ``clock_from_stamps`` parameter."""
    return StampClock(node, bool(node.get_parameter('clock_from_stamps').value))


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line, without rcl's source locations (``, at x.c:12``)."""
    text = re.sub(r',? at /\S+:\d+', '', str(exc))
    return ' '.join(text.split())


def check_params_files(argv: Sequence[str]) -> None:
    """Every ``--params-file`` of the ROS arguments in ``argv`` is a readable YAML mapping.

    rcl reports a missing or malformed file with an exception from ``rclpy.init`` (and a log
    line of its own); this says which file and why, in one line.

    Raises:
        ConfigError: the file and the reason.
    """
    inside = False
    tokens = list(argv)
    for i, token in enumerate(tokens):
        if token == '--ros-args':
            inside = True
        elif token == '--':
            inside = False
        elif inside and token == '--params-file':
            if i + 1 >= len(tokens):
                raise ConfigError('--params-file needs a file name')
            path = Path(tokens[i + 1])
            try:
                data = yaml.safe_load(path.read_text(encoding='utf-8'))
            except OSError as exc:
                raise ConfigError(f'cannot read params file {path}: {exc.strerror}') from None
            except yaml.YAMLError as exc:
                raise ConfigError(f'params file {path} is not valid YAML: {exc}') from None
            if not isinstance(data, dict):
                raise ConfigError(f'params file {path} must be a mapping of node names to '
                                  '{ros__parameters: ...}')


def startup_error(argv: Sequence[str]) -> str | None:
    """What stops a ROS program before ``rclpy.init``, as one line, or None: a bad
    environment value (:func:`~twsbr_common.executors.check_environment`) or a params file
    of ``argv`` that cannot be read (:func:`check_params_files`)."""
    try:
        check_environment()
        check_params_files(argv)
    except ConfigError as exc:
        return one_line(exc)
    return None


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


def dump_stacks_on_sigusr1() -> None:
    """``kill -USR1`` prints each thread's Python stack to the process's stderr (where a hung
    node is); skipped where stderr has no file descriptor (an in-process caller's capture)."""
    with contextlib.suppress(AttributeError, ValueError, OSError):
        faulthandler.register(signal.SIGUSR1, file=sys.__stderr__ or sys.stderr,
                              all_threads=True)


def run_node(factory: Callable[[], Node], logger_name: str, argv: Sequence[str] | None,
             *, open_participant_first: bool = False) -> int:
    """Init rclpy, build the node, spin it with :func:`make_executor`, return an exit status.

    One node of :func:`run_nodes` (see there).
    """
    return run_nodes([factory], logger_name, argv,
                     open_participant_first=open_participant_first)


def run_nodes(
    factories: Sequence[Callable[[], Node]], logger_name: str, argv: Sequence[str] | None,
    *, open_participant_first: bool = False,
) -> int:
    """Init rclpy, build the nodes in order, spin them all in ONE :func:`make_executor`
    executor (a process of composed nodes: ``twsbr-container``), return an exit status.

    A node may define ``done`` (an ``rclpy.task.Future``): then spinning stops when the first
    such node's ``done`` completes and its result (an int) is the exit status. A
    configuration error raised while building a node is logged and gives
    :data:`EXIT_CONFIG_ERROR` without spinning (the nodes built so far are destroyed).
    SIGINT / SIGTERM stop the spinning between callbacks (never inside one, so no publish
    hits a shut-down context) and give 0.

    ``open_participant_first``: a hidden stand-in node (``_<logger_name>_starting``, no
    parameters, services or rosout) opens the process's DDS participant, which rmw creates
    with a context's first node, before the factories run; a factory that imports its module
    then has discovery done meanwhile (the controller's restart: twsbr_controller.controller_node).
    The stand-in goes once the nodes are built; the participant stays with them.
    """
    use_fastdds_profiles(os.environ)  # before the first participant reads it
    dump_stacks_on_sigusr1()
    args = list(argv) if argv is not None else sys.argv
    problem = startup_error(args)
    if problem is None:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except RCLError as exc:
            problem = one_line(exc)
    if problem is not None:
        print(f'{logger_name}: error: {problem}', file=sys.stderr)
        return EXIT_CONFIG_ERROR
    signals: list[int] = []
    previous = {
        s: signal.signal(s, lambda signum, frame: signals.append(signum))
        for s in (signal.SIGINT, signal.SIGTERM)
    }
    nodes: list[Node] = []
    opener = Node(f'_{logger_name}_starting', use_global_arguments=False, enable_rosout=False,
                  start_parameter_services=False) if open_participant_first else None
    try:
        try:
            for factory in factories:
                nodes.append(factory())
        except CONFIG_ERRORS as exc:
            rclpy.logging.get_logger(logger_name).error(f'invalid configuration: {one_line(exc)}')
            return EXIT_CONFIG_ERROR
        finally:
            if opener is not None:
                opener.destroy_node()
        # A steady no-op timer keeps the executor waking up even when no message arrives (the
        # end of a lockstep run): the EventsExecutor's bounded spin can otherwise block in C++
        # past its timeout, and the SIGINT/SIGTERM flag is only seen between spins.
        nodes[0].create_timer(WAKE_PERIOD_S, _no_op,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        executor = make_executor()
        # Composed nodes hand messages over while nobody else listens; a topic nobody
        # listens to costs no serialization.
        intraprocess.connect(nodes, executor)
        for node in nodes:
            executor.add_node(node)
        done = next((d for d in (getattr(n, 'done', None) for n in nodes) if d), None)
        done = done or Future()
        try:
            spin_until(executor, done, nodes[0].context, lambda: bool(signals))
            return int(done.result()) if done.done() else 0
        except (KeyboardInterrupt, ExternalShutdownException):
            return 0
        finally:
            executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_S)
    finally:
        for node, late in wait_for_acknowledgements(nodes):
            node.get_logger().warning(
                f'not acknowledged by every subscriber within {ACK_WAIT_S:g} s: '
                f'{", ".join(late)} (a subscriber may miss the last messages)')
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
