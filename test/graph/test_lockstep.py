"""The four nodes as processes (via ``twsbr-launch``) in lockstep reproduce the offline run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twsbr_core.loop import COLUMNS
from twsbr_core.scenario import load_scenario
from twsbr_offline.metrics import SCENARIO_1_BOUNDS
from twsbr_offline.simulation import simulate

DURATION_S = 25.0


#: Columns that must match the offline simulator (state, estimate, reference, torques).
PARITY_COLUMNS = [c for c in COLUMNS if c not in ('s_2',)]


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
    assert len(graph) == len(offline.data)
    for name in PARITY_COLUMNS:
        a, b = offline.column(name), graph[name]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        ok = ~np.isnan(a)
        assert np.max(np.abs(a[ok] - b[ok]), initial=0.0) <= 1e-6, name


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
