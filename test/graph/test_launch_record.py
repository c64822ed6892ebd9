"""``twsbr-launch --record``: the bag holds every sample, and its report equals the run's."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

DURATION_S = 6.0


@pytest.mark.ros
def test_launch_records_a_bag_whose_report_matches_the_run(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    out = tmp_path / 'run'
    launch = [
        sys.executable, '-m', 'twsbr_bringup.launch', '--scenario', 'paper_scenario_1',
        '--mode', 'lockstep', '--duration', str(DURATION_S), '--timeout', '60', '--no-figures',
        '--record', '--out', str(out),
    ]
    proc = subprocess.run(launch, env=ros_env, capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, proc.stderr[-4000:]
    run_metrics = json.loads((out / 'metrics.json').read_text())
    samples = run_metrics['samples']
    assert samples == int(DURATION_S * 200) + 1

    with Reader(out / 'bag') as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        stamps = set()
        for connection, _t, raw in reader.messages():
            if connection.topic == '/estimated_state':
                stamps.add(raw[4:12])  # header.stamp bytes after the CDR header
    # Sample 0 may be repeated during the start-up handshake; every sample is present.
    assert counts['/measured_positions'] >= samples
    assert counts['/control_effort'] >= samples
    assert len(stamps) == samples

    report = tmp_path / 'report'
    proc = subprocess.run(
        [sys.executable, '-m', 'twsbr_tools.report', str(out / 'bag'), '--out', str(report)],
        env=ros_env, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    bag_metrics = json.loads((report / 'metrics.json').read_text())
    for key in ('fell', 'alpha_final_abs_error_rad', 'torque_max_abs_Nm', 'velocity_rmse',
                'psi_ref_max_abs_error_rad', 'sim_seconds'):
        assert bag_metrics[key] == pytest.approx(run_metrics[key], rel=1e-9, abs=1e-12), key
    assert (report / 'report.html').is_file()
