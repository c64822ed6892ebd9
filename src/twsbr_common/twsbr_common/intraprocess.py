"""In-process delivery between composed nodes (``twsbr-container``, ``twsbr-launch --composed``).

rclpy has no intra-process transport: a message from one node of a process to another is
serialized, written to the middleware, taken and deserialized into a new message object, about
30 us per hop with ``JointState`` (issue 13's ping-pong), seven hops per lockstep step. rclcpp
hands the object over instead; :func:`connect` does the same for a list of rclpy nodes that one
executor spins.

:func:`connect` links each volatile publisher of the nodes to the subscriptions of the same
topic and type among them. Its ``publish(msg)`` then asks the middleware how many
subscriptions are matched: when they are only these local ones, the message object goes to
them through one FIFO queue, drained by a task of the executor (a raw subscription, such as
the launcher's monitor's, gets ``rclpy.serialization.serialize_message(msg)``, what a raw take
gives, or the object through its callback's :data:`LOCAL_CALLBACK`). As soon as any other
subscription is matched (a recorder, a node in another process, another RMW), the message
goes through the middleware as before and the local subscriptions get it from there, as if
:func:`connect` had not been called. So the topic contract is unchanged: whoever subscribes
sees every message from then on, as with any volatile topic.

The object is handed over, not copied: a subscription callback must not keep it past its
return (the twsbr nodes copy the numbers they keep). The twsbr nodes refill an outgoing
message (stamp in place, arrays rebound) only in a later callback, which the executor runs
after the queue's earlier entries: the drain runs until the queue is empty, or for at most
:data:`DRAIN_BATCH` entries, then lets the executor run its other events (timers, services,
Ctrl-C) before going on, which a lockstep graph, whose loop never empties the queue, needs.
Those other events do not refill a queued message: a real-time tick's chain is about ten
entries, drained before the next tick, and in lockstep the simulator's watchdog only
republishes a stalled sample as it is.
(The EventsExecutor has no guard conditions; its tasks cost about 8 us each, one per drain.)

A publisher nobody is matched to (no local subscription and no other, e.g. the controller's
``sliding_variables`` without a recorder) sends nothing: a volatile sample with no reader
reaches nobody, and skipping it saves its serialization and write (12-18 us,
bench/hot_path.py), as :func:`twsbr_common.runtime.publish_if_heard` does for ``/clock`` and
the ground truth. So :func:`connect` is worth calling for a node alone too (``run_node``
does).

Subscriptions whose callback takes message info are left to the middleware (none of the
nodes' does), and so are latched (transient-local) publishers, whose late joiners must find
the message in the middleware's history.
"""

from __future__ import annotations

import inspect
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.subscription import Subscription

from .executors import intraprocess_enabled

#: A raw subscription's callback with this attribute (a function of the message object) is
#: handed the object through it instead of the serialized bytes, which cost a serialization
#: per message; the launcher's monitor copies what it keeps.
LOCAL_CALLBACK = 'local_callback'
#: Entries one drain delivers before the executor's other events get their turn.
DRAIN_BATCH = 256


def _takes_message_only(callback: Callable[..., Any]) -> bool:
    try:
        parameters = inspect.signature(callback).parameters.values()
    except (TypeError, ValueError):
        return False
    positional = [p for p in parameters
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional) == 1


class LocalBus:
    """The FIFO queue of in-process deliveries and the executor task that drains it.

    ``deliveries``: counted per topic name, the messages handed over in the process (for
    benches and tests; the middleware path is not counted here).
    """

    def __init__(self, executor: Executor, node: Node) -> None:
        self._queue: deque[tuple[LocalPublisher, Any]] = deque()
        self._executor = executor
        self._node = node
        self._error: BaseException | None = None
        self.deliveries: dict[str, int] = {}

    def post(self, publisher: LocalPublisher, message: Any) -> None:
        """Queue ``message`` of ``publisher`` for its local subscriptions (the executor
        delivers the queue in order)."""
        if not self._queue:
            self._executor.create_task(self._drain)
        self._queue.append((publisher, message))

    def _drain(self) -> None:
        queue = self._queue
        try:
            for _ in range(DRAIN_BATCH):
                if not queue:
                    return
                publisher, message = queue[0]  # kept queued meanwhile: posts need no task
                try:
                    publisher.deliver(message)
                finally:
                    queue.popleft()
        except BaseException as exc:  # noqa: BLE001 - raised again below, from a timer
            # An exception out of an EventsExecutor task crashes the process (rclpy 7.1:
            # SIGSEGV); out of a timer it stops the spin, as a subscription callback's does.
            self._error = exc
            self._node.create_timer(0.0, self._raise)
        finally:
            if queue and self._error is None:
                self._executor.create_task(self._drain)

    def _raise(self) -> None:
        error, self._error = self._error, None
        if error is not None:
            raise error


