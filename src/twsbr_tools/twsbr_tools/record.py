"""``twsbr-record``: record topics into a rosbag2 bag (MCAP or sqlite3), as ``ros2 bag record``.

::

    twsbr-record -o runs/bag1                         # the twsbr topics, MCAP
    twsbr-record -o runs/bag2 --storage sqlite3 --topics measured_positions /clock
    twsbr-record -o runs/bag3 --all                   # every topic, re-scanned each second
    twsbr-record --reindex runs/bag1                  # complete a bag whose recorder was killed

The bag is what Jazzy's rosbag2 writes (:mod:`twsbr_tools.bagwriter`): metadata version 9,
``ros_distro`` from ``ROS_DISTRO`` (default ``jazzy``), per topic the type, the type
description hash (RIHS01), the message definition and the publishers' offered QoS profiles
(on MCAP channels too, with ``topic_type_hash``). Subscriptions are raw: the CDR bytes that
arrive are written as they are. A topic enters the bag with its first message.
``--best-effort`` subscribes best effort, for a recorder on another machine than the robot: it
is then never sent a repair, so it cannot make the robot's writers do any work for it (README,
"Deploying on a robot"); what it misses is counted as lost.

**Types.** The twsbr topics always carry the type of the topic contract
(:mod:`twsbr_tools.contract`), never the first type seen in the graph: a publisher of another
type on one of them (an impostor) is not recorded, and said so, loudly. With ``--all`` a
topic outside the contract with publishers of several types is not recorded at all.

**Loss.** Nothing is lost silently. Per topic the recorder counts messages it never got:
gaps in the publisher's DDS sequence numbers (single-publisher topics), samples DDS reports
lost, and with ``--check-stamps`` (a lockstep graph: one message per sample stamp on every
sample topic) the stamps one sample topic lacks that another has. The summary has a ``lost``
column and the exit status is 1 when anything was lost.

**Durability.** Data goes to the file at least every 0.5 s (an MCAP chunk and its index, a
committed sqlite3 transaction), so a recorder killed with SIGKILL loses at most that; such a
bag has no ``metadata.yaml`` until ``twsbr-record --reindex BAG`` (:mod:`twsbr_tools.reindex`)
completes it. A recorder that cannot start leaves nothing on disk.

SIGINT and SIGTERM stop the recording: messages that had arrived by then are still taken
(until none of them came for :data:`DRAIN_IDLE_S`, at most :data:`DRAIN_MAX_S`: a recorder
that fell behind its graph catches up), then the bag is closed (MCAP
summary and footer, ``metadata.yaml``); rclpy's own signal handlers are disabled so nothing
shuts the context down first. On exit the messages received, written and lost per topic go to
stderr. DDS discovery follows the environment (``ROS_AUTOMATIC_DISCOVERY_RANGE``); ROS
arguments (``--ros-args -r __ns:=/robot``) are accepted.

With ``--ready-topic recorder_ready`` the recorder takes part in the simulator's lockstep
start-up handshake (parameter ``wait_for_monitor``): the simulator repeats sample 0 until a
recorder says, with a latched ``std_msgs/Empty``, that it received every topic of it, which
proves that every publisher-to-recorder link is matched, so no sample is lost.

Exit status: 0 when every message was recorded; 1 when messages were lost or not written (or
the bag could not be closed); 2 on bad arguments or when the recorder cannot start (e.g. the
output exists); 3 when publishers of a type other than the recorded one were left out.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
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
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rclpy.utilities import remove_ros_args
from std_msgs.msg import Empty

from twsbr_common import topics
from twsbr_common.cdr import cdr_stamp_ns
from twsbr_common.qos import LATCHED_QOS
from twsbr_common.runtime import dump_stacks_on_sigusr1, startup_error

from . import bagwriter, contract, msgtypes
from .loss import SequenceGaps, StampAudit

PROG = 'twsbr-record'

#: The twsbr graph's topics (relative names resolve in the recorder's namespace) and types.
DEFAULT_TOPICS: tuple[tuple[str, str], ...] = tuple(contract.TOPIC_TYPES.items())

#: Topics of one lockstep sample: with --ready-topic, one message on each (of those
#: recorded) means every link to the recorder is matched (as the launcher's monitor does).
READY_TOPICS: tuple[str, ...] = (*contract.STAMPED_SAMPLE_TOPICS, topics.WHEEL_EFFORT_COMMANDS)

EXIT_OK = 0
EXIT_LOST = 1
EXIT_USAGE = 2
EXIT_TYPES = 3

STORAGES = bagwriter.STORAGES
#: Largest ROS domain ID the DDS port mapping allows (default port base 7400).
MAX_DOMAIN_ID = 232
#: After SIGINT / SIGTERM, keep taking messages until none came for this long [s] ...
DRAIN_IDLE_S = 0.3
#: ... or at most this long [s] (a recorder that lags its graph by seconds catches up).
DRAIN_MAX_S = 20.0


@dataclasses.dataclass
class TopicStats:
    """Per-topic bookkeeping of the recorder."""

    type_name: str
    received: int = 0
    written: int = 0
    error: str | None = None
    handle: int | None = None
    type_hash: str = ''
    hash_source: str = ''
    sequence: SequenceGaps = dataclasses.field(default_factory=SequenceGaps)
    #: Samples the rmw reported lost (``message_lost`` events).
    dds_lost: int = 0
    #: Sample stamps other sample topics have and this one lacks (``--check-stamps``).
    stamp_lost: int = 0
    #: Publishers on the topic of types that are not recorded (impostors).
    others: msgtypes.OtherTypePublishers = dataclasses.field(
        default_factory=msgtypes.OtherTypePublishers)

    @property
    def lost(self) -> int:
        """Messages published but not received (the largest of the independent counts)."""
        return max(self.sequence.missing, self.dds_lost, self.stamp_lost)


def default_bag_name(now: datetime.datetime | None = None) -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS``, the name ``ros2 bag record`` gives a new bag."""
    now = now or datetime.datetime.now()
    return now.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


