"""In-process delivery between composed nodes (twsbr_common.intraprocess).

The message object is handed over while only local subscriptions are matched, in publish
order; the middleware carries it as soon as anybody else subscribes, and nothing is sent
while nobody does; a destroyed subscription is unlinked; raw subscriptions get
the serialized message (or the object through their ``local_callback``); latched publishers
are left alone; a failing callback stops the spin like a subscription's; a loop that never
empties the queue leaves the executor's other events their turn; TWSBR_INTRAPROCESS=off.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty

from twsbr_common import intraprocess
from twsbr_common.executors import make_executor
from twsbr_common.qos import DATA_QOS, LATCHED_QOS

SPIN_S = 5.0


@pytest.fixture
def nodes(context: Context) -> Iterator[tuple[Node, Node, Executor]]:
    a = Node('intraprocess_a', context=context)
    b = Node('intraprocess_b', context=context)
    executor = make_executor(context)
    try:
        yield a, b, executor
    finally:
        executor.shutdown(timeout_sec=1.0)
        a.destroy_node()
        b.destroy_node()


def _spin_until(executor: Executor, condition: Callable[[], bool], timeout: float = SPIN_S
                ) -> None:
    end = time.monotonic() + timeout
    while not condition() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    assert condition(), 'timed out'


def _joint_state(ns: int) -> JointState:
    msg = JointState(name=['x'], position=[float(ns)])
    msg.header.stamp.nanosec = ns
    return msg


def _other_process(ros_env: dict[str, str]
                   ) -> tuple[Context, Node, list[JointState], Executor]:
    """A subscriber of 'topic' in a context of its own: another participant, as a process."""
    other = Context()
    rclpy.init(context=other, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    listener = Node('intraprocess_other', context=other)
    remote: list[JointState] = []
    listener.create_subscription(JointState, 'topic', remote.append, DATA_QOS)
    other_executor = make_executor(other)
    other_executor.add_node(listener)
    return other, listener, remote, other_executor


def _wait_matched(pub: Publisher, count: int) -> None:
    """Until ``pub`` has ``count`` matched subscriptions (discovery of another participant)."""
    end = time.monotonic() + SPIN_S
    while pub.get_subscription_count() < count and time.monotonic() < end:
        time.sleep(0.02)
    assert pub.get_subscription_count() == count


def _connect(a: Node, b: Node, executor: Executor) -> intraprocess.LocalBus:
    bus = intraprocess.connect([a, b], executor)
    assert bus is not None
    executor.add_node(a)
    executor.add_node(b)
    return bus


def test_objects_are_handed_over_in_publish_order(nodes: tuple[Node, Node, Executor]) -> None:
    a, b, executor = nodes
    got: list[tuple[str, object]] = []
    b.create_subscription(JointState, 'one', lambda m: got.append(('one', m)), DATA_QOS)
    b.create_subscription(JointState, 'two', lambda m: got.append(('two', m)), DATA_QOS)
    one = a.create_publisher(JointState, 'one', DATA_QOS)
    two = a.create_publisher(JointState, 'two', DATA_QOS)
    bus = _connect(a, b, executor)
    sent = [_joint_state(k) for k in range(6)]
    for k, msg in enumerate(sent):
        (one if k % 2 == 0 else two).publish(msg)
    _spin_until(executor, lambda: len(got) == 6)
    assert [topic for topic, _ in got] == ['one', 'two'] * 3
    assert all(m is s for (_, m), s in zip(got, sent))  # the objects themselves
    assert bus.deliveries == {'/one': 3, '/two': 3}


def test_the_middleware_carries_a_topic_once_another_process_listens(
    nodes: tuple[Node, Node, Executor], ros_env: dict[str, str],
) -> None:
    a, b, executor = nodes
    local: list[JointState] = []
    b.create_subscription(JointState, 'topic', local.append, DATA_QOS)
    pub = a.create_publisher(JointState, 'topic', DATA_QOS)
    bus = _connect(a, b, executor)
    other, listener, remote, other_executor = _other_process(ros_env)
    try:
        _wait_matched(pub, 2)
        sent = _joint_state(7)
        pub.publish(sent)
        _spin_until(executor, lambda: len(local) == 1)
        _spin_until(other_executor, lambda: len(remote) == 1)
        assert local[0] is not sent and local[0].position.tolist() == [7.0]
        assert remote[0].position.tolist() == [7.0]
        assert bus.deliveries == {'/topic': 0}
    finally:
        other_executor.shutdown(timeout_sec=1.0)
        listener.destroy_node()
        other.try_shutdown()


def test_a_destroyed_subscription_is_unlinked_and_others_still_get_every_message(
    nodes: tuple[Node, Node, Executor], ros_env: dict[str, str],
) -> None:
    # The simulator destroys its start-up subscription to control_effort in real time; a probe
    # in another process then has to get control_effort through the middleware.
    a, b, executor = nodes
    gone: list[JointState] = []
    kept: list[JointState] = []
    first = b.create_subscription(JointState, 'topic', gone.append, DATA_QOS)
    b.create_subscription(JointState, 'topic', kept.append, DATA_QOS)
    pub = a.create_publisher(JointState, 'topic', DATA_QOS)
    _connect(a, b, executor)
    pub.publish(_joint_state(1))
    assert b.destroy_subscription(first)  # with the message still queued for it
    _spin_until(executor, lambda: len(kept) == 1)
    assert gone == [] and kept[0].header.stamp.nanosec == 1
    other, listener, remote, other_executor = _other_process(ros_env)
    try:
        _wait_matched(pub, 2)
        pub.publish(_joint_state(2))
        _spin_until(executor, lambda: len(kept) == 2)
        _spin_until(other_executor, lambda: len(remote) == 1)
        assert remote[0].header.stamp.nanosec == 2 and gone == []
    finally:
        other_executor.shutdown(timeout_sec=1.0)
        listener.destroy_node()
        other.try_shutdown()


def test_raw_subscriptions_get_the_bytes_or_the_object_through_local_callback(
    nodes: tuple[Node, Node, Executor],
) -> None:
    a, b, executor = nodes
    raw: list[bytes] = []
    objects: list[JointState] = []
    b.create_subscription(JointState, 'raw', raw.append, DATA_QOS, raw=True)

    def unused(data: bytes) -> None:
        raise AssertionError('the object was to be handed over')

    unused.local_callback = objects.append  # type: ignore[attr-defined]
    b.create_subscription(JointState, 'objects', unused, DATA_QOS, raw=True)
    raw_pub = a.create_publisher(JointState, 'raw', DATA_QOS)
    object_pub = a.create_publisher(JointState, 'objects', DATA_QOS)
    _connect(a, b, executor)
    sent = _joint_state(3)
    raw_pub.publish(sent)
    object_pub.publish(sent)
    _spin_until(executor, lambda: len(raw) == 1 and len(objects) == 1)
    # (the CDR padding bytes are not defined, so the bytes are compared decoded)
    decoded = deserialize_message(raw[0], JointState)
    assert (decoded.header.stamp.nanosec, decoded.name, decoded.position.tolist()) == (3, ['x'],
                                                                                        [3.0])
    assert objects[0] is sent


def test_a_publisher_nobody_listens_to_sends_nothing_until_somebody_does(
    nodes: tuple[Node, Node, Executor], ros_env: dict[str, str],
) -> None:
    a, b, executor = nodes
    pub = a.create_publisher(JointState, 'topic', DATA_QOS)
    written: list[JointState] = []
    middleware_publish = pub.publish

    def counting(msg: JointState) -> None:
        written.append(msg)
        middleware_publish(msg)

    pub.publish = counting  # type: ignore[method-assign]
    assert intraprocess.connect([a, b], executor) is None  # no local subscription: no bus
    pub.publish(_joint_state(1))
    assert written == []
    other, listener, remote, other_executor = _other_process(ros_env)
    try:
        _wait_matched(pub, 1)
        pub.publish(_joint_state(2))
        _spin_until(other_executor, lambda: len(remote) == 1)
        assert [m.header.stamp.nanosec for m in written] == [2]
    finally:
        other_executor.shutdown(timeout_sec=1.0)
        listener.destroy_node()
        other.try_shutdown()


def test_latched_publishers_are_left_to_the_middleware(nodes: tuple[Node, Node, Executor]
                                                       ) -> None:
    a, b, executor = nodes
    b.create_subscription(Empty, 'latched', lambda m: None, LATCHED_QOS)
    pub = a.create_publisher(Empty, 'latched', LATCHED_QOS)
    middleware_publish = pub.publish
    assert intraprocess.connect([a, b], executor) is None
    assert pub.publish == middleware_publish


def test_a_failing_callback_stops_the_spin_with_its_exception(
    nodes: tuple[Node, Node, Executor],
) -> None:
    a, b, executor = nodes

    def fail(msg: JointState) -> None:
        raise RuntimeError('callback failed')

    b.create_subscription(JointState, 'topic', fail, DATA_QOS)
    pub = a.create_publisher(JointState, 'topic', DATA_QOS)
    _connect(a, b, executor)
    pub.publish(_joint_state(1))
    with pytest.raises(RuntimeError, match='callback failed'):
        for _ in range(100):
            executor.spin_once(timeout_sec=0.05)


def test_a_loop_that_never_empties_the_queue_leaves_timers_their_turn(
    nodes: tuple[Node, Node, Executor],
) -> None:
    a, b, executor = nodes
    ping = a.create_publisher(JointState, 'ping', DATA_QOS)
    pong = b.create_publisher(JointState, 'pong', DATA_QOS)
    msg = _joint_state(0)
    hops = [0]

    def on_ping(m: JointState) -> None:
        hops[0] += 1
        pong.publish(m)

    def on_pong(m: JointState) -> None:
        hops[0] += 1
        ping.publish(m)

    b.create_subscription(JointState, 'ping', on_ping, DATA_QOS)
    a.create_subscription(JointState, 'pong', on_pong, DATA_QOS)
    ticks: list[float] = []
    a.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    _connect(a, b, executor)
    ping.publish(msg)
    _spin_until(executor, lambda: len(ticks) >= 5)
    assert hops[0] > 5 * intraprocess.DRAIN_BATCH  # the loop ran meanwhile, in batches


def test_off_links_nothing(nodes: tuple[Node, Node, Executor],
                          monkeypatch: pytest.MonkeyPatch) -> None:
    a, b, executor = nodes
    b.create_subscription(JointState, 'topic', lambda m: None, DATA_QOS)
    a.create_publisher(JointState, 'topic', DATA_QOS)
    monkeypatch.setenv('TWSBR_INTRAPROCESS', 'off')
    assert intraprocess.connect([a, b], executor) is None
    monkeypatch.setenv('TWSBR_INTRAPROCESS', 'on')
    assert intraprocess.connect([a, b], executor) is not None
