"""``twsbr-record``: record topics into a rosbag2 bag (MCAP or sqlite3), as ``ros2 bag record``.

::

    twsbr-record -o runs/bag1                         # the twsbr topics, MCAP
    twsbr-record -o runs/bag2 --storage sqlite3 --topics measured_positions /clock
    twsbr-record -o runs/bag3 --all                   # every topic, re-scanned each second

The bag is written with rosbags' :class:`rosbags.rosbag2.Writer`: metadata version 9 as Jazzy
writes it, the type name, type description hash (RIHS01) and message definition of every
topic, and the publishers' offered QoS profiles; ``ros2 bag info`` and MCAP viewers (Foxglove)
read it. Subscriptions are raw (``raw=True``): the CDR bytes that arrive are written as they
are, never deserialized. A topic enters the bag with its first message (so an absent optional
topic such as ``/diagnostics`` leaves no empty entry).

Messages lost on the way (a slow or broken link, a best-effort subscription, a publisher's
history overrun) are counted per topic from the DDS publication sequence numbers, which
number each writer's samples 1, 2, 3, ...: a jump is a message that never arrived
(:func:`count_sequence_gap`). A gap is warned about when it is seen (at most once a second
per topic) and the exit summary gives ``lost`` per topic (``-`` where it cannot be known: a
topic with several publishers, whose numbers interleave). ``--best-effort`` subscribes best
effort, for a recorder on another machine than the robot: it is then never sent a repair, so
it cannot make the robot's writers do any work for it (README, "Deploying on a robot").

SIGINT and SIGTERM stop the recording: messages already received are still written (for at
most :data:`DRAIN_S`), then the bag is closed cleanly (chunk index, summary and
``metadata.yaml`` written); rclpy's own signal handlers are disabled so nothing shuts the
context down first. On exit the number of messages received and written per topic goes to
stderr. DDS discovery follows the environment (``ROS_AUTOMATIC_DISCOVERY_RANGE``; the launcher
and the tests set ``LOCALHOST``); ROS arguments (``--ros-args -r __ns:=/robot``) are accepted.

With ``--ready-topic recorder_ready`` the recorder takes part in the simulator's lockstep
start-up handshake (parameter ``wait_for_monitor``): the simulator repeats sample 0 until a
recorder says, with a latched ``std_msgs/Empty``, that it received every topic of it, which
proves that every publisher-to-recorder link is matched, so no sample is lost.

Exit status: 0 when every received message was written, 1 when some were not (or the bag could
not be closed), 2 on bad arguments (e.g. the output exists).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rclpy.utilities import remove_ros_args
from std_msgs.msg import Empty

from twsbr_common import topics
from twsbr_common.qos import LATCHED_QOS
from twsbr_common.runtime import startup_error

from . import msgtypes

PROG = 'twsbr-record'

#: The twsbr graph's topics (relative names resolve in the recorder's namespace) and types.
DEFAULT_TOPICS: tuple[tuple[str, str], ...] = (
    (topics.MEASURED_POSITIONS, 'sensor_msgs/msg/JointState'),
    (topics.GROUND_TRUTH_STATE, 'sensor_msgs/msg/JointState'),
    (topics.GROUND_TRUTH_SLOPE, 'sensor_msgs/msg/JointState'),
    (topics.ESTIMATED_STATE, 'sensor_msgs/msg/JointState'),
    (topics.ESTIMATED_SLOPE, 'sensor_msgs/msg/JointState'),
    (topics.REFERENCE, 'trajectory_msgs/msg/JointTrajectory'),
    (topics.WHEEL_EFFORT_COMMANDS, 'std_msgs/msg/Float64MultiArray'),
    (topics.CONTROL_EFFORT, 'sensor_msgs/msg/JointState'),
    (topics.SLIDING_VARIABLES, 'sensor_msgs/msg/JointState'),
    (topics.CLOCK, 'rosgraph_msgs/msg/Clock'),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
)

#: Topics of one lockstep sample: with --ready-topic, one message on each (of those
#: recorded) means every link to the recorder is matched (as the launcher's monitor does).
READY_TOPICS: tuple[str, ...] = (
    topics.GROUND_TRUTH_STATE, topics.GROUND_TRUTH_SLOPE, topics.MEASURED_POSITIONS,
    topics.ESTIMATED_STATE, topics.ESTIMATED_SLOPE, topics.REFERENCE, topics.CONTROL_EFFORT,
    topics.SLIDING_VARIABLES,
)

EXIT_OK = 0
EXIT_LOST = 1
EXIT_USAGE = 2

STORAGES = ('mcap', 'sqlite3')
#: After SIGINT / SIGTERM, keep taking messages that already arrived for at most this long [s].
DRAIN_S = 0.5


@dataclasses.dataclass
class TopicStats:
    """Per-topic bookkeeping of the recorder."""

    type_name: str
    received: int = 0
    written: int = 0
    error: str | None = None
    connection: Any = None
    type_hash: str = ''
    hash_source: str = ''
    #: Messages that never arrived (gaps in the publication sequence numbers).
    lost: int = 0
    #: False once the numbers went backwards (several publishers, or one restarted): from
    #: then on ``lost`` is not known.
    lost_known: bool = True
    last_sequence: int | None = None
    gap_warned_at: float = -math.inf
    gap_unwarned: int = 0


def count_sequence_gap(stats: TopicStats, sequence: int | None) -> int:
    """Account for publication sequence number ``sequence`` of one message of a topic.

    Returns the number of messages missing right before it (0 for the first message, for a
    number the rmw does not give (None / 0) and once :attr:`TopicStats.lost_known` is false).
    Minimal on purpose: per-topic received vs expected, which a link-loss report needs.
    """
    if not sequence or not stats.lost_known:
        return 0
    last, stats.last_sequence = stats.last_sequence, sequence
    if last is None:
        return 0
    if sequence <= last:
        stats.lost_known = False
        return 0
    gap = sequence - last - 1
    stats.lost += gap
    return gap


def default_bag_name(now: datetime.datetime | None = None) -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS``, the name ``ros2 bag record`` gives a new bag."""
    now = now or datetime.datetime.now()
    return now.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


