"""The four nodes as processes (via ``twsbr-launch``) in lockstep reproduce the offline run."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twsbr_core.loop import COLUMNS
from twsbr_core.scenario import load_scenario
from twsbr_offline.metrics import SCENARIO_1_BOUNDS
from twsbr_offline.simulation import SimulationResult, simulate

DURATION_S = 25.0


#: Columns that must match the offline simulator (state, estimate, reference, torques).
PARITY_COLUMNS = [c for c in COLUMNS if c not in ('s_2',)]


def assert_parity(graph: np.ndarray, offline: SimulationResult) -> None:
    """The graph's time series equals the offline run's in :data:`PARITY_COLUMNS` (1e-6)."""
    assert len(graph) == len(offline.data)
    for name in PARITY_COLUMNS:
        a, b = offline.column(name), graph[name]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        ok = ~np.isnan(a)
        assert np.max(np.abs(a[ok] - b[ok]), initial=0.0) <= 1e-6, name


@pytest.mark.ros
def test_lockstep_graph_matches_offline(ros_env: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / 'run'
    cmd = [
        sys.executable, '-m', 'twsbr_bringup.launch', '--scenario', 'paper_scenario_1',
        '--mode', 'lockstep', '--duration', str(DURATION_S), '--timeout', '75', '--no-figures',
        '--out', str(out),
    ]
    proc = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, proc.stderr[-4000:]
    metrics = json.loads((out / 'metrics.json').read_text())
    assert metrics['fell'] is False
    assert metrics['x_max_abs_error_m'] < SCENARIO_1_BOUNDS.x_error_m
    assert metrics['alpha_settle_s'] is not None
    assert metrics['alpha_settle_s'] <= SCENARIO_1_BOUNDS.alpha_settle_s

    graph = np.genfromtxt(out / 'timeseries.csv', delimiter=',', names=True)
    assert list(graph.dtype.names) == list(COLUMNS)
    offline = simulate(load_scenario('paper_scenario_1').with_overrides(duration=DURATION_S))
    assert_parity(graph, offline)


@pytest.mark.ros
def test_lqr_baseline_runs_in_the_graph_like_offline(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    """``--control-law lqr`` gives controller and observer the baseline (LQR + linear observer)."""
    out = tmp_path / 'lqr'
    cmd = [
        sys.executable, '-m', 'twsbr_bringup.launch', '--scenario', 'paper_scenario_1',
        '--mode', 'lockstep', '--duration', '3', '--control-law', 'lqr', '--timeout', '60',
        '--no-figures', '--out', str(out),
    ]
    proc = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, proc.stderr[-4000:]
    graph = np.genfromtxt(out / 'timeseries.csv', delimiter=',', names=True)
    offline = simulate(
        load_scenario('paper_scenario_1').with_overrides(duration=3.0, law='lqr')
    )
    assert np.all(graph['alpha_hat'] == 0.0)  # the baseline has no slope estimate
    for name in ('x', 'psi', 'x_hat', 'psi_dot_hat', 'c_psi', 'c_delta'):
        np.testing.assert_allclose(graph[name], offline.column(name), rtol=0, atol=1e-6)


@pytest.mark.ros
def test_disturbance_aware_observer_runs_in_the_graph_like_offline(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    """``--observer-disturbance-model-*`` gives the observer node the disturbance model."""
    out = tmp_path / 'dob'
    model = {'x': [3.0], 'psi': [2.0], 'delta': [5.0]}
    flags = [a for ch, w in model.items()
             for a in (f'--observer-disturbance-model-{ch}', *map(str, w))]
    cmd = [
        sys.executable, '-m', 'twsbr_bringup.launch', '--scenario', 'paper_scenario_2',
        '--mode', 'lockstep', '--duration', '3', *flags, '--timeout', '60', '--no-figures',
        '--out', str(out),
    ]
    proc = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, proc.stderr[-4000:]
    graph = np.genfromtxt(out / 'timeseries.csv', delimiter=',', names=True)
    overrides = {f'observer.disturbance_model.{ch}': w for ch, w in model.items()}
    offline = simulate(
        load_scenario('paper_scenario_2', overrides).with_overrides(duration=3.0)
    )
    default = simulate(load_scenario('paper_scenario_2').with_overrides(duration=3.0))
    # The graph ran the disturbance-aware observer, not (7): its estimates differ from (7)'s.
    assert np.max(np.abs(graph['alpha_hat'] - default.column('alpha_hat'))) > 1e-3
    assert_parity(graph, offline)


@pytest.mark.ros
def test_an_expected_delay_runs_in_the_graph_like_offline(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    """``control.expected_delay``: the observer node's command queue (by the control_effort
    stamps), the reference node's lead and the controller's prediction over its own commands
    give the offline numbers, with an actuator delay of 1.5 periods in the simulator."""
    out = tmp_path / 'delay'
    cmd = [
        sys.executable, '-m', 'twsbr_bringup.launch', '--scenario', 'paper_scenario_1',
        '--mode', 'lockstep', '--duration', '3', '--actuator-delay', '0.0075',
        '--control-expected-delay', '0.0075', '--timeout', '60', '--no-figures',
        '--out', str(out),
    ]
    proc = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, proc.stderr[-4000:]
    graph = np.genfromtxt(out / 'timeseries.csv', delimiter=',', names=True)
    base = load_scenario('paper_scenario_1').with_overrides(duration=3.0)
    scenario = dataclasses.replace(
        base,
        controller=dataclasses.replace(base.controller, expected_delay=0.0075),
        actuator=dataclasses.replace(base.actuator, delay=0.0075),
    )
    offline = simulate(scenario)
    assert len(graph) == len(offline.data)
    for name in ('x', 'psi', 'x_hat', 'psi_dot_hat', 'alpha_hat', 'x_r', 'c_psi', 'c_delta'):
        np.testing.assert_allclose(graph[name], offline.column(name), rtol=0, atol=1e-6)


@pytest.mark.ros
def test_mpc_runs_in_the_graph_like_offline(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    """``--control-law mpc``: the controller node solves the MPC (twsbr_mpc, found by the
    core's builder) on the baseline's observer; every column equals the offline run to 1e-9."""
    out = tmp_path / 'mpc'
    cmd = [
        sys.executable, '-m', 'twsbr_bringup.launch', '--scenario', 'paper_scenario_1',
        '--mode', 'lockstep', '--duration', '3', '--control-law', 'mpc',
        '--control-torque-limit', '20', '--timeout', '60', '--no-figures', '--out', str(out),
    ]
    proc = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, proc.stderr[-4000:]
    graph = np.genfromtxt(out / 'timeseries.csv', delimiter=',', names=True)
    scenario = load_scenario(
        'paper_scenario_1', {'control.torque_limit': 20.0}
    ).with_overrides(duration=3.0, law='mpc')
    offline = simulate(scenario)
    assert not offline.fell and len(graph) == len(offline.data)
    assert np.max(np.abs(offline.column('c_left'))) == 20.0  # the limit was active
    # Not bit for bit: ProxQP's sums can round differently from one process to the next (a
    # fresh-clone run differed by 1.6e-14 m in x); 1e-9 is far below anything physical.
    for name in PARITY_COLUMNS:
        np.testing.assert_allclose(graph[name], offline.column(name), rtol=0, atol=1e-9,
                                   err_msg=name)