class LocalPublisher:
    """``publish`` of one publisher linked to local subscriptions (see the module doc)."""

    def __init__(self, bus: LocalBus | None, publisher: Publisher,
                 subscriptions: Sequence[Subscription]) -> None:
        self._bus = bus
        self._publisher = publisher
        self._middleware_publish = publisher.publish
        self._topic = publisher.topic_name
        self._subscriptions = list(subscriptions)
        self._link()
        if bus is not None:
            bus.deliveries.setdefault(self._topic, 0)

    def _link(self) -> None:
        objects = [s for s in self._subscriptions if not s.raw]
        raws = [s for s in self._subscriptions if s.raw]
        self._objects = tuple(s.callback for s in objects) + tuple(
            s.callback.local_callback for s in raws if hasattr(s.callback, LOCAL_CALLBACK))
        self._raws = tuple(s.callback for s in raws if not hasattr(s.callback, LOCAL_CALLBACK))
        self._local = len(self._subscriptions)

    def unlink(self, subscription: Subscription) -> None:
        """Forget a destroyed subscription (the simulator's start-up answer, for one)."""
        if subscription in self._subscriptions:
            self._subscriptions.remove(subscription)
            self._link()

    def publish(self, msg: Any) -> None:
        """Hand ``msg`` to the local subscriptions if they are all that is matched, else publish
        it through the middleware; nothing to do when nothing is matched."""
        matched = self._publisher.get_subscription_count()
        if matched > self._local or isinstance(msg, bytes):
            self._middleware_publish(msg)
        elif matched and self._bus is not None:
            self._bus.post(self, msg)
            self._bus.deliveries[self._topic] += 1

    def deliver(self, msg: Any) -> None:
        """Run the callbacks of the subscriptions linked now (the bus's drain)."""
        for callback in self._objects:
            callback(msg)
        if self._raws:
            data = serialize_message(msg)
            for callback in self._raws:
                callback(data)


def connect(nodes: Sequence[Node], executor: Executor) -> LocalBus | None:
    """Link the volatile publishers of ``nodes`` to their subscriptions of the same topic and
    type, and make them send nothing while nobody is matched (see the module doc); the bus,
    None when no publisher has a local subscription.

    ``executor`` spins every node of ``nodes`` and runs the deliveries as its tasks. A
    subscription destroyed later through its node's ``destroy_subscription`` is unlinked; one
    created later is not linked (its topic goes through the middleware). Nothing is linked
    with ``TWSBR_INTRAPROCESS=off`` (:func:`twsbr_common.executors.intraprocess_enabled`).
    """
    if not intraprocess_enabled():
        return None
    subscriptions: dict[tuple[str, type], list[Subscription]] = {}
    for node in nodes:
        for sub in node.subscriptions:
            if sub.raw or _takes_message_only(sub.callback):
                subscriptions.setdefault((sub.topic_name, sub.msg_type), []).append(sub)
    bus: LocalBus | None = None
    linked: list[LocalPublisher] = []
    for node in nodes:
        for pub in node.publishers:
            if pub.qos_profile.durability != DurabilityPolicy.VOLATILE:
                continue
            subs = subscriptions.get((pub.topic_name, pub.msg_type), [])
            if subs and bus is None:
                bus = LocalBus(executor, nodes[0])
            local = LocalPublisher(bus if subs else None, pub, subs)
            linked.append(local)
            # The node keeps calling pub.publish: the instance attribute takes its place.
            pub.publish = local.publish  # type: ignore[method-assign]
    if linked:
        for node in nodes:
            node.destroy_subscription = _unlinking(  # type: ignore[method-assign]
                node.destroy_subscription, linked)
    return bus


def _unlinking(destroy: Callable[[Subscription], bool], linked: Sequence[LocalPublisher]
               ) -> Callable[[Subscription], bool]:
    """``destroy`` (a node's ``destroy_subscription``) that first unlinks the subscription."""
    def destroy_subscription(subscription: Subscription) -> bool:
        for local in linked:
            local.unlink(subscription)
        return destroy(subscription)

    return destroy_subscription