class Recorder(Node):
    """Raw subscriptions on the requested topics, each message written to ``writer``.

    Everything (subscriptions, graph scans, writes) happens in the executor's thread.

    Args:
        context: rclpy context.
        writer: an opened :class:`rosbags.rosbag2.Writer`.
        requested: topic names to record; ``None`` records every topic in the graph.
        known_types: type names of topics known up front (subscribed at once; the others
            when they show up in the graph).
        scan_period: seconds between graph scans for topics not yet subscribed.
        use_sim_time: stamp messages with the ROS clock (``/clock``), else wall time.
    """

    def __init__(
        self,
        context: Context,
        writer: Any,
        requested: Sequence[str] | None,
        known_types: dict[str, str],
        *,
        scan_period: float = 1.0,
        use_sim_time: bool = False,
        ready_topic: str | None = None,
        best_effort: bool = False,
    ) -> None:
        super().__init__('twsbr_record', context=context, start_parameter_services=False)
        self._best_effort = best_effort
        if use_sim_time:
            self.set_parameters([Parameter('use_sim_time', value=True)])
        self._writer = writer
        self._wall = not use_sim_time
        self.stats: dict[str, TopicStats] = {}
        self._subscriptions: list[Any] = []
        self._warned: set[str] = set()
        self._record_all = requested is None
        self._pending: dict[str, str | None] = {}
        for name in requested or ():
            resolved = self.resolve_topic_name(name)
            self._pending[resolved] = known_types.get(name) or known_types.get(resolved)
        for topic, type_name in list(self._pending.items()):
            if type_name is not None:
                self._subscribe(topic, type_name, [])
        # Ready handshake: one message on each lockstep sample topic -> std_msgs/Empty.
        self._ready_pub: Any = None
        self._ready_missing: set[str] = set()
        if ready_topic:
            self._ready_pub = self.create_publisher(Empty, ready_topic, LATCHED_QOS)
            wanted = {self.resolve_topic_name(t) for t in READY_TOPICS}
            self._ready_missing = wanted & (set(self._pending) if requested else wanted)
            if not self._ready_missing:
                self._ready_pub.publish(Empty())
        self._scan_timer = None
        if self._record_all or self._pending:
            self._scan()
            self._scan_timer = self.create_timer(scan_period, self._scan)

    # ----------------------------------------------------------------------------------
    def _now_ns(self) -> int:
        return time.time_ns() if self._wall else self.get_clock().now().nanoseconds

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _scan(self) -> None:
        """Subscribe to topics that appeared in the graph (pending ones, or all)."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.stats:
                continue
            if self._record_all:
                if topic_or_service_is_hidden(topic):
                    continue
            elif topic not in self._pending:
                continue
            if len(types) != 1:
                self._warn_once(topic, f'{topic} has several types {types}; not recorded')
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:  # subscribers only: wait until something publishes it
                continue
            self._subscribe(topic, types[0], [i.qos_profile for i in infos])
        done = not self._record_all and all(t in self.stats for t in self._pending)
        if done and self._scan_timer is not None:
            self._scan_timer.cancel()

    def _subscribe(self, topic: str, type_name: str, publisher_qos: list[Any]) -> None:
        try:
            cls = msgtypes.import_message_class(type_name)
        except msgtypes.TypeNameError as exc:
            self._warn_once(topic, f'{topic}: {exc}; not recorded')
            return
        type_name = msgtypes.type_name_of(cls)
        self.stats[topic] = TopicStats(type_name)
        sub = self.create_subscription(
            cls, topic, self._callback(topic),
            msgtypes.subscription_qos(publisher_qos, self._best_effort), raw=True
        )
        self._subscriptions.append(sub)
        self.get_logger().debug(f'subscribed to {topic} [{type_name}]')

    def _callback(self, topic: str) -> Callable[[bytes, dict[str, Any]], None]:
        stats = self.stats[topic]
        writer = self._writer

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            stamp = self._now_ns()
            stats.received += 1
            gap = count_sequence_gap(stats, info.get('publication_sequence_number'))
            if gap:
                self._report_gap(topic, stats, gap)
            try:
                if stats.connection is None:
                    stats.connection = self._add_connection(topic, stats)
                writer.write(stats.connection, stamp, data)
            except Exception as exc:
                if stats.error is None:
                    stats.error = f'{type(exc).__name__}: {exc}'
                    self.get_logger().error(f'{topic}: cannot write: {stats.error}')
                return
            stats.written += 1
            if self._ready_missing:
                self._mark_seen(topic)

        return on_message

    def _report_gap(self, topic: str, stats: TopicStats, gap: int) -> None:
        stats.gap_unwarned += gap
        now = time.monotonic()
        if now - stats.gap_warned_at >= 1.0:
            self.get_logger().warning(
                f'{topic}: {stats.gap_unwarned} messages lost (never arrived); '
                f'{stats.lost} so far'
            )
            stats.gap_warned_at = now
            stats.gap_unwarned = 0

    def _mark_seen(self, topic: str) -> None:
        self._ready_missing.discard(topic)
        if not self._ready_missing:
            self._ready_pub.publish(Empty())
            self.get_logger().info(
                f'every sample topic seen; published {self._ready_pub.topic_name}'
            )

    def _add_connection(self, topic: str, stats: TopicStats) -> Any:
        """Add ``topic`` to the bag: type, RIHS01 hash, definition, offered QoS."""
        infos = self.get_publishers_info_by_topic(topic)
        msgdef, computed = msgtypes.message_definition(stats.type_name)
        advertised = msgtypes.publisher_type_hash(infos)
        installed = msgtypes.installed_type_hash(stats.type_name)
        if advertised:
            stats.type_hash, stats.hash_source = advertised, 'publishers'
        elif installed:
            stats.type_hash, stats.hash_source = installed, 'installed interface'
        else:
            stats.type_hash, stats.hash_source = computed, 'rosbags typesys'
        local = installed or computed
        if local and stats.type_hash != local:
            self._warn_once(
                topic + '#hash',
                f'{topic}: publishers advertise {stats.type_hash} for {stats.type_name}, '
                f'the local definition hashes to {local}',
            )
        if len(infos) > 1:  # their sequence numbers interleave: no loss count
            stats.lost_known = False
        qos = [msgtypes.to_rosbags_qos(i.qos_profile) for i in infos]
        return self._writer.add_connection(
            topic,
            stats.type_name,
            msgdef=msgdef,
            rihs01=stats.type_hash,
            serialization_format='cdr',
            offered_qos_profiles=qos,
        )

    def stop(self) -> None:
        """Destroy the subscriptions: no callback runs after this returns."""
        if self._scan_timer is not None:
            self._scan_timer.cancel()
        for sub in self._subscriptions:
            self.destroy_subscription(sub)
        self._subscriptions.clear()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Record ROS 2 topics into a rosbag2 bag (MCAP or sqlite3), like '
        '`ros2 bag record`. Default: the twsbr topics ('
        + ', '.join(t for t, _ in DEFAULT_TOPICS) + ').',
        epilog='Stop with Ctrl-C (SIGINT) or SIGTERM: the bag is closed cleanly.',
    )
    which = parser.add_mutually_exclusive_group()
    which.add_argument('--topics', nargs='+', metavar='TOPIC',
                       help='record these topics instead (types taken from the graph)')
    which.add_argument('-a', '--all', action='store_true',
                       help='record every (non-hidden) topic, re-scanning the graph')
    parser.add_argument('-o', '--output', type=Path,
                        help='bag directory to create (default: ./rosbag2_<date>-<time>)')
    parser.add_argument('-s', '--storage', choices=STORAGES, default='mcap',
                        help='storage plugin (default: %(default)s)')
    parser.add_argument('--scan-period', type=float, default=1.0, metavar='S',
                        help='seconds between graph scans for new topics (default: %(default)s)')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='stamp messages with /clock time instead of wall time')
    parser.add_argument('--ready-topic', metavar='TOPIC',
                        help='publish std_msgs/Empty (reliable, transient local) on TOPIC once '
                        'a message arrived on each of the sample topics ('
                        + ', '.join(READY_TOPICS) + '): the simulator\'s lockstep start-up '
                        'handshake (topic recorder_ready, parameter wait_for_monitor)')
    parser.add_argument('--best-effort', action='store_true',
                        help='subscribe best effort: for a recorder on another machine than '
                        'the robot, which then never makes the robot repair what it missed '
                        '(what it misses is counted as lost)')
    return parser


class _Stop:
    """SIGINT / SIGTERM latch (Python-level handler: never interrupts a write half-way)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum: int | None = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
        self.event.set()


