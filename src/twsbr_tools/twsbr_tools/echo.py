"""``twsbr-echo``: print the messages of a topic, like ``ros2 topic echo``.

::

    twsbr-echo measured_positions                  # YAML documents separated by ---
    twsbr-echo /clock --once                       # one message, then exit
    twsbr-echo estimated_state --csv header.stamp.sec,header.stamp.nanosec,position[1]
    twsbr-echo reference --type trajectory_msgs/msg/JointTrajectory --timeout 5

The message type of a twsbr topic is the topic contract's (:mod:`twsbr_tools.contract`),
of any other topic the type its publishers have, unless ``--type`` is given; until the topic
is published, echo waits. A topic whose publishers have several types is refused without
``--type``, except a twsbr topic: then only the contract's type is echoed, and a publisher of
another type (an impostor, say ``std_msgs/msg/String`` on ``measured_positions``) is named on
stderr and makes the exit status 3. The subscription is keep-last and reliable, or best effort
/ transient local when the publishers are (as ``ros2 topic echo`` adapts).
``--best-effort`` always subscribes best effort (on another machine than the robot: see
:func:`twsbr_tools.msgtypes.subscription_qos`).

``--csv FIELDS`` prints one line per message with the selected fields, comma-separated:
field names joined by ``.``, each optionally indexed with ``[i]`` (``[-1]`` = last), e.g.
``header.stamp.sec,position[1],points[0].positions[2]``; a field that is a sub-message or an
array expands to all its values; an index past the end prints an empty value.
``--csv-header`` first prints a header line: the selected paths, arrays expanded as in the
first message (``velocity[0],velocity[1],...``).

Exit status: 0 after ``--once`` or Ctrl-C, 1 when ``--timeout`` passed without a message,
2 on bad arguments (unknown type, bad field path, topic with several types), 3 when the topic
had publishers of a type other than the one echoed.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from collections.abc import Sequence
from types import FrameType
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from twsbr_common.runtime import startup_error

from . import contract, fields, msgtypes

PROG = 'twsbr-echo'
EXIT_OK = 0
EXIT_TIMEOUT = 1
EXIT_USAGE = 2
EXIT_TYPES = 3
#: Seconds between checks of the publishers' types once subscribed.
TYPE_CHECK_PERIOD_S = 1.0
#: Echo runs at least this long [s] before its last check of the publishers' types.
TYPE_SETTLE_S = 1.0


class _Finish(Exception):  # noqa: N818 (an outcome, not an error)
    """Ends the echo loop with an exit status and an optional message."""

    def __init__(self, status: int, text: str = '') -> None:
        super().__init__(text)
        self.status = status
        self.text = text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Print the messages of a ROS 2 topic (YAML, or selected fields as CSV).',
        epilog='Field syntax for --csv: names joined by ".", each optionally indexed with '
        '[i] ([-1] = last), comma-separated, e.g. header.stamp.sec,position[1]. A sub-message '
        'or array expands to all its values; an index past the end prints nothing.',
    )
    parser.add_argument('topic', help='topic name (relative names resolve in the namespace)')
    parser.add_argument('--type', help='message type, e.g. sensor_msgs/msg/JointState '
                        '(default: from the graph)')
    parser.add_argument('--once', action='store_true', help='exit after the first message')
    parser.add_argument('--csv', metavar='FIELDS', help='print these fields comma-separated')
    parser.add_argument('--csv-header', action='store_true',
                        help='with --csv: first print a header line of field paths')
    parser.add_argument('--best-effort', action='store_true',
                        help='subscribe best effort (from another machine than the robot: '
                        'never makes the robot repair what this echo missed)')
    parser.add_argument('--timeout', type=float, default=0.0, metavar='S',
                        help='exit with status 1 if no message came within S seconds '
                        '(default: wait forever)')
    return parser


class Echo(Node):
    """Subscribes once the type is known; prints each message."""

    def __init__(
        self,
        context: Context,
        topic: str,
        type_name: str | None,
        selection: list[tuple[str, tuple[fields.Step, ...]]] | None,
        once: bool,
        csv_header: bool,
        best_effort: bool = False,
    ) -> None:
        super().__init__('twsbr_echo', context=context, start_parameter_services=False)
        self.best_effort = best_effort
        self.topic = self.resolve_topic_name(topic)
        self.selection = selection
        self.once = once
        self.count = 0
        self.done: _Finish | None = None
        self._sub: Any = None
        self._cls: Any = None
        self._waiting_since = time.monotonic()
        self._warned = False
        self._csv_header = selection is not None and csv_header
        self._other_types = msgtypes.OtherTypePublishers()
        self._next_type_check = 0.0
        if type_name is None:
            type_name = contract.resolved(self.resolve_topic_name).get(self.topic)
        if type_name is not None:
            self._cls = msgtypes.import_message_class(type_name)
            self._try_subscribe()

    def _write(self, text: str) -> None:
        try:
            sys.stdout.write(text)
            sys.stdout.flush()
        except BrokenPipeError:  # e.g. `twsbr-echo ... | head`: stop quietly
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            os.close(devnull)
            self.done = _Finish(EXIT_OK)

    def poll(self) -> None:
        """Called between spins: subscribe once the type is known, then check the types."""
        if self.done is not None:
            return
        if self._sub is None:
            self._try_subscribe()
        elif time.monotonic() >= self._next_type_check:
            self.check_types()

    @property
    def other_types(self) -> set[str]:
        """Types of publishers on the topic that are not echoed."""
        return self._other_types.types

    def check_types(self) -> None:
        """Look for publishers of other types (once subscribed)."""
        if self._sub is not None:
            self._check_types(self.get_publishers_info_by_topic(self.topic))

    def _check_types(self, infos: list[Any]) -> None:
        """Name each publisher whose type is not the echoed one (once per type)."""
        self._next_type_check = time.monotonic() + TYPE_CHECK_PERIOD_S
        echoed = msgtypes.type_name_of(self._cls)
        for other, node in self._other_types.to_name(infos, echoed, time.monotonic()):
            print(f'{PROG}: warning: {self.topic} has a publisher of {other} '
                  f'(node {node}) besides {echoed}: its messages are NOT echoed',
                  file=sys.stderr, flush=True)

    def _try_subscribe(self) -> None:
        infos = self.get_publishers_info_by_topic(self.topic)
        if self._cls is None:
            types = sorted({i.topic_type for i in infos})
            if len(types) > 1:
                raise _Finish(EXIT_USAGE, f'{self.topic} has publishers of several types '
                              f'({", ".join(types)}); use --type')
            if not types:
                if not self._warned and time.monotonic() - self._waiting_since > 1.0:
                    self._warned = True
                    print(f'{PROG}: waiting for {self.topic} to be published...',
                          file=sys.stderr, flush=True)
                return
            self._cls = msgtypes.import_message_class(types[0])
        echoed = msgtypes.type_name_of(self._cls)
        same = [i for i in infos if i.topic_type == echoed]
        qos = msgtypes.subscription_qos([i.qos_profile for i in same], self.best_effort)
        self._sub = self.create_subscription(self._cls, self.topic, self._on_message, qos)
        self._check_types(infos)

    def _on_message(self, msg: Any) -> None:
        if self.done is not None:
            return
        if self.selection is not None:
            try:
                text = fields.csv_line(msg, self.selection) + '\n'
                if self._csv_header:  # names from the first message: arrays expanded
                    self._csv_header = False
                    text = fields.csv_header(msg, self.selection) + '\n' + text
            except fields.FieldError as exc:
                self.done = _Finish(EXIT_USAGE, str(exc))
                return
        else:
            text = fields.to_yaml(msg) + '---\n'
        self._write(text)
        self.count += 1
        if self.once and self.done is None:
            self.done = _Finish(EXIT_OK)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-echo``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    problem = startup_error(argv)  # bad environment value, unreadable params file
    if problem is not None:
        print(f'{PROG}: error: {problem}', file=sys.stderr)
        return EXIT_USAGE
    args = build_parser().parse_args(remove_ros_args([PROG, *argv])[1:])
    try:
        selection = fields.parse_fields(args.csv) if args.csv is not None else None
        type_name = msgtypes.normalize_type_name(args.type) if args.type else None
        if type_name is not None:
            msgtypes.import_message_class(type_name)
    except (fields.FieldError, msgtypes.TypeNameError) as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return EXIT_USAGE

    interrupted: list[int] = []

    def on_signal(signum: int, frame: FrameType | None) -> None:
        interrupted.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    node: Echo | None = None
    status = EXIT_OK
    try:
        rclpy.init(args=[PROG, *argv], context=context,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = Echo(context, args.topic, type_name, selection, args.once, args.csv_header,
                    args.best_effort)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        start = time.monotonic()
        while not interrupted and node.done is None and context.ok():
            node.poll()
            executor.spin_once(timeout_sec=0.05)
            if args.timeout > 0 and node.count == 0 and time.monotonic() - start > args.timeout:
                node.done = _Finish(
                    EXIT_TIMEOUT, f'no message on {node.topic} within {args.timeout:g} s'
                )
        # A last look at the publishers' types, once discovery had time to find them all
        # (--once may be done before the graph is fully known).
        while (time.monotonic() - start < TYPE_SETTLE_S and not interrupted
               and context.ok()):
            executor.spin_once(timeout_sec=0.05)
        node.check_types()
        if node.done is not None:
            status = node.done.status
            if node.done.text:
                print(f'{PROG}: {"error: " if status == EXIT_USAGE else ""}{node.done.text}',
                      file=sys.stderr)
        if node.other_types and status == EXIT_OK:
            print(f'{PROG}: error: {node.topic} had publishers of '
                  f'{", ".join(sorted(node.other_types))}, not echoed', file=sys.stderr)
            status = EXIT_TYPES
        executor.shutdown(timeout_sec=1.0)
    except _Finish as exc:
        print(f'{PROG}: error: {exc.text}', file=sys.stderr)
        status = exc.status
    except msgtypes.TypeNameError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        status = EXIT_USAGE
    finally:
        if node is not None:
            node.destroy_node()
        context.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return status


if __name__ == '__main__':
    raise SystemExit(main())
