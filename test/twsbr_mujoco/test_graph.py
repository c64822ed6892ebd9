"""MuJoCo plant + ros2_control adapter: kinematics, the MJCF model, and the unchanged graph.

* the adapter's kinematics on their own (wheel angles + pitch -> x, psi, delta; REP 103
  quaternion -> pitch; torque -> joint effort signs);
* the MuJoCo robot against the project's derived model, open loop (same physics);
* the graph (observer, reference, controller) + adapter + MuJoCo plant as processes in
  lockstep at 200 Hz: balances from 0.2 rad, tracks a 1 m move, holds on a 5 degree slope
  that appears at t = 10 s, alpha-hat within 0.01 rad of the slope 3 s after it appears.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from twsbr_bringup.processes import exited_early, stop_processes
from twsbr_core.loop import COLUMNS
from twsbr_core.models import make_model
from twsbr_core.scenario import load_scenario
from twsbr_mujoco.graph import ACCEPTANCE_SCENARIO, config_file, node_commands
from twsbr_mujoco.model import MujocoConfig
from twsbr_mujoco.offline import simulate_mujoco
from twsbr_testing.stalls import rerun_after_machine_stall

# ----------------------------------------------------------------------------------------
# The graph on the MuJoCo plant.
DURATION_S = 20.0


SLOPE_ONSET_S = 10.0


SLOPE_RAD = 0.0873


def _run_graph(ros_env: dict[str, str], tmp_path: Path, commands: dict[str, list[str]],
               timeout: float) -> tuple[dict[str, np.ndarray], float, str, np.ndarray]:
    """Start the processes, record with the launcher's Monitor until the plant exits; also
    the plant's ``ground_truth/effort`` as rows (t_k [s], C_L, C_R [N m])."""
    import rclpy
    from rclpy.context import Context
    from rclpy.task import Future
    from sensor_msgs.msg import JointState

    from twsbr_bringup.launch import Monitor
    from twsbr_common import topics
    from twsbr_common.executors import make_executor
    from twsbr_common.runtime import DATA_QOS, spin_until, stamp_ns
    from twsbr_core.timebase import time_from_ns

    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    monitor = Monitor(context)
    applied: list[tuple[float, float, float]] = []
    monitor.create_subscription(
        JointState, topics.GROUND_TRUTH_EFFORT,
        lambda m: applied.append((time_from_ns(stamp_ns(m.header.stamp)), *m.effort[:2])),
        DATA_QOS)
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
            dead = exited_early(procs)
            assert not dead, f'node(s) died: {dead}'
            time.sleep(0.05)
        assert procs['sim'].returncode == 0, 'MuJoCo plant did not finish in time'
        drain = time.monotonic() + 10.0  # the in-process recorder may lag on a loaded machine
        while not monitor.complete() and time.monotonic() < drain:
            time.sleep(0.01)
        wall = (monitor.last_wall or 0.0) - (monitor.first_wall or 0.0)
        series = monitor.series()
        complete = monitor.complete()
    finally:
        stop_processes(procs)
        stopped.set_result(None)
        spinner.join(timeout=5.0)
        # Destroyed, not only shut down: a live recorder node would go on serving its latched
        # recorder_ready to the next graph of this domain (twsbr_testing.domains).
        monitor.destroy_node()
        context.try_shutdown()
        for f in logs.values():
            f.close()
    logs_text = '\n'.join(f'--- {n}\n' + (tmp_path / f'{n}.log').read_text()[-1500:]
                          for n in commands)
    series['complete'] = np.array([complete])
    return series, wall, logs_text, np.array(sorted(applied)).reshape(-1, 3)


#: Law of the real-time MuJoCo run (see its docstring).
REALTIME_LAW = 'robust'


@pytest.mark.ros
def test_graph_balances_moves_and_holds_the_slope_on_mujoco(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    from twsbr_offline.metrics import compute_metrics

    scenario = config_file(ACCEPTANCE_SCENARIO)
    # A mirrored right hinge (as many URDFs have it): plant and adapter must agree on it.
    commands = node_commands(str(scenario), duration=DURATION_S,
                                   wheel_axis_signs=(1.0, -1.0))
    series, wall, logs_text, applied = _run_graph(ros_env, tmp_path, commands, timeout=100.0)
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

    # ground_truth/effort: what each step [t_k, t_{k+1}] was integrated with, i.e. the
    # controller's (C_L, C_R) of sample k (through the adapter and the mirrored hinge).
    np.testing.assert_array_equal(applied[:, 0], t[:-1])
    np.testing.assert_allclose(applied[:, 1], (series['c_psi'] - series['c_delta'])[:-1],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(applied[:, 2], (series['c_psi'] + series['c_delta'])[:-1],
                               rtol=0, atol=1e-9)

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


@pytest.mark.ros
@rerun_after_machine_stall
def test_graph_balances_on_mujoco_in_real_time(ros_env: dict[str, str], tmp_path: Path) -> None:
    """Wall-clock timer, zero-order hold, and the adapter's real-robot pairing (latest IMU).

    From the acceptance scenario's 0.2 rad lean, with the default (robust) law: the first
    swing asks for about 90 N m, and with wall-clock latency the coupled law's recovery
    diverged in about one run in five on the 2-core VM (it ran from 0.05 rad until then).

    A failed run is run once more only when the machine stalled for 0.2 s meanwhile
    (:func:`~twsbr_testing.stalls.rerun_after_machine_stall`): the adapter's command watchdog
    (0.2 s) then commands zero effort, as designed. A clean-clone CI run applied zero torque on
    the single step at 0.075 s, torque before and after it: that watchdog's signature.
    """
    data = yaml.safe_load(config_file(ACCEPTANCE_SCENARIO).read_text())
    data['control']['law'] = REALTIME_LAW
    scenario = tmp_path / 'mujoco_move_slope_default_law.yaml'
    scenario.write_text(yaml.safe_dump(data))
    commands = node_commands(str(scenario), mode='realtime', duration=6.0,
                                   pairing='latest')
    series, wall, logs_text, applied = _run_graph(ros_env, tmp_path, commands, timeout=40.0)
    series.pop('complete')
    plant_log = (tmp_path / 'sim.log').read_text()
    assert 'end of scenario: 1201 samples' in plant_log and 'fell' not in plant_log, logs_text
    # The plant started on the loop's torque: its first step [t_0, t_1] got the controller's
    # command for sample 0 (through the adapter's start-up gate), never zero. The plant says
    # so itself (ground_truth/effort has no start-up barrier). The recorder here has all of
    # sample 0 (the plant waits for its recorder_ready); in two clean-clone CI runs it did not:
    # the plant had a previous test's latched recorder_ready from a recorder node shut down
    # but alive in the same domain (now each test has a new domain: twsbr_testing.domains).
    started = re.search(r'starting the wall clock, holding \(C_L, C_R\) = \((\S+), (\S+)\)',
                        plant_log)
    assert started, logs_text
    assert series['t'][0] == 0.0, logs_text
    c_psi, c_delta = series['c_psi'][0], series['c_delta'][0]
    np.testing.assert_allclose([float(started[1]), float(started[2])],
                               [c_psi - c_delta, c_psi + c_delta], rtol=0, atol=1e-6,
                               err_msg=logs_text)
    # Torque on every step of the first 0.2 s the recorder heard (at least half of them).
    first = applied[applied[:, 0] < 0.2]
    assert len(first) >= 20, applied[:3]
    assert np.all(np.abs(first[:, 1:]).max(axis=1) > 1e-6), f'{first}\n{logs_text}'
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
