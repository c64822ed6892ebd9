"""The ROS user's path: ``colcon build`` of src/, ``source install/setup.bash``, ``ros2 run``.

README "On a real ROS 2 Jazzy install" is what this test does: it builds every package of
``src/`` with colcon (from PyPI, pinned in requirements.txt) into a temporary workspace,
sources the workspace's ``install/setup.bash``, finds each node's executable the way
``ros2 run <package> <executable>`` does (the package's prefix from the ament index, then
``lib/<package>/<executable>``), and runs a short lockstep graph with the installed
``twsbr-launch``, which starts those executables; the run equals the offline simulation bit
for bit, as the graph started from the source tree does (test_lockstep.py).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twsbr_core.scenario import load_scenario
from twsbr_offline.io import read_timeseries_csv
from twsbr_offline.simulation import simulate
from twsbr_testing.paths import ROOT

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: (package, executable) of the four nodes: the ``ros2 run`` names.
NODES = (
    ('twsbr_sim', 'sim_node'),
    ('twsbr_observer', 'observer_node'),
    ('twsbr_reference', 'reference_node'),
    ('twsbr_controller', 'controller_node'),
)
DURATION_S = 3.0

#: What ``ros2 run`` does to find an executable, run after sourcing the workspace.
_FIND = """
import json, os, sys
from ament_index_python.packages import get_package_prefix
found = {}
for package, executable in json.loads(sys.argv[1]):
    path = os.path.join(get_package_prefix(package), 'lib', package, executable)
    found[f'{package}/{executable}'] = path if os.access(path, os.X_OK) else None
import twsbr_core
found['twsbr_core'] = twsbr_core.__file__
print(json.dumps(found))
"""


def _sourced(workspace: Path, *command: str, env: dict[str, str], timeout: float) -> str:
    """Run ``command`` in bash after ``source install/setup.bash``; its stdout."""
    script = 'source install/setup.bash && exec "$@"'
    proc = subprocess.run(
        ['bash', '-c', script, 'sourced', *command], cwd=workspace, env=env,
        capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


@pytest.fixture(scope='module')
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A colcon workspace with every package of src/ built and installed."""
    ws = tmp_path_factory.mktemp('colcon_ws')
    colcon = Path(sys.executable).with_name('colcon')
    proc = subprocess.run(
        [str(colcon), 'build', '--base-paths', str(ROOT / 'src'), '--build-base', 'build',
         '--install-base', 'install', '--event-handlers', 'console_direct-'],
        cwd=ws, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    return ws


def test_colcon_builds_every_package_with_its_ament_marker(workspace: Path) -> None:
    packages = sorted(p.name for p in (ROOT / 'src').iterdir() if (p / 'package.xml').is_file())
    for package in packages:
        share = workspace / 'install' / package / 'share'
        assert (share / 'ament_index' / 'resource_index' / 'packages' / package).is_file()
        assert (share / package / 'package.xml').is_file()


def test_ros2_run_finds_the_nodes_and_the_graph_runs_from_the_install(
    workspace: Path, ros_env: dict[str, str], tmp_path: Path
) -> None:
    found = json.loads(_sourced(
        workspace, sys.executable, '-c', _FIND, json.dumps(NODES), env=ros_env, timeout=60))
    install = str(workspace / 'install')
    for package, executable in NODES:
        path = found[f'{package}/{executable}']
        assert path is not None, f'{package}/{executable} not found as ros2 run would'
        assert path == os.path.join(install, package, 'lib', package, executable)
    assert found['twsbr_core'].startswith(install)  # the installed packages, not the source tree

    out = tmp_path / 'run'
    launch = os.path.join(install, 'twsbr_bringup', 'lib', 'twsbr_bringup', 'twsbr-launch')
    proc = subprocess.run(
        ['bash', '-c', 'source install/setup.bash && exec "$@"', 'sourced', launch,
         '--scenario', 'paper_scenario_1', '--mode', 'lockstep', '--duration', str(DURATION_S),
         '--no-figures', '--timeout', '120', '--out', str(out)],
        cwd=workspace, env=ros_env, capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    for package, executable in NODES:  # the launcher started the installed executables
        assert os.path.join(install, package, 'lib', package, executable) in proc.stderr
    metrics = json.loads((out / 'metrics.json').read_text())
    assert not metrics['fell']
    graph = read_timeseries_csv(out / 'timeseries.csv')
    offline = simulate(load_scenario('paper_scenario_1').with_overrides(duration=DURATION_S))
    assert len(graph['t']) == len(offline.data)
    for name in ('x', 'psi', 'x_hat', 'alpha_hat', 'c_left', 'c_right'):
        np.testing.assert_array_equal(graph[name], offline.column(name), err_msg=name)
