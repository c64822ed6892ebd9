"""In-process node tests: parameter validation and message handling of the four nodes.

Executor selection (TWSBR_EXECUTOR) and the stamp-driven node clock (no /clock callbacks).
"""

from __future__ import annotations

import pytest
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

from twsbr_common.runtime import CLOCK_TOPIC, run_node
from twsbr_controller.controller_node import ControllerNode
from twsbr_controller.controller_node import main as controller_main
from twsbr_observer.observer_node import ObserverNode
from twsbr_observer.observer_node import main as observer_main
from twsbr_reference.reference_node import ReferenceNode
from twsbr_sim.sim_node import SimNode

pytestmark = pytest.mark.ros


def test_main_returns_nonzero_on_bad_parameters(ros_env: dict[str, str],
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('ROS_DOMAIN_ID', ros_env['ROS_DOMAIN_ID'])
    assert observer_main(['observer', '--ros-args', '-p', 'observer.theta:=-2.0']) != 0
    assert controller_main(['controller', '--ros-args', '-p', 'control.law:=bogus']) != 0


def test_a_participant_opened_first_is_there_while_the_factory_runs_and_the_stand_in_goes(
    ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """run_node(open_participant_first=True): a hidden stand-in node exists while the factory
    builds (the controller process imports its node module then) and is destroyed before the
    nodes spin; without the flag there is none."""
    monkeypatch.setenv('ROS_DOMAIN_ID', ros_env['ROS_DOMAIN_ID'])
    destroyed: list[str] = []
    destroy = Node.destroy_node
    monkeypatch.setattr(Node, 'destroy_node',
                        lambda self: (destroyed.append(self.get_name()), destroy(self))[1])
    seen: dict[bool, list[str]] = {}

    def factory(first: bool) -> Node:
        node = Node('built')
        seen[first] = node.get_node_names()
        done = Future()
        done.set_result(0)
        node.done = done  # run_nodes returns at once, with status 0
        return node

    for first in (True, False):
        assert run_node(lambda first=first: factory(first), 'twsbr_check', ['check'],
                        open_participant_first=first) == 0
    assert '_twsbr_check_starting' in seen[True] and 'built' in seen[True], seen
    assert '_twsbr_check_starting' not in seen[False], seen
    assert destroyed == ['_twsbr_check_starting', 'built', 'built'], destroyed


def _clock_subscriptions(node) -> int:  # noqa: ANN001
    return sum(1 for s in node.subscriptions if s.topic_name == CLOCK_TOPIC)


@pytest.mark.parametrize('node_type', [ObserverNode, ReferenceNode, ControllerNode])
def test_sim_time_nodes_take_the_clock_from_stamps(context: Context, node_type: type) -> None:
    node = node_type(context=context, parameter_overrides=[Parameter('use_sim_time', value=True)])
    try:
        assert _clock_subscriptions(node) == 0
        assert node.get_clock().ros_time_is_active
        node._stamp_clock.set(7_250_000_000)
        assert node.get_clock().now().nanoseconds == 7_250_000_000
        node._stamp_clock.set(5_000_000_000)  # never backwards (a resend of an older sample)
        assert node.get_clock().now().nanoseconds == 7_250_000_000
    finally:
        node.destroy_node()


def test_clock_from_stamps_false_keeps_the_clock_subscription(context: Context) -> None:
    node = ReferenceNode(context=context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('clock_from_stamps', value=False)])
    try:
        assert _clock_subscriptions(node) == 1
        node._stamp_clock.set(10**9)  # no-op: /clock drives the clock
        assert node.get_clock().now().nanoseconds == 0
    finally:
        node.destroy_node()


def test_lockstep_sim_does_not_subscribe_to_its_own_clock(context: Context) -> None:
    node = SimNode(context=context, parameter_overrides=[Parameter('use_sim_time', value=True)])
    try:
        assert _clock_subscriptions(node) == 0
        node.measure_sample()
        assert node.get_clock().now().nanoseconds == 0
        node.k = 3
        node.measure_sample()
        assert node.get_clock().now().nanoseconds == 3 * node.step_ns
    finally:
        node.destroy_node()


def test_wall_time_nodes_are_unchanged(context: Context) -> None:
    node = ObserverNode(context=context)
    try:
        assert not node.get_clock().ros_time_is_active
        assert not node._stamp_clock.active
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    ('program', 'argv', 'env', 'message'),
    [
        ('twsbr_tools.echo', ['measured_positions', '--ros-args', '--params-file', 'nope.yaml'],
         {}, 'twsbr-echo: error: cannot read params file nope.yaml: No such file or directory'),
        ('twsbr_tools.record', ['-o', '{tmp}/bag'], {'ROS_DOMAIN_ID': '500'},
         "twsbr-record: error: ROS_DOMAIN_ID must be an integer in [0, 232], got '500'"),
        ('twsbr_bringup.reset', [], {'TWSBR_EXECUTOR': 'multi'},
         "twsbr-reset: error: TWSBR_EXECUTOR must be one of ('events', 'single'), got 'multi'"),
        ('twsbr_observer.observer_node', ['x', '--ros-args', '--params-file', '{tmp}/bad.yaml'],
         {}, 'bad.yaml is not valid YAML'),
        ('twsbr_sim.sim_node', ['x'], {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'everywhere'},
         "twsbr_sim: error: ROS_AUTOMATIC_DISCOVERY_RANGE must be one of"),
    ],
)
def test_programs_refuse_a_bad_start_in_one_line(
    program: str, argv: list[str], env: dict[str, str], message: str, tmp_path,  # noqa: ANN001
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    import importlib

    for name, value in env.items():
        monkeypatch.setenv(name, value)
    (tmp_path / 'bad.yaml').write_text('a: [\n')
    main = importlib.import_module(program).main
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert not (tmp_path / 'bag').exists()


def test_a_node_prints_its_threads_stacks_on_sigusr1_and_runs_on(
    ros_env: dict[str, str], context: Context, tmp_path,  # noqa: ANN001
) -> None:
    """``kill -USR1`` on a node that does not stop says where each thread is; the node runs
    on, and still exits 0 on SIGINT."""
    import signal
    import subprocess
    import sys
    import time

    import rclpy

    err = tmp_path / 'reference.err'
    with open(err, 'w') as sink:
        proc = subprocess.Popen([sys.executable, '-m', 'twsbr_reference.reference_node'],
                                env=ros_env, stdout=sink, stderr=subprocess.STDOUT)
    try:
        probe = rclpy.create_node('stack_probe', context=context)
        deadline = time.monotonic() + 30.0
        while 'twsbr_reference' not in probe.get_node_names() and time.monotonic() < deadline:
            time.sleep(0.05)
        # The node is in the graph from its constructor on: ask until it is spinning.
        deadline = time.monotonic() + 20.0
        while 'spin_until' not in err.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, err.read_text()
            proc.send_signal(signal.SIGUSR1)
            time.sleep(0.5)
        text = err.read_text()
        assert 'most recent call first' in text and 'spin_until' in text, text
        assert proc.poll() is None, text
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == 0, err.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