class Recorder(Node):
    """Raw subscriptions on the requested topics, each message written to ``writer``.

    Everything (subscriptions, graph scans, writes) happens in the executor's thread; the
    writer may be opened after the node is built (no callback runs before the first spin).

    Args:
        context: rclpy context.
        writer: a :class:`~twsbr_tools.bagwriter.BagWriter`, open before the first spin.
        requested: topic names to record; ``None`` records every topic in the graph.
        scan_period: seconds between graph scans (new topics, publishers of other types).
        use_sim_time: stamp messages with the ROS clock (``/clock``), else wall time.
        ready_topic: see the module docs.
        check_stamps: audit the sample stamps (see the module docs).
    """

    def __init__(
        self,
        context: Context,
        writer: bagwriter.BagWriter,
        requested: Sequence[str] | None,
        *,
        scan_period: float = 1.0,
        use_sim_time: bool = False,
        ready_topic: str | None = None,
        check_stamps: bool = False,
        best_effort: bool = False,
        message_info: bool = True,
    ) -> None:
        super().__init__('twsbr_record', context=context, start_parameter_services=False)
        self._best_effort = best_effort
        #: False: callbacks without rclpy's message info, for rclpy's EventsExecutor, which
        #: fails on them (rclpy 7.1); no sequence-number gaps nor receive/source stamps then.
        self._message_info = message_info
        if use_sim_time:
            self.set_parameters([Parameter('use_sim_time', value=True)])
        self._writer = writer
        self._wall = not use_sim_time
        self.stats: dict[str, TopicStats] = {}
        #: Topics left out because their publishers have several types: topic -> types.
        self.unrecorded: dict[str, list[str]] = {}
        self._record_subs: list[Any] = []
        self._warned: set[str] = set()
        #: Wall time [ns] of the stop request, and the messages that had arrived before it and
        #: were taken since (see :func:`drain`).
        self.stop_ns: int | None = None
        self.taken_after_stop = 0
        self._record_all = requested is None
        self._contract = contract.resolved(self.resolve_topic_name)
        self._pending: set[str] = set()
        wanted = self._contract if requested is None else {
            self.resolve_topic_name(name): None for name in requested
        }
        sample_topics = {self.resolve_topic_name(t) for t in contract.STAMPED_SAMPLE_TOPICS}
        self.audit = StampAudit(sample_topics & set(wanted)) if check_stamps else None
        for topic in wanted:
            if topic in self._contract:
                self._subscribe(topic, self._contract[topic])
            else:
                self._pending.add(topic)
        # Ready handshake: one message on each lockstep sample topic -> std_msgs/Empty.
        self._ready_pub: Any = None
        self._ready_missing: set[str] = set()
        if ready_topic:
            self._ready_pub = self.create_publisher(Empty, ready_topic, LATCHED_QOS)
            ready = {self.resolve_topic_name(t) for t in READY_TOPICS}
            self._ready_missing = ready & set(self.stats)
            if not self._ready_missing:
                self._ready_pub.publish(Empty())
        self._scan()
        self._scan_timer = self.create_timer(scan_period, self._scan)

    # ----------------------------------------------------------------------------------
    def _now_ns(self) -> int:
        return time.time_ns() if self._wall else self.get_clock().now().nanoseconds

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _error_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().error(text)

    def _scan(self) -> None:
        """Subscribe to topics that appeared in the graph; find publishers of other types."""
        for topic, _types in self.get_topic_names_and_types():
            if topic in self.stats:
                self._check_publisher_types(topic)
                continue
            if self._record_all:
                if topic_or_service_is_hidden(topic):
                    continue
            elif topic not in self._pending:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:  # subscribers only: wait until something publishes it
                continue
            types = sorted({i.topic_type for i in infos})
            if len(types) != 1:
                if topic not in self.unrecorded:
                    self.unrecorded[topic] = types
                    self.get_logger().error(
                        f'{topic} has publishers of several types ({", ".join(types)}) and is '
                        'not in the twsbr topic contract: NOT RECORDED')
                continue
            self._subscribe(topic, types[0])
            self._pending.discard(topic)

    def _check_publisher_types(self, topic: str) -> None:
        stats = self.stats[topic]
        infos = self.get_publishers_info_by_topic(topic)
        for other, node in stats.others.to_name(infos, stats.type_name, time.monotonic()):
            self.get_logger().error(
                f'{topic}: a publisher of {other} (node {node}) besides the recorded type '
                f'{stats.type_name}: its messages are NOT recorded')

    def _subscribe(self, topic: str, type_name: str) -> None:
        try:
            cls = msgtypes.import_message_class(type_name)
        except msgtypes.TypeNameError as exc:
            self._warn_once(topic, f'{topic}: {exc}; not recorded')
            return
        type_name = msgtypes.type_name_of(cls)
        stats = self.stats[topic] = TopicStats(type_name)
        infos = [i for i in self.get_publishers_info_by_topic(topic) if i.topic_type == type_name]

        def on_lost(event: Any) -> None:
            stats.dds_lost += int(event.total_count_change)

        cell: list[Any] = []  # the subscription, for its publisher count
        sub = self.create_subscription(
            cls, topic, self._callback(topic, stats, cell),
            msgtypes.subscription_qos([i.qos_profile for i in infos], self._best_effort),
            raw=True, event_callbacks=SubscriptionEventCallbacks(message_lost=on_lost),
        )
        cell.append(sub)
        self._record_subs.append(sub)
        self.get_logger().debug(f'subscribed to {topic} [{type_name}]')

    def _callback(self, topic: str, stats: TopicStats,
                  cell: list[Any]) -> Callable[[bytes, Any], None]:
        """The raw callback of ``topic``; it takes (CDR bytes, message info)."""
        writer = self._writer
        sequence = stats.sequence
        audit = self.audit if self.audit is not None and topic in self.audit.stamps else None

        if not self._message_info:
            sequence.enabled = False

            def without_info(data: bytes) -> None:
                on_message(data, {})

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            stamp = self._now_ns()
            stats.received += 1
            if self.stop_ns is not None and (info.get('received_timestamp') or 0) <= self.stop_ns:
                self.taken_after_stop += 1  # arrived before the stop: drain() waits for these
            seq = info.get('publication_sequence_number')
            if sequence.enabled and cell[0].get_publisher_count() > 1:
                sequence.enabled = False  # several writers: their numbers interleave
            if sequence.observe(seq):
                self.get_logger().warning(
                    f'{topic}: {sequence.missing} messages lost so far (publisher sequence '
                    f'jumped to {seq})', throttle_duration_sec=1.0)
            if audit is not None:
                ns = cdr_stamp_ns(data)
                if ns is not None:
                    audit.add(topic, ns)
            try:
                if stats.handle is None:
                    stats.handle = self._add_topic(topic, stats)
                writer.write(stats.handle, stamp, data, info.get('source_timestamp') or 0,
                             seq or 0)
            except Exception as exc:
                if stats.error is None:
                    stats.error = f'{type(exc).__name__}: {exc}'
                    self.get_logger().error(f'{topic}: cannot write: {stats.error}')
                return
            stats.written += 1
            if self._ready_missing:
                self._mark_seen(topic)

        return on_message if self._message_info else without_info

    def _mark_seen(self, topic: str) -> None:
        self._ready_missing.discard(topic)
        if not self._ready_missing:
            self._ready_pub.publish(Empty())
            self.get_logger().info(
                f'every sample topic seen; published {self._ready_pub.topic_name}'
            )

    def _add_topic(self, topic: str, stats: TopicStats) -> int:
        """Add ``topic`` to the bag: type, RIHS01 hash, definition, offered QoS."""
        infos = [i for i in self.get_publishers_info_by_topic(topic)
                 if i.topic_type == stats.type_name]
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
        return self._writer.add_topic(bagwriter.TopicMetadata(
            name=topic,
            type=stats.type_name,
            type_description_hash=stats.type_hash,
            offered_qos_profiles=[msgtypes.jazzy_qos(i.qos_profile) for i in infos],
            message_definition=msgdef,
        ))

    def received(self) -> int:
        return sum(s.received for s in self.stats.values())

    def finish_audit(self) -> None:
        """Turn the stamp audit into per-topic ``stamp_lost`` counts."""
        if self.audit is not None:
            for topic, n in self.audit.missing().items():
                self.stats[topic].stamp_lost = n

    def stop(self) -> None:
        """Destroy the subscriptions: no callback runs after this returns."""
        self._scan_timer.cancel()
        for sub in self._record_subs:
            self.destroy_subscription(sub)
        self._record_subs.clear()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Record ROS 2 topics into a rosbag2 bag (MCAP or sqlite3), like '
        '`ros2 bag record`. Default: the twsbr topics ('
        + ', '.join(t for t, _ in DEFAULT_TOPICS) + ').',
        epilog='Stop with Ctrl-C (SIGINT) or SIGTERM: the bag is closed cleanly. Exit status: '
        '0 all recorded, 1 messages lost, 2 bad arguments / cannot start, 3 publishers of '
        'another type left out.',
    )
    which = parser.add_mutually_exclusive_group()
    which.add_argument('--topics', nargs='+', metavar='TOPIC',
                       help='record these topics instead (twsbr topics with the contract\'s '
                       'type, others with the type their publishers have)')
    which.add_argument('-a', '--all', action='store_true',
                       help='record every (non-hidden) topic, re-scanning the graph')
    which.add_argument('--reindex', type=Path, metavar='BAG',
                       help='do not record: rebuild metadata.yaml and a readable storage file '
                       'of a bag whose recorder was killed (like `ros2 bag reindex`)')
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
    parser.add_argument('--check-stamps', action='store_true',
                        help='lockstep graph: every sample topic has one message per sample '
                        'stamp; count the stamps a topic lacks that another has as lost')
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
    """The exit summary: per topic, messages received, written and lost."""
    total_rx = sum(s.received for s in stats.values())
    total_wr = sum(s.written for s in stats.values())
    total_lost = sum(s.lost for s in stats.values())
    lines = [
        f'{PROG}: bag {path} ({storage}): {total_wr} of {total_rx} received messages written, '
        f'{total_lost} lost, {len([s for s in stats.values() if s.written])} topics, '
        f'{seconds:.1f} s'
    ]
    if stats:
        width = max(len('topic'), *(len(t) for t in stats))
        twidth = max(len('type'), *(len(s.type_name) for s in stats.values()))
        lines.append(f'  {"topic":<{width}}  {"type":<{twidth}}  {"received":>9}  '
                     f'{"lost":>6}  {"written":>9}')
        for topic in sorted(stats):
            s = stats[topic]
            note = f'  ERROR {s.error}' if s.error else ''
            if s.others.types:
                note += f'  (not recorded: publishers of {", ".join(sorted(s.others.types))})'
            lines.append(
                f'  {topic:<{width}}  {s.type_name:<{twidth}}  {s.received:>9}  {s.lost:>6}  '
                f'{s.written:>9}' + note
            )
    return '\n'.join(lines)


