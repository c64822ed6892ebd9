"""In-process node tests: parameter validation and message handling of the four nodes."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from twsbr_bringup import topics
from twsbr_bringup.runtime import DATA_QOS, set_stamp
from twsbr_controller.controller_node import ControllerNode
from twsbr_controller.controller_node import main as controller_main
from twsbr_core.params import ConfigError
from twsbr_core.reference import ReferenceSample
from twsbr_core.scenario import load_scenario
from twsbr_core.simulation import build_controller, build_observer, build_reference
from twsbr_observer.observer_node import ObserverNode
from twsbr_observer.observer_node import main as observer_main
from twsbr_reference.reference_node import ReferenceNode
from twsbr_sim.sim_node import SimNode

pytestmark = pytest.mark.ros
STEP_NS = 5_000_000  # 200 Hz


@pytest.fixture
def context(ros_env: dict[str, str]) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


def _spin_until(executor: SingleThreadedExecutor, cond: Callable[[], bool], timeout: float = 10.0
                ) -> bool:
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return cond()


def _joint_state(ns: int, names: list[str], position=(), velocity=(), effort=()) -> JointState:
    msg = JointState(name=names, position=list(position), velocity=list(velocity),
                     effort=list(effort))
    set_stamp(msg.header.stamp, ns)
    return msg


# ----------------------------------------------------------------------------------------
# Parameter validation.
def test_observer_rejects_nonpositive_theta(context: Context) -> None:
    with pytest.raises(Exception, match='theta'):
        ObserverNode(context=context, parameter_overrides=[Parameter('theta', value=-1.0)])


def test_controller_rejects_unknown_law(context: Context) -> None:
    with pytest.raises(ConfigError, match='law'):
        ControllerNode(context=context, parameter_overrides=[Parameter('law', value='pid')])


def test_bad_scenario_file(context: Context, tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: bad\nduration: -1\n')
    with pytest.raises(ConfigError):
        ReferenceNode(context=context, parameter_overrides=[Parameter('scenario', value=str(bad))])


def test_sim_rejects_unknown_mode(context: Context) -> None:
    with pytest.raises(ValueError, match='mode'):
        SimNode(context=context, parameter_overrides=[Parameter('mode', value='fast')])


def test_main_returns_nonzero_on_bad_parameters(ros_env: dict[str, str],
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('ROS_DOMAIN_ID', ros_env['ROS_DOMAIN_ID'])
    assert observer_main(['observer', '--ros-args', '-p', 'theta:=-2.0']) != 0
    assert controller_main(['controller', '--ros-args', '-p', 'law:=bogus']) != 0


def test_overrides_reach_the_core(context: Context) -> None:
    node = ObserverNode(context=context, parameter_overrides=[
        Parameter('theta', value=12.5), Parameter('model', value='paper')])
    try:
        assert node.observer.config.theta == 12.5
        assert node.scenario.control_model == 'paper'
    finally:
        node.destroy_node()


# ----------------------------------------------------------------------------------------
# Message handling.
def test_observer_waits_for_command_and_matches_core(context: Context) -> None:
    node = ObserverNode(context=context,
                        parameter_overrides=[Parameter('use_sim_time', value=True)])
    probe = Node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    got: list[JointState] = []
    slopes: list[JointState] = []
    try:
        probe.create_subscription(JointState, topics.ESTIMATED_STATE, got.append, DATA_QOS)
        probe.create_subscription(JointState, topics.ESTIMATED_SLOPE, slopes.append, DATA_QOS)
        meas = probe.create_publisher(JointState, topics.MEASURED_POSITIONS, DATA_QOS)
        effort = probe.create_publisher(JointState, topics.CONTROL_EFFORT, DATA_QOS)
        assert _spin_until(executor, lambda: meas.get_subscription_count() >= 1
                           and effort.get_subscription_count() >= 1
                           and probe.count_publishers(topics.ESTIMATED_SLOPE) >= 1)
        time.sleep(0.3)
        names = list(topics.COORDINATES)
        y0, y1 = (0.0, 0.5, 0.0), (0.001, 0.49, 0.0005)
        meas.publish(_joint_state(0, names, y0))
        assert _spin_until(executor, lambda: len(got) >= 1 and len(slopes) >= 1)
        meas.publish(_joint_state(STEP_NS, names, y1))
        _spin_until(executor, lambda: len(got) >= 2, timeout=0.5)
        assert len(got) == 1, 'measurement 1 must wait for the command stamped t_0'
        effort.publish(_joint_state(0, ['psi', 'delta', *topics.DEFAULT_WHEEL_JOINTS],
                                    effort=(1.5, 0.2, 1.3, 1.7)))
        assert _spin_until(executor, lambda: len(got) >= 2 and len(slopes) >= 2)

        ref = build_observer(load_scenario('paper_scenario_1'))
        ref.update(0.0, y0, (0.0, 0.0))
        expected = ref.update(STEP_NS / 1e9, y1, (1.5, 0.2))
        est = got[1]
        assert est.header.stamp.nanosec == STEP_NS
        assert list(est.name) == names
        assert tuple(est.position) + tuple(est.velocity) == expected.state
        assert slopes[1].position[0] == expected.alpha
        assert slopes[1].effort[0] == expected.adaptation_gain
        # A resend of measurement 1 republishes the same estimate.
        meas.publish(_joint_state(STEP_NS, names, y1))
        assert _spin_until(executor, lambda: len(got) >= 3)
        assert tuple(got[2].position) == tuple(est.position)
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_reference_node_publishes_core_reference(context: Context) -> None:
    node = ReferenceNode(context=context)
    probe = Node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    got: list[JointTrajectory] = []
    try:
        probe.create_subscription(JointTrajectory, topics.REFERENCE, got.append, DATA_QOS)
        pub = probe.create_publisher(JointState, topics.ESTIMATED_SLOPE, DATA_QOS)
        assert _spin_until(executor, lambda: pub.get_subscription_count() >= 1
                           and probe.count_publishers(topics.REFERENCE) >= 1)
        time.sleep(0.3)
        ns = 7 * 10**9
        pub.publish(_joint_state(ns, ['alpha'], (0.05,), effort=(0.9,)))
        assert _spin_until(executor, lambda: len(got) >= 1)
        expected = build_reference(load_scenario('paper_scenario_1')).sample(7.0, 0.05)
        pt = got[0].points[0]
        assert list(got[0].joint_names) == list(topics.COORDINATES)
        assert (tuple(pt.positions), tuple(pt.velocities), tuple(pt.accelerations)) == (
            expected.as_rows())
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_controller_split_order_and_limit_on_the_wire(context: Context) -> None:
    joints = ['right_wheel_joint', 'left_wheel_joint']  # reversed: data = [C_R, C_L]
    limit = 20.0  # clips C_L only: C_L = 40 N m requested, C_R = -4.3 N m
    node = ControllerNode(context=context, parameter_overrides=[
        Parameter('wheel_joints', value=joints), Parameter('torque_limit', value=limit)])
    probe = Node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    wheels: list[Float64MultiArray] = []
    efforts: list[JointState] = []
    sliding: list[JointState] = []
    try:
        probe.create_subscription(Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS,
                                  wheels.append, DATA_QOS)
        probe.create_subscription(JointState, topics.CONTROL_EFFORT, efforts.append, DATA_QOS)
        probe.create_subscription(JointState, topics.SLIDING_VARIABLES, sliding.append,
                                  DATA_QOS)
        est_pub = probe.create_publisher(JointState, topics.ESTIMATED_STATE, DATA_QOS)
        slope_pub = probe.create_publisher(JointState, topics.ESTIMATED_SLOPE, DATA_QOS)
        ref_pub = probe.create_publisher(JointTrajectory, topics.REFERENCE, DATA_QOS)
        assert _spin_until(executor, lambda: min(p.get_subscription_count()
                                                 for p in (est_pub, slope_pub, ref_pub)) >= 1
                           and probe.count_publishers(topics.CONTROL_EFFORT) >= 1)
        time.sleep(0.3)
        ns = 3 * STEP_NS
        state = (0.01, 0.0, 0.3, 0.0, 0.0, 0.0)
        est_pub.publish(_joint_state(ns, list(topics.COORDINATES), state[:3], state[3:]))
        ref = ReferenceSample(ns / 1e9, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        traj = JointTrajectory(joint_names=list(topics.COORDINATES), points=[
            JointTrajectoryPoint(positions=list(ref.as_rows()[0]),
                                 velocities=list(ref.as_rows()[1]),
                                 accelerations=list(ref.as_rows()[2]))])
        set_stamp(traj.header.stamp, ns)
        ref_pub.publish(traj)
        _spin_until(executor, lambda: bool(efforts), timeout=0.5)
        assert not efforts, 'must wait for the slope estimate of the same stamp'
        slope_pub.publish(_joint_state(ns, ['alpha'], (0.0,), effort=(1.0,)))
        assert _spin_until(executor, lambda: wheels and efforts and sliding)

        scenario = load_scenario('paper_scenario_1')
        # The node's limit was overridden; compare against the core with the same limit.
        core = build_controller(dataclasses.replace(
            scenario, controller=dataclasses.replace(scenario.controller, torque_limit=limit)))
        expected = core.compute(state, 0.0, ref)
        assert expected.saturated and expected.c_left != expected.c_right
        c_psi, c_delta, c_left, c_right = efforts[0].effort
        assert list(efforts[0].name) == ['psi', 'delta', 'left_wheel_joint', 'right_wheel_joint']
        assert (c_psi, c_delta, c_left, c_right) == (
            expected.c_psi, expected.c_delta, expected.c_left, expected.c_right)
        assert math.isclose(c_left, c_psi - c_delta, abs_tol=1e-12)
        assert math.isclose(c_right, c_psi + c_delta, abs_tol=1e-12)
        assert max(abs(c_left), abs(c_right)) <= limit
        assert list(wheels[-1].data) == [c_right, c_left]  # wheel_joints order
        assert tuple(sliding[0].position) == expected.sliding
        assert list(sliding[0].name) == [f's_{i}' for i in range(len(expected.sliding))]
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
