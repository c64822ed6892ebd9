"""Could the real-time fault suite start from paper scenario 1's own start? Measure it.

Run from the repository root (five runs per law, about 20 s each)::

    flock /tmp/twsbr-rt.lock .venv/bin/python bench/fault_start.py [--runs 5] [--laws LAWS]

Each run is the fault suite's graph (:func:`twsbr_testing.fault_harness.run_graph`: the four
nodes as processes in real time, 200 Hz, the probe forwarding every measurement unchanged, no
fault) on ``paper_scenario_1`` as shipped: psi(0) = 0.5 rad and the paper's initial estimate,
judged at t = 5 s like every row of the suite. One line per run: fell, max |psi| over the last
second [rad], the largest torque the plant applied [N m] and the controller's latched fault;
then a summary per law. Before each law's runs, its offline run (model plant) says how far
from balance the robot still is at t = 1 s, when the fault rows' faults begin. Exit status 0
when every run of every law balanced, 1 otherwise.

Every ROS process uses ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_DOMAIN_ID`` from
the environment (else one reserved like ``bench/graph.py``'s) and a private ``ROS_LOG_DIR``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test' / 'support'))


def scenario_file(law: str, directory: Path) -> Path:
    """paper_scenario_1 as shipped, with ``control.law`` set to ``law``."""
    import twsbr_core

    shipped = Path(twsbr_core.__file__).parent / 'scenarios' / 'paper_scenario_1.yaml'
    data = yaml.safe_load(shipped.read_text())
    data['control']['law'] = law
    path = directory / f'paper_scenario_1_{law}.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def transient(law: str) -> str:
    """Offline (model plant, no ROS): how far scenario 1's start still is from balance when
    the fault rows' faults begin (t = 1 s) and after 2 s."""
    import numpy as np

    from twsbr_core.scenario import load_scenario
    from twsbr_offline.simulation import simulate

    result = simulate(load_scenario('paper_scenario_1').with_overrides(law=law, duration=5.0))
    t, psi = result.column('t'), np.abs(result.column('psi'))
    error = np.abs(result.column('x') - result.column('x_r'))
    parts = []
    for start, end in ((0.9, 1.0), (2.0, 5.0)):
        window = (t >= start) & (t < end)
        parts.append(f'[{start:g} s, {end:g} s): max |psi| {psi[window].max():.3f} rad, '
                     f'max |x - x_r| {error[window].max():.3f} m')
    return f'{law} offline: ' + '; '.join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('--runs', type=int, default=5, help='runs per law (%(default)s)')
    parser.add_argument('--laws', default='robust,coupled',
                        help='comma-separated control.law values (%(default)s)')
    args = parser.parse_args(argv)
    from twsbr_testing.fault_harness import Fault, run_graph

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from graph import ros_env_for_bench  # bench/graph.py

    root = Path(tempfile.mkdtemp(prefix='twsbr-fault-start-'))
    env, lock_fd = ros_env_for_bench(root)
    print(f'{platform.platform()}; cpu count {os.cpu_count()}; python '
          f'{platform.python_version()}; load average {os.getloadavg()[0]:.2f} (before); '
          f'logs in {root}', flush=True)
    all_balanced = True
    try:
        for law in args.laws.split(','):
            print(transient(law), flush=True)
            scenario = scenario_file(law, root)
            balanced = 0
            for i in range(args.runs):
                log_dir = root / f'{law}_{i}'
                log_dir.mkdir()
                r = run_graph(env, Fault(), log_dir=log_dir, scenario=scenario)
                fault = r.diagnostics.get('twsbr_controller', {}).get('fault', '?')
                ok = not r.fell and fault == 'none' and r.psi_final_max < 0.25
                balanced += ok
                print(f'{law} run {i + 1}: fell={r.fell} psi_last_s={r.psi_final_max:.3f} '
                      f'max_applied={r.max_applied_torque:.1f} N m fault={fault}', flush=True)
            all_balanced &= balanced == args.runs
            print(f'{law}: {balanced} of {args.runs} runs balanced from scenario 1\'s start '
                  f'(load average {os.getloadavg()[0]:.2f})', flush=True)
    finally:
        if lock_fd is not None:
            os.close(lock_fd)
    return 0 if all_balanced else 1


if __name__ == '__main__':
    raise SystemExit(main())
