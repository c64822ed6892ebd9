"""``twsbr-launch --rate 100 --mode realtime``: the overridden rate reaches every node that uses
it, so the observer's /diagnostics report no dropouts (issue 12's defect: its dropout monitor
kept the scenario's 200 Hz and counted every 100 Hz sample as a gap).

Real time: run it by hand under ``flock /tmp/twsbr-rt.lock`` (checked with 20 sequential runs).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from twsbr_common.health import DIAGNOSTICS, DIAGNOSTICS_QOS, statuses_named, values_of
from twsbr_core.scenario import load_yaml

pytestmark = pytest.mark.ros

RATE_HZ = 100.0
DURATION_S = 4.0


def upright_scenario(directory: Path) -> Path:
    """Paper scenario 1 upright at rest, the observer at the true state, no disturbance (the
    move starts at 5 s, the slope at 20 s): the robot stays at its equilibrium whatever the
    wall-clock latency, so the run lasts its whole duration on a loaded machine too. (With
    the disturbances, a command one 10 ms sample late now and then makes the coupled law
    oscillate and fall: issue 11.)"""
    from importlib import resources

    text = (resources.files("twsbr_core") / "scenarios" / "paper_scenario_1.yaml").read_text()
    data = load_yaml(text)
    data["name"] = "upright_100hz"
    data["initial_state"] = [0.0] * 6
    data["observer"]["initial_estimate"] = [0.0] * 6
    data["disturbance"] = []
    path = directory / "upright.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_rate_override_reaches_the_observer_no_dropouts(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    listener = Node("diagnostics_listener", context=context)
    arrays: list[DiagnosticArray] = []
    listener.create_subscription(DiagnosticArray, DIAGNOSTICS, arrays.append, DIAGNOSTICS_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    stop = threading.Event()
    spinner = threading.Thread(
        target=lambda: [executor.spin_once(0.05) for _ in iter(stop.is_set, True)], daemon=True
    )
    spinner.start()
    out = tmp_path / "run"
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "twsbr_bringup.launch", "--scenario",
             str(upright_scenario(tmp_path)), "--mode", "realtime", "--rate", str(RATE_HZ),
             "--duration", str(DURATION_S), "--diagnostics-period", "0.5", "--no-figures",
             "--timeout", "60", "--out", str(out)],
            env=ros_env, capture_output=True, text=True, timeout=90,
        )  # fmt: skip
    finally:
        stop.set()
        spinner.join(2.0)
        executor.shutdown()
        listener.destroy_node()
        context.try_shutdown()
    assert proc.returncode == 0, proc.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"]["control_rate"] == RATE_HZ and not metrics["fell"]
    observer = [values_of(s) for s in statuses_named(arrays, "twsbr_observer")]
    assert len(observer) >= 3, f"{len(observer)} observer statuses\n{proc.stderr[-2000:]}"
    last = max(observer, key=lambda v: int(v["measured_positions.accepted"]))
    # 100 Hz over most of the 4 s (the last report comes up to 0.5 s before the end).
    assert int(last["measured_positions.accepted"]) >= 0.75 * RATE_HZ * DURATION_S, last
    assert all(v["dropouts"] == "0" and v["missing_samples"] == "0" for v in observer), last
    assert all(v["degraded"] == "False" for v in observer), last
