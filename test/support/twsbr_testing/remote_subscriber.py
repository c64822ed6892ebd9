"""A laptop-side subscriber of the network bed that can be made slow, or stop reading.

::

    python -m twsbr_testing.remote_subscriber --reliability reliable --depth 1000

subscribes to the topics of the control loop (each hop's publisher: simulator, observer,
reference, controller) with the given QoS, or, with ``--reliability tools``, with the QoS
the twsbr tools choose for these publishers (with ``--best-effort``: as the tools'
``--best-effort``). Commands on stdin, one per line:

``sub`` / ``unsub``
    create / destroy the subscriptions (none at start): the reader appears / is gone;
``sleep S``
    from now on every callback sleeps S seconds (0: none): a deliberately slow reader;
``spin off`` / ``spin on``
    the executor stops / resumes spinning: DDS still receives, nobody takes the messages;
``quit``
    exit (also on SIGINT / SIGTERM or end of input).

A stalled reader in the strict sense (its DDS threads frozen too, no acknowledgements) is this
process under SIGSTOP, sent by the bed. On exit prints one JSON line: messages taken per topic.
"""

from __future__ import annotations

import argparse
import json
import queue
import signal
import sys
import threading
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from twsbr_common import topics
from twsbr_tools import msgtypes
from twsbr_tools.record import DEFAULT_TOPICS

#: The loop's topics: measurement -> estimate -> reference -> command, with their types.
LOOP_TOPICS = (topics.MEASURED_POSITIONS, topics.ESTIMATED_STATE, topics.ESTIMATED_SLOPE,
               topics.REFERENCE, topics.WHEEL_EFFORT_COMMANDS, topics.CONTROL_EFFORT)
SAMPLE_TOPICS = tuple((t, ty) for t, ty in DEFAULT_TOPICS if t in LOOP_TOPICS)


class RemoteSubscriber(Node):
    """Counts what it takes; its callbacks sleep :attr:`delay_s` each."""

    def __init__(self, qos: QoSProfile) -> None:
        super().__init__('twsbr_remote_subscriber')
        self.delay_s = 0.0
        self.counts = {topic: 0 for topic, _ in SAMPLE_TOPICS}
        self._qos = qos
        self._subs: list[object] = []

    def subscribe(self) -> None:
        if not self._subs:
            for topic, type_name in SAMPLE_TOPICS:
                cls = msgtypes.import_message_class(type_name)
                self._subs.append(
                    self.create_subscription(cls, topic, self._callback(topic), self._qos, raw=True)
                )

    def unsubscribe(self) -> None:
        while self._subs:
            self.destroy_subscription(self._subs.pop())

    def _callback(self, topic: str):  # noqa: ANN202
        def on_message(data: bytes) -> None:
            self.counts[topic] += 1
            if self.delay_s > 0:
                time.sleep(self.delay_s)

        return on_message


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('--reliability', choices=('tools', 'reliable', 'best_effort'),
                        default='tools')
    parser.add_argument('--depth', type=int, default=1000)
    parser.add_argument('--best-effort', action='store_true')
    args = parser.parse_args()
    qos = msgtypes.subscription_qos([], args.best_effort)
    if args.reliability != 'tools':
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=args.depth,
                         reliability=ReliabilityPolicy.RELIABLE if args.reliability == 'reliable'
                         else ReliabilityPolicy.BEST_EFFORT)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda signum, frame: stop.set())
    node = RemoteSubscriber(qos)
    commands: queue.SimpleQueue[list[str]] = queue.SimpleQueue()

    def read_commands() -> None:
        for line in sys.stdin:
            if line.split():
                commands.put(line.split())
        commands.put(['quit'])

    threading.Thread(target=read_commands, daemon=True).start()
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    spinning = True
    while not stop.is_set():
        # Commands are handled here, between spins: subscriptions change in this thread only.
        while not commands.empty():
            words = commands.get()
            if words == ['sub']:
                node.subscribe()
            elif words == ['unsub']:
                node.unsubscribe()
            elif words[0] == 'sleep':
                node.delay_s = float(words[1])
            elif words in (['spin', 'off'], ['spin', 'on']):
                spinning = words[1] == 'on'
            elif words == ['quit']:
                stop.set()
        if spinning:
            executor.spin_once(timeout_sec=0.05)
        else:
            stop.wait(0.05)
    print(json.dumps(node.counts), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
