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
import signal
import subprocess
import time
from pathlib import Path

import pytest

from twsbr_testing.fault_harness import TORQUE_LIMIT, Fault, graph_processes, run_graph

pytestmark = pytest.mark.ros

DURATION_S = 5.0
#: Plant time [s] of the first run at which the simulator is killed.
KILL_AT_S = 1.5
#: Balancing: max |psi| [rad] over the last second of the new run (the fault suite's bound).
BALANCED_PSI = 0.25
#: Wall time [s] from the start of the new simulator process to its loop closing (sample 0
#: answered): its own start-up (Python, scipy, DDS discovery, the 0.5 s barrier), on a shared
#: 2-core machine. The other nodes add nothing once they follow the new time base.
RESTART_WITHIN_S = 10.0


def test_simulator_restart_is_followed_by_balance_without_a_reset(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    sim_log = tmp_path / "sim_restarted.log"

    def kill_and_restart(probe, procs) -> dict[str, float]:  # noqa: ANN001
        deadline = time.monotonic() + 30.0
        while probe.psi[-1][0] < KILL_AT_S and time.monotonic() < deadline:
            time.sleep(0.01)
        killed_at = probe.psi[-1][0]
        procs["sim"].send_signal(signal.SIGKILL)
        procs["sim"].wait(timeout=10)
        start, started_wall = time.monotonic(), time.time()
        command = graph_processes(DURATION_S + 30.0, tmp_path / "fault_injection.yaml")["sim"]
        handle = sim_log.open("w")
        procs["sim"] = subprocess.Popen(command, env=ros_env, stdout=handle,
                                        stderr=subprocess.STDOUT, text=True)  # fmt: skip
        # Wait for the new run's sample 0 (ground truth stamped 0 after the kill).
        n = len(probe.psi)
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
    assert result.extra["killed_at"] >= KILL_AT_S, logs
    for text in [restarted, *result.stderr.values()]:
        assert "Traceback" not in text, logs
    assert result.returncodes == dict.fromkeys(result.returncodes, 0), (result.returncodes, logs)
    # The new run started by itself (primed round trip through the loop) and balanced.
    assert "loop closed" in restarted, logs
    diagnostics = result.diagnostics
    controller, observer = diagnostics["twsbr_controller"], diagnostics["twsbr_observer"]
    assert controller["fault"] == "none", (controller, logs)
    assert not result.fell, diagnostics["twsbr_sim"]
    assert result.psi_final_max < BALANCED_PSI, result.psi_final_max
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
