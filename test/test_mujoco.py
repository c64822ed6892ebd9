"""MuJoCo plant + ros2_control adapter: kinematics, the MJCF model, and the unchanged graph.

* the adapter's kinematics on their own (wheel angles + pitch -> x, psi, delta; REP 103
  quaternion -> pitch; torque -> joint effort signs);
* the MuJoCo robot against the project's derived model, open loop (same physics);
* the graph (observer, reference, controller) + adapter + MuJoCo plant as processes in
  lockstep at 200 Hz: balances from 0.2 rad, tracks a 1 m move, holds on a 5 degree slope
  that appears at t = 10 s, alpha-hat within 0.01 rad of the slope 3 s after it appears.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from twsbr_core.models import make_model
from twsbr_core.plant import PlantSimulator, SlopeProfile
from twsbr_core.scenario import load_scenario
from twsbr_core.simulation import COLUMNS
from twsbr_mujoco.graph import ACCEPTANCE_SCENARIO, config_file, node_commands
from twsbr_mujoco.model import MujocoConfig, MujocoRobot, build_mjcf
from twsbr_mujoco.offline import simulate_mujoco
from twsbr_ros2_control.kinematics import (
    Odometry,
    WheelGeometry,
    command_array,
    pitch_quaternion,
    quaternion_to_pitch,
    quaternion_to_rpy,
)

R, D = 0.106, 0.438


# ----------------------------------------------------------------------------------------
# Kinematics of the adapter.
def _quat_mul(a, b):  # (x, y, z, w)
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def test_pitch_from_quaternion_rep103() -> None:
    # A positive rotation about +y (left) tips the nose (+x) down: the robot leans forward.
    q = pitch_quaternion(0.3)
    assert quaternion_to_pitch(*q) == pytest.approx(0.3, abs=1e-12)
    # The rotated body x axis points down: R[2,0] = -sin(psi) < 0.
    x, y, z, w = q
    assert 2 * (x * z - w * y) == pytest.approx(-math.sin(0.3))
    # Yaw does not change the pitch (ZYX: yaw applied last, in the world frame).
    yaw = (0.0, 0.0, math.sin(0.6), math.cos(0.6))
    assert quaternion_to_pitch(*_quat_mul(yaw, q)) == pytest.approx(0.3, abs=1e-12)
    roll, pitch, yaw_angle = quaternion_to_rpy(*_quat_mul(yaw, q))
    assert (roll, pitch, yaw_angle) == pytest.approx((0.0, 0.3, 1.2), abs=1e-12)
    # Not normalized, leaning back, and the identity.
    assert quaternion_to_pitch(*[2 * c for c in pitch_quaternion(-0.2)]) == pytest.approx(-0.2)
    assert quaternion_to_pitch(0.0, 0.0, 0.0, 1.0) == 0.0
    with pytest.raises(ValueError):
        quaternion_to_pitch(0.0, 0.0, 0.0, 0.0)


def test_rolling_angle_is_encoder_plus_pitch() -> None:
    geo = WheelGeometry(R, D)
    # The body leans forward by 0.2 rad with the wheels fixed to the ground: the encoders
    # read -0.2 (the body turned +0.2 about +y relative to the wheels), the wheels did not roll.
    assert geo.rolling_angles(-0.2, -0.2, 0.2) == pytest.approx((0.0, 0.0))
    assert geo.travel_and_yaw(0.0, 0.0) == (0.0, 0.0)
    # Rolling 1 rad forward at constant pitch 0.1: encoders 0.9, x = R.
    x, delta = geo.travel_and_yaw(*geo.rolling_angles(0.9, 0.9, 0.1))
    assert (x, delta) == pytest.approx((R, 0.0))
    # Turning on the spot, counter-clockwise: right wheel forward, left back.
    x, delta = geo.travel_and_yaw(-1.0, 1.0)
    assert x == pytest.approx(0.0)
    assert delta == pytest.approx(2 * R / D)
    # A mirrored right joint axis (URDF-style -y): its encoder counts backwards.
    mirrored = WheelGeometry(R, D, 1.0, -1.0)
    assert mirrored.rolling_angles(0.9, -0.9, 0.1) == pytest.approx((1.0, 1.0))
    assert mirrored.joint_efforts(2.0, 3.0) == (2.0, -3.0)
    assert mirrored.rates(1.0, -1.0, 0.5) == pytest.approx((1.5 * R, 0.0))


def test_odometry_zeroes_at_the_first_sample() -> None:
    odo = Odometry(WheelGeometry(R, D, 1.0, -1.0), x_initial=0.5, delta_initial=0.1)
    # Switched on leaning 0.2 rad forward with the encoders at 0.
    x, psi, delta = odo.update(0.0, 0.0, pitch_quaternion(0.2))
    assert (x, psi, delta) == pytest.approx((0.5, 0.2, 0.1))
    # Then the body comes upright while the wheels stay on the spot: encoders +0.2 (left)
    # and -0.2 (right, mirrored axis); x does not move.
    x, psi, delta = odo.update(0.2, -0.2, pitch_quaternion(0.0))
    assert (x, psi, delta) == pytest.approx((0.5, 0.0, 0.1))
    # Both wheels roll 2 rad forward, the right one 0.5 rad more: x and a left turn.
    x, psi, delta = odo.update(2.2, -2.7, pitch_quaternion(0.0))
    assert x == pytest.approx(0.5 + R * 2.25)
    assert delta == pytest.approx(0.1 + R * 0.5 / D)
    # Without zeroing: x = R mean(phi) + x_initial from the first sample on.
    raw = Odometry(WheelGeometry(R, D), zero_at_start=False, pitch_offset=0.01)
    assert raw.update(0.0, 0.0, pitch_quaternion(0.2)) == pytest.approx(
        (R * 0.21, 0.21, 0.0))


def test_command_array_order() -> None:
    assert command_array({'l': 1.0, 'r': -2.0}, ['r', 'l']) == [-2.0, 1.0]
    with pytest.raises(KeyError):
        command_array({'l': 1.0}, ['l', 'r'])


# ----------------------------------------------------------------------------------------
# The adapter node, in process.
@pytest.mark.ros
def test_adapter_node_measures_and_commands(ros_env: dict[str, str]) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray

    from twsbr_bringup import topics
    from twsbr_bringup.runtime import DATA_QOS, set_stamp
    from twsbr_ros2_control.adapter_node import AdapterNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = probe = None
    try:
        node = AdapterNode(context=ctx, parameter_overrides=[
            Parameter('wheel_axis_signs', value=[1.0, -1.0]),
            Parameter('command_joints', value=['right_wheel_joint', 'left_wheel_joint']),
            Parameter('effort_controller', value='wheels'),
            Parameter('pairing', value='exact'),
            Parameter('command_timeout', value=0.3),
            Parameter('x_initial', value=0.25),
        ])
        probe = Node('probe', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        executor.add_node(probe)
        meas: list[JointState] = []
        cmds: list[Float64MultiArray] = []
        probe.create_subscription(JointState, topics.MEASURED_POSITIONS, meas.append, DATA_QOS)
        probe.create_subscription(Float64MultiArray, '/wheels/commands', cmds.append, DATA_QOS)
        joints = probe.create_publisher(JointState, '/joint_states', DATA_QOS)
        imu = probe.create_publisher(Imu, 'imu', DATA_QOS)
        wheel = probe.create_publisher(Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS, DATA_QOS)

        def spin(cond, timeout=5.0) -> bool:
            deadline = time.monotonic() + timeout
            while not cond() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.02)
            return cond()

        assert spin(lambda: joints.get_subscription_count() and imu.get_subscription_count()
                    and wheel.get_subscription_count()
                    and probe.count_publishers(topics.MEASURED_POSITIONS)
                    and probe.count_publishers('/wheels/commands'))
        time.sleep(0.3)

        def sample(ns: int, right: float, left: float, psi: float) -> None:
            js = JointState(name=['right_wheel_joint', 'left_wheel_joint'],
                            position=[right, left], velocity=[0.0, 0.0])
            set_stamp(js.header.stamp, ns)
            msg = Imu()
            set_stamp(msg.header.stamp, ns)
            q = pitch_quaternion(psi)
            msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = q
            imu.publish(msg)
            joints.publish(js)

        sample(0, 0.0, 0.0, 0.2)  # switched on leaning forward, encoders at 0
        assert spin(lambda: len(meas) >= 1)
        assert meas[0].header.stamp.sec == 0 and meas[0].header.stamp.nanosec == 0
        assert list(meas[0].name) == ['x', 'psi', 'delta']
        assert list(meas[0].position) == pytest.approx([0.25, 0.2, 0.0])
        # Upright again, both wheels 1 rad further forward (right axis mirrored).
        sample(5_000_000, -1.2, 1.2, 0.0)
        assert spin(lambda: len(meas) >= 2)
        assert meas[1].header.stamp.nanosec == 5_000_000
        assert list(meas[1].position) == pytest.approx([0.25 + R, 0.0, 0.0])

        wheel.publish(Float64MultiArray(data=[2.0, 3.0]))  # [C_L, C_R]
        assert spin(lambda: len(cmds) >= 1)
        assert list(cmds[0].data) == [-3.0, 2.0]  # [right (mirrored), left]
        # The controller goes silent: zero efforts, once.
        assert spin(lambda: len(cmds) >= 2, timeout=2.0)
        assert list(cmds[1].data) == [0.0, 0.0]
        spin(lambda: len(cmds) >= 3, timeout=0.5)
        assert len(cmds) == 2
    finally:
        for n in (node, probe):
            if n is not None:
                n.destroy_node()
        ctx.try_shutdown()


# ----------------------------------------------------------------------------------------
# The MuJoCo robot against the derived model (open loop).
@pytest.mark.parametrize(('psi0', 'alpha', 'c_left', 'c_right'), [
    (0.1, 0.0, 0.0, 0.0),     # falls forward
    (0.0, 0.0, 2.0, 2.0),     # drives forward, body pitches back
    (0.0, 0.1, 0.0, 0.0),     # rolls back down the slope
    (0.05, 0.0, -1.0, 1.0),   # turns left
])
def test_mujoco_matches_the_derived_model(psi0: float, alpha: float, c_left: float,
                                          c_right: float) -> None:
    config = MujocoConfig(axis_signs=(1.0, -1.0))
    robot = MujocoRobot(config=config)
    robot.reset([0.0, psi0, 0.0, 0.0, 0.0, 0.0], alpha)
    plant = PlantSimulator(make_model('physical'), [0.0, psi0, 0.0, 0.0, 0.0, 0.0],
                           slope=SlopeProfile(alpha))
    for _ in range(60):  # 0.3 s
        robot.step(0.005, config_efforts := (c_left, -c_right))
        plant.advance(0.005, c_left, c_right)
    assert config_efforts[1] == -c_right  # the mirrored right hinge takes -C_R
    mj = robot.sample().state
    # Planar rows to 1 %; yaw to 5 % (the model's yaw inertia ignores the body's lean).
    for i, tol in ((0, 0.01), (1, 0.01), (3, 0.01), (4, 0.01), (2, 0.05), (5, 0.05)):
        assert mj[i] == pytest.approx(plant.state[i], rel=tol, abs=2e-3), i


def test_tilted_gravity_is_a_slope_and_the_imu_sees_it() -> None:
    robot = MujocoRobot()
    robot.reset([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.1)
    s = robot.sample()
    # Upright w.r.t. gravity = leaning back 0.1 rad w.r.t. the ground; the IMU reads psi = 0.
    assert s.state[1] == pytest.approx(0.0, abs=1e-12)
    assert quaternion_to_pitch(*s.orientation) == pytest.approx(0.0, abs=1e-12)
    # The encoders start at 0; gravity pulls downhill (backwards).
    assert s.joint_positions == (0.0, 0.0)
    assert tuple(robot.model.opt.gravity) == pytest.approx((-9.8 * math.sin(0.1), 0.0,
                                                           -9.8 * math.cos(0.1)))
    robot.step(0.2, (0.0, 0.0))
    assert robot.sample().state[0] < -1e-3
    # On flat ground, at rest, the accelerometer reads +g up (proper acceleration).
    robot.reset([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.0)
    assert robot.sample().linear_acceleration == pytest.approx((0.0, 0.0, 9.8), abs=1e-3)
    # Wheel inertia as Table 1 (J_r about the axle), transverse J_r / 2 (triangle inequality).
    assert '0.05 0.1 0.05' in build_mjcf()


# ----------------------------------------------------------------------------------------
# The graph on the MuJoCo plant.
DURATION_S = 20.0
SLOPE_ONSET_S = 10.0
SLOPE_RAD = 0.0873


def _stop(procs: dict[str, subprocess.Popen]) -> None:
    for sig, timeout in ((signal.SIGINT, 5.0), (signal.SIGKILL, 5.0)):
        alive = [p for p in procs.values() if p.poll() is None]
        for p in alive:
            p.send_signal(sig)
        for p in alive:
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout)


def _run_graph(ros_env: dict[str, str], tmp_path: Path, commands: dict[str, list[str]],
               timeout: float) -> tuple[dict[str, np.ndarray], float, str]:
    """Start the processes, record with the launcher's Monitor until the plant exits."""
    import rclpy
    from rclpy.context import Context
    from rclpy.task import Future

    from twsbr_bringup.executors import make_executor
    from twsbr_bringup.launch import Monitor
    from twsbr_bringup.runtime import spin_until

    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    monitor = Monitor(context)
    executor = make_executor(context)
    executor.add_node(monitor)
    stopped = Future()
    spinner = threading.Thread(target=spin_until, args=(executor, stopped, context), daemon=True)
    spinner.start()
    logs = {name: open(tmp_path / f'{name}.log', 'w') for name in commands}  # noqa: SIM115
    procs: dict[str, subprocess.Popen] = {}
    try:
        for name, cmd in commands.items():
            procs[name] = subprocess.Popen(cmd, env=ros_env, stdout=logs[name],
                                           stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + timeout
        while procs['sim'].poll() is None and time.monotonic() < deadline:
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            assert not dead, f'node(s) died: {dead}'
            time.sleep(0.05)
        assert procs['sim'].returncode == 0, 'MuJoCo plant did not finish in time'
        drain = time.monotonic() + 3.0
        while not monitor.complete() and time.monotonic() < drain:
            time.sleep(0.01)
        wall = (monitor.last_wall or 0.0) - (monitor.first_wall or 0.0)
        series = monitor.series()
        complete = monitor.complete()
    finally:
        _stop(procs)
        stopped.set_result(None)
        spinner.join(timeout=5.0)
        context.try_shutdown()
        for f in logs.values():
            f.close()
    logs_text = '\n'.join(f'--- {n}\n' + (tmp_path / f'{n}.log').read_text()[-1500:]
                          for n in commands)
    series['complete'] = np.array([complete])
    return series, wall, logs_text


@pytest.mark.ros
def test_graph_balances_moves_and_holds_the_slope_on_mujoco(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    from twsbr_core.metrics import compute_metrics

    scenario = config_file(ACCEPTANCE_SCENARIO)
    # A mirrored right hinge (as many URDFs have it): plant and adapter must agree on it.
    commands = node_commands(str(scenario), duration=DURATION_S,
                                   wheel_axis_signs=(1.0, -1.0))
    series, wall, logs_text = _run_graph(ros_env, tmp_path, commands, timeout=100.0)
    assert series.pop('complete')[0], logs_text
    t = series['t']
    assert len(t) == int(DURATION_S * 200) + 1, logs_text
    metrics = compute_metrics(series, wall_seconds=wall)
    measured = series['y_x'] - series['x']
    metrics['odometry_minus_true_x_max_abs_m'] = float(np.max(np.abs(measured)))
    after = t >= SLOPE_ONSET_S + 3.0
    metrics['alpha_max_abs_error_3s_after_onset_rad'] = float(
        np.max(np.abs(series['alpha_hat'] - series['alpha'])[after]))
    metrics['x_final_m'] = float(series['x'][-1])
    metrics['psi_final_rad'] = float(series['psi'][-1])
    metrics['psi_min_rad'] = float(np.min(series['psi']))
    (tmp_path / 'metrics.json').write_text(json.dumps(metrics, indent=2))
    if os.environ.get('TWSBR_MUJOCO_METRICS'):
        Path(os.environ['TWSBR_MUJOCO_METRICS']).write_text(json.dumps(metrics, indent=2))
        np.savetxt(Path(os.environ['TWSBR_MUJOCO_METRICS']).with_suffix('.csv'),
                   np.column_stack(list(series.values())), delimiter=',',
                   header=','.join(series), comments='')

    # The graph computes what the ROS-free loop computes: no command was paired with the
    # wrong sample (count pairing), none was lost.
    offline = simulate_mujoco(load_scenario(scenario).with_overrides(duration=DURATION_S),
                              MujocoConfig(axis_signs=(1.0, -1.0)))
    assert not offline.fell and len(offline.data) == len(t)
    for name in COLUMNS:
        a, b = offline.column(name), series[name]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        ok = ~np.isnan(a)
        assert np.max(np.abs(a[ok] - b[ok]), initial=0.0) <= 1e-9, name

    assert metrics['fell'] is False
    assert np.max(np.abs(series['psi'])) < 0.5
    # Tracks the 1 m move (errors after t = 5 s; the move runs from 3 s to 7.3 s).
    assert metrics['x_max_abs_error_m'] < 0.06
    assert abs(series['x_r'][-1] - 1.0) < 1e-9
    assert abs(series['x'][-1] - 1.0) < 0.03
    # Holds on the slope: at rest at the slope's equilibrium pitch.
    eq = make_model('physical').equilibrium_pitch(SLOPE_RAD)
    hold = t >= DURATION_S - 2.0
    assert np.max(np.abs(series['psi'][hold] - eq)) < 0.01
    assert np.max(np.abs(series['x_dot'][hold])) < 0.01
    assert series['alpha'][-1] == pytest.approx(SLOPE_RAD)
    # The slope estimate: within 0.01 rad from 3 s after the slope appears.
    assert metrics['alpha_max_abs_error_3s_after_onset_rad'] < 0.01


#: Initial lean [rad] of the real-time MuJoCo run (see its docstring).
REALTIME_LEAN_RAD = 0.05


@pytest.mark.ros
def test_graph_balances_on_mujoco_in_real_time(ros_env: dict[str, str], tmp_path: Path) -> None:
    """Wall-clock timer, zero-order hold, and the adapter's real-robot pairing (latest IMU).

    Started from a 0.05 rad lean instead of the acceptance scenario's 0.2 rad: from 0.2 rad
    the first swing saturates at about 90 N m, and with wall-clock latency the recovery then
    diverged in about one run in five on the 2-core VM (lockstep, above, covers 0.2 rad).
    """
    data = yaml.safe_load(config_file(ACCEPTANCE_SCENARIO).read_text())
    data['initial_state'][1] = REALTIME_LEAN_RAD
    data['observer']['initial_estimate'][1] = REALTIME_LEAN_RAD
    scenario = tmp_path / 'mujoco_move_slope_small_lean.yaml'
    scenario.write_text(yaml.safe_dump(data))
    commands = node_commands(str(scenario), mode='realtime', duration=6.0,
                                   pairing='latest')
    series, wall, logs_text = _run_graph(ros_env, tmp_path, commands, timeout=40.0)
    series.pop('complete')
    plant_log = (tmp_path / 'sim.log').read_text()
    assert 'end of scenario: 1201 samples' in plant_log and 'fell' not in plant_log, logs_text
    # The in-process recorder may miss samples on a loaded machine (real time, keep-last 100).
    psi = series['psi'][np.isfinite(series['psi'])]
    assert len(psi) > 0.5 * 6.0 * 200, logs_text
    assert np.max(np.abs(psi)) < 0.5, logs_text
    t = series['t']
    settled = (t >= 2.0) & (t < 3.0)  # balanced, before the move starts at 3 s
    assert np.nanmax(np.abs(series['psi'][settled])) < 0.02, logs_text
    moving = t >= 2.0
    # Wall-clock timing adds latency the lockstep run does not have (0.03 m there): measured
    # 0.04-0.07 m on the shared 2-core VM; 0.1 m still fails a robot that does not track.
    assert np.nanmax(np.abs(series['x'] - series['x_r'])[moving]) < 0.1, logs_text


def test_launcher_selects_the_mujoco_graph():
    """``twsbr-launch --plant mujoco`` swaps the simulator for MuJoCo + adapter, nothing else."""
    from twsbr_bringup.launch import build_parser, graph_commands

    args = build_parser().parse_args(['--plant', 'mujoco', '--out', 'unused'])
    commands = graph_commands(args)
    modules = {name: cmd[cmd.index('-m') + 1] for name, cmd in commands.items()}
    assert modules['sim'] == 'twsbr_mujoco.plant_node'
    assert modules['adapter'] == 'twsbr_ros2_control.adapter_node'
    assert modules['observer'] == 'twsbr_observer.observer_node'
    assert modules['controller'] == 'twsbr_controller.controller_node'
    model_args = build_parser().parse_args(['--out', 'unused'])
    assert 'adapter' not in graph_commands(model_args)