def loss_lines(stats: dict[str, TopicStats], unrecorded: dict[str, list[str]]) -> list[str]:
    """One line per topic with lost messages or publishers left out (for stderr)."""
    out = []
    for topic in sorted(stats):
        s = stats[topic]
        if s.lost:
            how = [f'{n} {what}' for n, what in (
                (s.sequence.missing, 'publisher sequence numbers skipped'),
                (s.stamp_lost, 'sample stamps other sample topics have'),
                (s.dds_lost, 'reported lost by DDS')) if n]
            out.append(f'{PROG}: LOST {s.lost} messages on {topic} ({"; ".join(how)})')
        if s.received != s.written:
            out.append(f'{PROG}: NOT WRITTEN {s.received - s.written} of {s.received} '
                       f'messages on {topic}')
        if s.others.types:
            out.append(f'{PROG}: {topic}: publishers of {", ".join(sorted(s.others.types))} '
                       f'were NOT recorded (only {s.type_name})')
    for topic, types in sorted(unrecorded.items()):
        out.append(f'{PROG}: {topic}: NOT RECORDED, publishers of several types '
                   f'({", ".join(types)})')
    return out


def drain(executor: Any, node: Recorder, writer: bagwriter.BagWriter,
          idle_s: float = DRAIN_IDLE_S, max_s: float = DRAIN_MAX_S) -> bool:
    """Take what had arrived when the stop came, until none of it came for ``idle_s``.

    Messages that arrive after the stop are written too while draining, but not waited for
    (a graph that goes on publishing does not hold the recorder up). At most ``max_s``;
    returns False if it was still taking older messages then.
    """
    node.stop_ns = time.time_ns()  # the rmw's receive stamps are wall time
    start = time.monotonic()
    last_change, before = start, node.taken_after_stop
    while True:
        executor.spin_once(timeout_sec=0.05)
        writer.flush_if_due()
        now, taken = time.monotonic(), node.taken_after_stop
        if taken != before:
            last_change, before = now, taken
        elif now - last_change >= idle_s:
            return True
        if now - start > max_s:
            return False