def format_summary(path: Path, storage: str, stats: dict[str, TopicStats], seconds: float) -> str:
    """The exit summary: per topic, messages received, written and lost on the way."""
    total_rx = sum(s.received for s in stats.values())
    total_wr = sum(s.written for s in stats.values())
    lines = [
        f'{PROG}: bag {path} ({storage}): {total_wr} of {total_rx} received messages written, '
        f'{len([s for s in stats.values() if s.written])} topics, {seconds:.1f} s'
    ]
    if stats:
        width = max(len('topic'), *(len(t) for t in stats))
        twidth = max(len('type'), *(len(s.type_name) for s in stats.values()))
        lines.append(f'  {"topic":<{width}}  {"type":<{twidth}}  {"received":>9}  {"written":>9}'
                     f'  {"lost":>7}')
        for topic in sorted(stats):
            s = stats[topic]
            note = f'  ERROR {s.error}' if s.error else ''
            lost = str(s.lost) if s.lost_known else '-'
            lines.append(
                f'  {topic:<{width}}  {s.type_name:<{twidth}}  {s.received:>9}  {s.written:>9}'
                f'  {lost:>7}' + note
            )
    return '\n'.join(lines)


def drain(executor: Any, node: Recorder, max_seconds: float = DRAIN_S) -> None:
    """Take what has already arrived (at most ``max_seconds``) before the bag is closed."""
    deadline = time.monotonic() + max_seconds
    while time.monotonic() < deadline:
        before = sum(s.received for s in node.stats.values())
        executor.spin_once(timeout_sec=0.02)
        if sum(s.received for s in node.stats.values()) == before:
            return


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-record``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    problem = startup_error(argv)  # bad environment value, unreadable params file
    if problem is not None:
        print(f'{PROG}: error: {problem}', file=sys.stderr)
        return EXIT_USAGE
    args = build_parser().parse_args(remove_ros_args([PROG, *argv])[1:])
    if args.scan_period <= 0:
        print(f'{PROG}: error: --scan-period must be > 0', file=sys.stderr)
        return EXIT_USAGE
    path: Path = args.output or Path(default_bag_name())
    if path.exists():
        print(f'{PROG}: error: output {path} exists already, not overwriting', file=sys.stderr)
        return EXIT_USAGE

    from rosbags.rosbag2 import StoragePlugin, Writer

    known = dict(DEFAULT_TOPICS)
    requested: list[str] | None
    if args.all:
        requested = None
    elif args.topics:
        requested = list(dict.fromkeys(args.topics))
    else:
        requested = [t for t, _ in DEFAULT_TOPICS]

    # Our handlers first, and rclpy's disabled: a signal only sets the latch, the loop below
    # then stops the subscriptions and closes the bag.
    stop = _Stop()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    writer: Any = None
    node: Recorder | None = None
    status = EXIT_OK
    start = time.monotonic()
    try:
        rclpy.init(args=[PROG, *argv], context=context,
                   signal_handler_options=SignalHandlerOptions.NO)
        storage = StoragePlugin.MCAP if args.storage == 'mcap' else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=storage)
        writer.set_custom_data('recorder', PROG)
        writer.open()
        node = Recorder(
            context, writer, requested, known,
            scan_period=args.scan_period, use_sim_time=args.use_sim_time,
            ready_topic=args.ready_topic, best_effort=args.best_effort,
        )
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        print(f'{PROG}: recording into {path} ({args.storage}); Ctrl-C to stop',
              file=sys.stderr, flush=True)
        while not stop.event.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.1)
        drain(executor, node)
        node.stop()
        executor.remove_node(node)
        executor.shutdown(timeout_sec=1.0)
    except Exception as exc:
        print(f'{PROG}: error: {type(exc).__name__}: {exc}', file=sys.stderr)
        status = EXIT_USAGE if writer is None or writer.storage is None else EXIT_LOST
    finally:
        if writer is not None and writer.storage is not None:
            try:
                writer.close()
            except Exception as exc:
                print(f'{PROG}: error: cannot close {path}: {exc}', file=sys.stderr)
                status = EXIT_LOST
        stats = node.stats if node is not None else {}
        if node is not None:
            node.destroy_node()
        context.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    if writer is not None and (path / 'metadata.yaml').exists():
        print(format_summary(path, args.storage, stats, time.monotonic() - start),
              file=sys.stderr, flush=True)
    if any(s.received != s.written for s in stats.values()):
        status = status or EXIT_LOST
    return status


if __name__ == '__main__':
    raise SystemExit(main())
