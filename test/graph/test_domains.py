"""Domain IDs of the tests (:mod:`twsbr_testing.domains`), and the rclpy behaviour that makes
a fresh domain per test necessary."""

from __future__ import annotations

import time

import pytest

from twsbr_testing.domains import DOMAIN_ID_MAX, DOMAIN_ID_MIN, release_domain_id, reserve_domain_id


def test_consecutive_tests_of_a_process_never_reuse_a_domain() -> None:
    taken = []
    for _ in range(10):  # reserve and release, as the ros_env fixture does per test
        domain_id = reserve_domain_id()
        release_domain_id(domain_id)
        taken.append(domain_id)
    assert len(set(taken)) == len(taken), taken
    assert all(DOMAIN_ID_MIN <= d <= DOMAIN_ID_MAX for d in taken), taken


def test_a_held_domain_is_not_handed_out_again() -> None:
    held = reserve_domain_id()
    try:
        others = [reserve_domain_id() for _ in range(3)]
        for domain_id in others:
            release_domain_id(domain_id)
        assert held not in others
    finally:
        release_domain_id(held)


@pytest.mark.ros
def test_a_node_outliving_its_shut_down_context_still_serves_its_latched_message() -> None:
    """Why a test never gets the previous test's domain: the previous test's recorder, shut
    down but not yet garbage-collected, still answers a new reader of ``recorder_ready``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Empty

    from twsbr_common.qos import LATCHED_QOS

    domain_id = reserve_domain_id()
    old, new = Context(), Context()
    try:
        rclpy.init(context=old, domain_id=domain_id)
        recorder = Node('previous_tests_recorder', context=old)
        recorder.create_publisher(Empty, 'recorder_ready', LATCHED_QOS).publish(Empty())
        old.try_shutdown()  # what a test's teardown does; ``recorder`` is still referenced

        rclpy.init(context=new, domain_id=domain_id)
        plant = Node('next_tests_plant', context=new)
        heard: list[Empty] = []
        plant.create_subscription(Empty, 'recorder_ready', heard.append, LATCHED_QOS)
        executor = SingleThreadedExecutor(context=new)
        executor.add_node(plant)
        deadline = time.monotonic() + 10.0
        while not heard and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert heard, 'the shut-down context no longer serves its latched message'
        executor.shutdown()
        plant.destroy_node()
        recorder.destroy_node()
    finally:
        new.try_shutdown()
        old.try_shutdown()
        release_domain_id(domain_id)
