"""Fault-injection suite: the real-time graph (four node processes) under bad input, and
started in different orders.

Each test runs paper scenario 1 in real time for a few seconds with one fault between the
simulator and the observer (or on every input topic), then checks that no node crashed (each
is alive at the end and exits 0 on SIGINT, no traceback), that the torque the plant was
driven with never exceeded the limit, what the robot did (kept balancing, or stopped safely
with the controller's fault latched), and that the nodes counted what they rejected. The
README's fault table summarises these runs. A run that fails while the machine itself
stalled is run once more (``rerun_after_machine_stall``); any other failure fails.
"""

from __future__ import annotations

import json
import math
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

import twsbr_core
from twsbr_common import topics
from twsbr_common.runtime import DATA_QOS
from twsbr_testing.fault_harness import (
    DURATION_S,
    Fault,
    Probe,
    RunResult,
    assert_balanced,
    assert_no_crash_and_torque_limited,
    run_graph,
)
from twsbr_testing.stalls import rerun_after_machine_stall
from twsbr_testing.start_order import representative_orders, run_order

pytestmark = pytest.mark.ros


#: Faults start at this time [s] of the run; bursts recur every PERIOD for BURST seconds.
FAULT_START_S = 1.0


PERIOD_S = 1.0


BURST_S = 0.05


def in_burst(t: float) -> bool:
    return t >= FAULT_START_S and (t % PERIOD_S) < BURST_S


def copy_with(msg: JointState, position: list[float]) -> JointState:
    return JointState(header=msg.header, name=list(msg.name), position=position)


class RandomDropout(Fault):
    def __init__(self, probability: float) -> None:
        self.rng = random.Random(5)
        self.probability = probability

    def measurement(self, msg, t, send, probe):  # noqa: ANN001, ANN201
        if t < FAULT_START_S or self.rng.random() >= self.probability:
            send(msg)


class BurstDropout(Fault):
    def measurement(self, msg, t, send, probe):  # noqa: ANN001, ANN201
        if not in_burst(t):
            send(msg)


class NanBurst(Fault):
    def measurement(self, msg, t, send, probe):  # noqa: ANN001, ANN201
        send(copy_with(msg, [math.nan, math.nan, math.nan]) if in_burst(t) else msg)


class DuplicateAndReorder(Fault):
    """Every message is sent twice; pairs of consecutive messages are swapped."""

    def __init__(self) -> None:
        self.held: JointState | None = None

    def measurement(self, msg, t, send, probe):  # noqa: ANN001, ANN201
        if t < FAULT_START_S:
            send(msg)
            return
        if self.held is None:
            self.held = msg
            return
        for m in (msg, msg, self.held, self.held):
            send(m)
        self.held = None


class Delayed(Fault):
    """Every message is delayed by a random 0-20 ms (so some also arrive out of order)."""

    def __init__(self) -> None:
        self.rng = random.Random(7)

    def measurement(self, msg, t, send, probe):  # noqa: ANN001, ANN201
        if t < FAULT_START_S:
            send(msg)
        else:
            probe.send_later(msg, self.rng.uniform(0.0, 0.020))


class WrongLength(Fault):
    """With every measurement, one wrong-length message on each input topic of the graph
    (after the real one: the stamp order stays intact, only the length is wrong)."""

    def __init__(self) -> None:
        self.pubs: dict[str, Any] | None = None

    def measurement(self, msg, t, send, probe):  # noqa: ANN001, ANN201
        if self.pubs is None:
            self.pubs = {
                topic: probe.create_publisher(msg_type, topic, DATA_QOS)
                for topic, msg_type in (
                    (topics.CONTROL_EFFORT, JointState),
                    (topics.ESTIMATED_STATE, JointState),
                    (topics.ESTIMATED_SLOPE, JointState),
                    (topics.REFERENCE, JointTrajectory),
                    (topics.WHEEL_EFFORT_COMMANDS, Float64MultiArray),
                )
            }
        send(msg)
        if t < FAULT_START_S:
            return
        send(copy_with(msg, [0.0, 0.0]))
        h, names = msg.header, list(topics.COORDINATES)
        pubs = self.pubs
        pubs[topics.CONTROL_EFFORT].publish(
            JointState(header=h, name=["psi", "delta", "l", "r"], effort=[0.0, 0.0])
        )
        pubs[topics.ESTIMATED_STATE].publish(
            JointState(header=h, name=names, position=[0.0] * 3, velocity=[0.0] * 2)
        )
        pubs[topics.ESTIMATED_SLOPE].publish(JointState(header=h, name=["alpha"], position=[]))
        pubs[topics.REFERENCE].publish(JointTrajectory(header=h, joint_names=names, points=[
            JointTrajectoryPoint(positions=[0.0] * 3, velocities=[0.0] * 3, accelerations=[0.0])
        ]))  # fmt: skip
        pubs[topics.WHEEL_EFFORT_COMMANDS].publish(Float64MultiArray(data=[0.0, 0.0, 0.0]))


