"""The compiled loop (simulate / simulate_batch) against the classes the ROS nodes run.

One implementation of each algorithm (twsbr_core.kernels): the per-sample classes, a single
offline run and a batch of robots must give the same numbers bit for bit, and the plain-Python
fallback (no numba) the same logic.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np

from twsbr_offline.simulation import simulate
from twsbr_testing.scenarios import scenario_with_everything


def test_plain_python_fallback_runs_the_same_logic(tmp_path: Path) -> None:
    """NUMBA_DISABLE_JIT=1 runs kernels.py as Python: the same numbers (no fastmath)."""
    scenario = scenario_with_everything("coupled", duration=0.3)
    compiled = simulate(scenario).data
    (tmp_path / "scenario.pkl").write_bytes(pickle.dumps(scenario))
    code = (
        "import pickle, sys, numpy as np\n"
        "from twsbr_offline.simulation import simulate\n"
        "scenario = pickle.loads(open(sys.argv[1] + '/scenario.pkl', 'rb').read())\n"
        "np.save(sys.argv[1] + '/python.npy', simulate(scenario).data)\n"
    )
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    subprocess.run([sys.executable, "-c", code, str(tmp_path)], env=env, check=True, timeout=300)
    python = np.load(tmp_path / "python.npy")
    assert python.shape == compiled.shape
    np.testing.assert_allclose(python, compiled, rtol=1e-12, atol=1e-12)