def reindex_main(bag: Path) -> int:
    from .reindex import ReindexError, reindex

    try:
        result = reindex(bag, reindexed_by=f'{PROG} --reindex')
    except ReindexError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    note = ''
    if result.truncated:
        note = ('; the file ended inside a record (cut off when the recorder was killed): '
                'that last unflushed part is lost')
    elif result.was_closed:
        note = '; it had been closed cleanly'
    print(f'{PROG}: reindexed {bag} ({result.storage}): {result.message_count} messages on '
          f'{len(result.topics)} topics{note}', file=sys.stderr)
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-record``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        own_args = remove_ros_args([PROG, *argv])[1:]
    except Exception as exc:  # rclpy's RCLInvalidROSArgsError
        print(f'{PROG}: error: bad ROS arguments: {" ".join(str(exc).split())}',
              file=sys.stderr)
        return EXIT_USAGE
    args = build_parser().parse_args(own_args)
    if args.reindex is not None:  # offline: no ROS, no environment checks
        return reindex_main(args.reindex)
    problem = startup_error(argv)  # bad environment value, unreadable params file
    if problem is not None:
        print(f'{PROG}: error: {problem}', file=sys.stderr)
        return EXIT_USAGE
    if args.scan_period <= 0:
        print(f'{PROG}: error: --scan-period must be > 0', file=sys.stderr)
        return EXIT_USAGE
    domain = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if domain and not (domain.isdigit() and int(domain) <= MAX_DOMAIN_ID):
        # Fast DDS would end the process from inside the participant's creation.
        print(f'{PROG}: error: ROS_DOMAIN_ID must be an integer 0..{MAX_DOMAIN_ID} (the DDS '
              f'port mapping), got {domain!r}', file=sys.stderr)
        return EXIT_USAGE
    path: Path = args.output or Path(default_bag_name())
    if path.exists():
        print(f'{PROG}: error: output {path} exists already, not overwriting', file=sys.stderr)
        return EXIT_USAGE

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
    dump_stacks_on_sigusr1()  # as every node: a recorder hung at shutdown says where
    context = Context()
    writer = bagwriter.BagWriter(path, args.storage, custom_data={'recorder': PROG},
                                 library=PROG)
    node: Recorder | None = None
    status = EXIT_OK
    start = time.monotonic()
    try:
        # Everything that can fail at start-up happens before the bag exists on disk.
        try:
            rclpy.init(args=[PROG, *argv], context=context,
                       signal_handler_options=SignalHandlerOptions.NO)
            node = Recorder(
                context, writer, requested, scan_period=args.scan_period,
                use_sim_time=args.use_sim_time, ready_topic=args.ready_topic,
                check_stamps=args.check_stamps, best_effort=args.best_effort,
            )
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            writer.open()
        except Exception as exc:
            print(f'{PROG}: error: cannot start: {" ".join(f"{type(exc).__name__}: {exc}".split())}'
                  f'; nothing recorded', file=sys.stderr)
            return EXIT_USAGE
        print(f'{PROG}: recording into {path} ({args.storage}); Ctrl-C to stop',
              file=sys.stderr, flush=True)
        try:
            while not stop.event.is_set() and context.ok():
                executor.spin_once(timeout_sec=0.1)
                writer.flush_if_due()
            if not drain(executor, node, writer):
                print(f'{PROG}: still receiving after {DRAIN_MAX_S:g} s of draining; closing',
                      file=sys.stderr)
            node.stop()
            executor.remove_node(node)
            executor.shutdown(timeout_sec=1.0)
        except Exception as exc:
            print(f'{PROG}: error: {type(exc).__name__}: {exc}', file=sys.stderr)
            status = EXIT_LOST
        node.finish_audit()
        try:
            writer.close()
        except Exception as exc:
            print(f'{PROG}: error: cannot close {path}: {exc}', file=sys.stderr)
            writer.abort()
            status = EXIT_LOST
    finally:
        if writer.is_open:
            writer.abort()
        if node is not None:
            node.destroy_node()
        context.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    stats = node.stats
    print(format_summary(path, args.storage, stats, time.monotonic() - start),
          file=sys.stderr, flush=True)
    problems = loss_lines(stats, node.unrecorded)
    for line in problems:
        print(line, file=sys.stderr, flush=True)
    if any(s.lost or s.received != s.written or s.error for s in stats.values()):
        status = status or EXIT_LOST
    elif problems:
        status = status or EXIT_TYPES
    return status


if __name__ == '__main__':
    raise SystemExit(main())