def summary(name: str, result: RunResult) -> None:
    """One line per run (``pytest -s``): the numbers the README table quotes."""
    print(
        f"\n[{name}] fell={result.fell} samples={result.sample} "
        f"max_torque={result.max_applied_torque:.1f} psi_final={result.psi_final_max:.3f} "
        f"fault={result.diagnostics['twsbr_controller']['fault']} "
        f"observer={result.rejected('twsbr_observer')} "
        f"degraded/dropouts={result.diagnostics['twsbr_observer'].get('dropouts')}/"
        f"{result.diagnostics['twsbr_observer'].get('missing_samples')} "
        f"controller={result.rejected('twsbr_controller')} sim={result.rejected('twsbr_sim')} "
        f"extra={result.extra}"
    )


def run(name: str, ros_env: dict[str, str], tmp_path: Path, fault: Fault, **kw: Any) -> RunResult:
    result = run_graph(ros_env, fault, duration=DURATION_S, log_dir=tmp_path, **kw)
    summary(name, result)
    assert_no_crash_and_torque_limited(result)
    return result


@rerun_after_machine_stall
def test_random_measurement_dropouts_10_percent(ros_env, tmp_path):
    result = run("dropout 10%", ros_env, tmp_path, RandomDropout(0.10))
    assert_balanced(result)
    observer = result.diagnostics["twsbr_observer"]
    # ~10% of ~1000 samples, counted from the stamps of the samples that did arrive
    assert 40 <= int(observer["missing_samples"]) <= 200, observer


@rerun_after_machine_stall
def test_measurement_dropout_bursts_of_50_ms(ros_env, tmp_path):
    result = run("dropout bursts", ros_env, tmp_path, BurstDropout())
    assert_balanced(result)
    observer = result.diagnostics["twsbr_observer"]
    assert int(observer["dropouts"]) >= 4 and int(observer["missing_samples"]) >= 40, observer


@rerun_after_machine_stall
def test_nan_bursts_are_rejected_and_the_robot_balances(ros_env, tmp_path):
    result = run("NaN bursts", ros_env, tmp_path, NanBurst())
    assert_balanced(result)
    assert result.rejected("twsbr_observer")["measured_positions:non_finite"] >= 40


@rerun_after_machine_stall
def test_duplicated_and_reordered_measurements(ros_env, tmp_path):
    result = run("duplicate+reorder", ros_env, tmp_path, DuplicateAndReorder())
    assert_balanced(result)
    # every second sample arrives after its successor: rejected as out of order (and its
    # duplicate too), so half the samples are lost
    assert result.rejected("twsbr_observer")["measured_positions:stamp_order"] >= 400


@rerun_after_machine_stall
def test_delayed_measurements(ros_env, tmp_path):
    result = run("delayed 0-20 ms", ros_env, tmp_path, Delayed())
    assert_balanced(result)


