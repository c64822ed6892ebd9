"""Recovery in real time: the simulator is killed (SIGKILL) mid-run and started again; the
observer, reference and controller follow its new time base by themselves (no
``twsbr-reset``) and the robot balances on the new run.

The four nodes run as processes under the fault suite's harness
(:mod:`twsbr_testing.fault_harness`: a probe forwards the simulator's measurements
unchanged), so the observer sees the restart as stamps that go back from about 1.5 s to 0
after a silence.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest

from twsbr_testing.fault_harness import (
    BALANCED_PSI,
    TORQUE_LIMIT,
    Fault,
    kill_and_start_again,
    run_graph,
)

pytestmark = pytest.mark.ros

DURATION_S = 5.0
#: Plant time [s] of the first run at which the simulator is killed.
KILL_AT_S = 1.5
#: Wall time [s] from the start of the new simulator process to its loop closing (sample 0
#: answered): its own start-up (Python, scipy, DDS discovery, the 0.5 s barrier), on a shared
#: 2-core machine. The other nodes add nothing once they follow the new time base.
RESTART_WITHIN_S = 10.0


def test_simulator_restart_is_followed_by_balance_without_a_reset(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    sim_log = tmp_path / "sim_restarted.log"
    seen: dict[str, object] = {}

    def kill_and_restart(probe, procs) -> dict[str, float]:  # noqa: ANN001
        killed_at, started_wall = kill_and_start_again(
            probe, procs, "sim", KILL_AT_S, ros_env, tmp_path / "fault_injection.yaml", sim_log)
        start = time.monotonic()
        # Wait for the new run's sample 0 (ground truth stamped 0 after the kill).
        n = len(probe.psi)
        seen.update(probe=probe, restart_index=n)
        while time.monotonic() < start + 60.0 and not any(
            t == 0.0 for t, _ in probe.psi[n:]
        ):
            time.sleep(0.01)
        return {"killed_at": killed_at, "started_wall": started_wall}

    result = run_graph(ros_env, Fault(), duration=DURATION_S, log_dir=tmp_path,
                       during=kill_and_restart)  # fmt: skip
    restarted = sim_log.read_text()
    logs = "\n".join(f"--- {n}\n{t[-2500:]}" for n, t in result.stderr.items())
    logs += f"\n--- restarted sim\n{restarted[-2500:]}"
    if "probe" in seen:  # max |psi| [rad] per second of each run, for the failure message
        psi = seen["probe"].psi
        cut = seen["restart_index"]
        for name, run in (("first run", psi[:cut]), ("new run", psi[cut:])):
            per_second = {}
            for t, value in run:
                per_second[int(t)] = max(per_second.get(int(t), 0.0), abs(value))
            logs += f"\n--- {name}: max |psi| per second {per_second}"
    assert result.extra["killed_at"] >= KILL_AT_S, logs
    for text in [restarted, *result.stderr.values()]:
        assert "Traceback" not in text, logs
    assert result.returncodes == dict.fromkeys(result.returncodes, 0), (result.returncodes, logs)
    # The new run started by itself (primed round trip through the loop) and balanced.
    assert "loop closed" in restarted, logs
    diagnostics = result.diagnostics
    controller, observer = diagnostics["twsbr_controller"], diagnostics["twsbr_observer"]
    assert controller["fault"] == "none", f"{controller}\n{diagnostics['twsbr_sim']}\n{logs}"
    assert not result.fell, f"{diagnostics['twsbr_sim']}\n{logs}"
    assert result.psi_final_max < BALANCED_PSI, f"{result.psi_final_max}\n{logs}"
    assert result.max_applied_torque <= TORQUE_LIMIT
    # Each node followed the new time base exactly once, and rejected nothing for it.
    for node in ("twsbr_observer", "twsbr_reference", "twsbr_controller"):
        assert diagnostics[node]["time_base_restarts"] == "1", (node, diagnostics[node])
    assert "measured_positions.rejected.stamp_order" not in observer, observer
    assert all(v == "0" for k, v in controller.items() if k.endswith(".rejected")), controller
    # How long the robot was without the loop: from the kill to the new run's sample 0.
    closed = re.search(r"\[(\d+\.\d+)\] \[twsbr_sim\]: loop closed", restarted)
    assert closed is not None, logs
    up_after = float(closed.group(1)) - result.extra["started_wall"]
    assert up_after < RESTART_WITHIN_S, logs
    print(f"\n[sim restart] killed at t = {result.extra['killed_at']:.3f} s; loop closed "
          f"{up_after:.2f} s after the new process started; new run "
          f"psi_final={result.psi_final_max:.3f} max_torque={result.max_applied_torque:.1f} "
          f"controller fault={controller['fault']} restarts: observer "
          f"{observer['time_base_restarts']} controller {controller['time_base_restarts']}")
