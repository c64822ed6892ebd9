"""A killed controller in real time: the simulator zeroes the wheels after ``hold_timeout``, a
controller started again takes over with the limit applied, and the robot is either still up
or stopped safely (the restarted controller latches ``fallen`` and commands zero).

The four nodes run as processes under the fault suite's harness
(:mod:`twsbr_testing.fault_harness`); the controller is killed (SIGKILL) at t = 1.5 s of plant
time and started again at once with the same command line.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from twsbr_testing.fault_harness import (
    BALANCED_PSI,
    DURATION_S,
    Fault,
    assert_no_crash_and_torque_limited,
    kill_and_start_again,
    run_graph,
)

pytestmark = pytest.mark.ros

#: Plant time [s] at which the controller is killed.
KILL_AT_S = 1.5
#: Wall time [s] from the restarted controller's process start to its first wheel command, a
#: bound on a loaded machine (`bench/controller_startup.py` measures it: the README's
#: startup-bench block).
COMMANDING_WITHIN_S = 10.0


def test_controller_kill_and_restart_leaves_the_robot_up_or_stopped_safely(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    log = tmp_path / "controller_restarted.log"

    def kill_and_restart(probe, procs) -> dict[str, float]:  # noqa: ANN001
        killed_at, _ = kill_and_start_again(probe, procs, "controller", KILL_AT_S, ros_env,
                                            tmp_path / "fault_injection.yaml", log)  # fmt: skip
        start, before = time.monotonic(), len(probe.commands)
        # The first wheel command of the new process (the probe records every one it sees),
        # unless the robot falls first: then the simulator stops and nothing is estimated.
        def fallen() -> bool:
            return probe.diagnostics.get("twsbr_sim", {}).get("finished") == "True"

        while len(probe.commands) == before and not fallen() and time.monotonic() < start + 60:
            time.sleep(0.005)
        commanding = len(probe.commands) > before
        return {"killed_at": killed_at, "psi_at_restart_end": probe.psi[-1][1],
                "commanding_after_s": time.monotonic() - start if commanding else None}

    result = run_graph(ros_env, Fault(), duration=DURATION_S, log_dir=tmp_path,
                       during=kill_and_restart)  # fmt: skip
    restarted = log.read_text()
    logs = "\n".join(f"--- {n}\n{t[-2500:]}" for n, t in result.stderr.items())
    logs += f"\n--- restarted controller\n{restarted[-2500:]}"
    assert "Traceback" not in restarted, logs
    assert_no_crash_and_torque_limited(result)
    extra = result.extra
    assert extra["killed_at"] >= KILL_AT_S, logs
    sim, controller = result.diagnostics["twsbr_sim"], result.diagnostics["twsbr_controller"]
    # The simulator did not hold the dead controller's torque: the outage zeroed it.
    assert int(sim["hold_timeouts"]) >= 1, (sim, logs)
    commanding = extra["commanding_after_s"]
    if result.fell or controller["fault"] == "fallen":
        # Stopped safely: the robot went down on zero torque; a new controller that came up
        # meanwhile saw it down and latched (only zero is commanded from then on).
        assert commanding is None or controller["fault"] == "fallen", (controller, logs)
        if controller["fault"] == "fallen":
            assert result.last_command == (0.0, 0.0), (result.last_command, logs)
        outcome = "stopped safely"
    else:
        assert commanding is not None and commanding < COMMANDING_WITHIN_S, logs
        assert controller["fault"] == "none", (controller, logs)
        assert result.psi_final_max < BALANCED_PSI, (result.psi_final_max, logs)
        outcome = "kept balancing"
    when = "never (the robot fell first)" if commanding is None else f"{commanding:.2f} s"
    print(f"\n[controller restart] killed at t = {extra['killed_at']:.3f} s; new controller "
          f"commanding after {when}; {outcome} (fell={result.fell}, at sample "
          f"{result.sample}); fault={controller.get('fault')} "
          f"hold_timeouts={sim['hold_timeouts']} max_torque={result.max_applied_torque:.1f} "
          f"psi_final={result.psi_final_max:.3f}")