@rerun_after_machine_stall
def test_paper_scenario_1s_own_start_balances_in_real_time(ros_env, tmp_path):
    """No fault, from psi(0) = 0.5 rad with the paper's initial estimate (shipped scenario):
    the primed start-up and the default law recover and balance (at about half the torque
    limit, or at the limit after a command outage of the loaded machine). The fault rows keep
    the upright start: at t = 1 s, when their faults begin, the robot is still recovering
    from 0.5 rad (README)."""
    scenario = Path(twsbr_core.__file__).parent / "scenarios" / "paper_scenario_1.yaml"
    result = run("scenario 1's start", ros_env, tmp_path, Fault(), scenario=scenario)
    assert_balanced(result)


@rerun_after_machine_stall
def test_wrong_length_messages_on_every_input_topic(ros_env, tmp_path):
    result = run("wrong length", ros_env, tmp_path, WrongLength())
    assert_balanced(result)
    for node, topic in (
        ("twsbr_observer", "measured_positions"),
        ("twsbr_observer", "control_effort"),
        ("twsbr_controller", "estimated_state"),
        ("twsbr_controller", "estimated_slope"),
        ("twsbr_controller", "reference"),
        ("twsbr_reference", "estimated_slope"),
        ("twsbr_sim", "wheel_effort_commands"),
    ):
        assert result.rejected(node).get(f"{topic}:length", 0) >= 100, (node, topic)


@rerun_after_machine_stall
def test_garbage_flood_on_every_input_topic(ros_env, tmp_path):
    """A process publishes malformed messages on all six input topics, 10 kHz target each."""

    def flood(probe: Probe, procs: dict[str, subprocess.Popen[str]]) -> dict[str, Any]:
        proc = subprocess.run(
            [sys.executable, "-m", "twsbr_testing.fault_harness",
             "--duration", "3", "--rate", "10000"],
            env=ros_env, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-3000:]
        rates = json.loads(proc.stdout.strip().splitlines()[-1])
        return {"flood_hz_per_topic": round(min(rates.values()))}

    result = run("garbage flood", ros_env, tmp_path, Fault(), during=flood)
    # Stops safely: NaN / absurd estimates latch the controller's fault; or the flood starves
    # the loop first, for estimate_timeout (stale) or until the robot topples (fallen). Zero
    # torque at the end either way.
    controller = result.diagnostics["twsbr_controller"]
    assert controller["fault"] in ("invalid_estimate", "stale_estimate", "fallen"), controller
    assert result.last_command == (0.0, 0.0), result.last_command
    total = sum(sum(result.rejected(n).values()) for n in result.diagnostics)
    assert total > 1000, total


# ------------------------------------------------------------------------------------------
# Start orders: the four nodes started one by one (the README's hand start, and others).
START_GAP_S = 0.5  # after the previous node is visible in the graph


START_DURATION_S = 3.0


@pytest.mark.parametrize("order", representative_orders(), ids="-".join)
@rerun_after_machine_stall
def test_every_start_order_balances_from_the_first_step(ros_env, tmp_path, order):
    """Whatever the order, the simulator holds the robot (sample 0 republished, not
    integrated) until the loop has answered sample 0; its first step [t_0, t_1] is
    integrated under the controller's command for sample 0, never on zero torque, and only
    after that command existed; the robot balances. All 24 orders: bench/start_orders.py."""
    result = run_order(ros_env, order, gap=START_GAP_S, duration=START_DURATION_S,
                       log_dir=tmp_path)
    print(f"\n[start order] {result.line()}")
    logs = "\n".join(f"--- {n}\n{text[-1500:]}" for n, text in result.logs.items())
    for name, text in result.logs.items():
        assert "Traceback" not in text, f"{name}:\n{text[-3000:]}"
    assert result.returncodes == dict.fromkeys(result.returncodes, 0), (result.returncodes, logs)
    assert f"end of scenario: {int(START_DURATION_S * 200) + 1} samples" in result.logs["sim"], logs
    assert result.held, "the plant moved before the loop was closed"
    assert result.command_0 is not None, logs
    assert result.first_effort_stamp == 0.0 and result.first_effort == result.command_0, (
        result.first_effort, result.command_0)
    assert result.step_after_loop_s > 0.0, result.step_after_loop_s
    assert result.zero_torque_s == 0.0 and result.zero_steps_first_s == 0, result.line()
    assert result.balanced(), (result.line(), logs)
