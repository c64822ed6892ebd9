"""Fault-injection harness: the real-time graph as processes, with faults between the nodes.

:func:`run_graph` starts the four nodes (``python -m ...``, as ``twsbr-launch`` does) in real
time, with the simulator's ``measured_positions`` remapped to ``raw/measured_positions``. A
probe node in the test process forwards each raw measurement to ``measured_positions`` through
a :class:`Fault` (drop, corrupt, duplicate, reorder, delay, add wrong-length messages), and
records the ground truth, the wheel commands and every node's ``/diagnostics``.

Run as a script, this module is the garbage flooder: it publishes malformed messages on every
input topic of the graph at a target rate and prints the rates it achieved as JSON.
"""

from __future__ import annotations

import argparse
import gc
import heapq
import json
import math
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

import twsbr_core
from twsbr_bringup import processes
from twsbr_bringup.launch import node_commands
from twsbr_common import topics
from twsbr_common.health import DIAGNOSTICS, DIAGNOSTICS_QOS, values_of
from twsbr_common.runtime import DATA_QOS, set_stamp, stamp_ns
from twsbr_core.safety import EFFORT_LIMIT

RAW_MEASUREMENTS = "raw/measured_positions"
NODE_NAMES = ("twsbr_sim", "twsbr_observer", "twsbr_reference", "twsbr_controller")
#: Per-wheel torque limit of paper_scenario_1 [N m].
TORQUE_LIMIT = 100.0
#: Length [s] of a fault run (the fault suite's test modules).
DURATION_S = 5.0
#: Balancing: |psi| [rad] over the last second (fault-free it stays below 0.075 rad on this
#: scenario; a burst of dropouts right before the end can add a few hundredths; a fall is
#: |psi| > 1 rad).
BALANCED_PSI = 0.25

Publish = Callable[[JointState], None]


class Fault:
    """Forwards each raw measurement unchanged; subclasses inject a fault."""

    def measurement(self, msg: JointState, t: float, send: Publish, probe: Probe) -> None:
        """Handle the raw measurement ``msg`` stamped ``t`` [s]; ``send`` forwards one."""
        send(msg)


@dataclass
class RunResult:
    """What a fault run did."""

    fell: bool
    finished: bool
    sample: int
    max_applied_torque: float  # [N m], from the simulator's diagnostics
    max_commanded_torque: float  # [N m], over the wheel_effort_commands the probe saw
    psi_final_max: float  # max |psi| [rad] over the last second before ``duration``
    last_command: tuple[float, ...] | None  # the controller's last wheel command
    diagnostics: dict[str, dict[str, str]]  # node -> last status values
    levels: dict[str, int]
    returncodes: dict[str, int | None]
    stderr: dict[str, str]
    extra: dict[str, Any] = field(default_factory=dict)
    #: Per stream at the probe: the longest wall-time gap [s] between two of its messages and
    #: the sample time [s] the run was at when it ended (:class:`LongestGap`).
    gaps: dict[str, tuple[float, float]] = field(default_factory=dict)

    def rejected(self, node: str) -> dict[str, int]:
        """Rejections by ``topic.reason`` of one node, from its last diagnostics."""
        prefix = ".rejected."
        return {
            k.replace(prefix, ":"): int(v)
            for k, v in self.diagnostics.get(node, {}).items()
            if prefix in k
        }


def assert_no_crash_and_torque_limited(result: RunResult) -> None:
    """No node crashed (no traceback, exit 0 on SIGINT); torques within the limit."""
    for name, text in result.stderr.items():
        assert "Traceback" not in text, f"{name}:\n{text[-3000:]}"
    failed = {n: c for n, c in result.returncodes.items() if c != 0}
    assert not failed, "\n".join([str(result.returncodes)] + [
        f"--- {n} (exit {c}):\n{result.stderr.get(n, '')[-6000:]}" for n, c in failed.items()])
    assert result.max_applied_torque <= TORQUE_LIMIT, result.max_applied_torque
    assert result.max_commanded_torque <= TORQUE_LIMIT, result.max_commanded_torque


def assert_balanced(result: RunResult) -> None:
    """The run kept balancing: no latched fault, no fall, |psi| small over the last second."""
    controller = result.diagnostics["twsbr_controller"]
    assert controller["fault"] == "none", controller
    assert not result.fell, result.diagnostics["twsbr_sim"]
    assert result.sample >= DURATION_S * 200 * 0.9
    assert result.psi_final_max < BALANCED_PSI, result.psi_final_max


class LongestGap:
    """The longest wall-time gap [s] between two messages of one topic, and the sample time
    [s] the run was at when it ended (where in the run the loop stalled)."""

    def __init__(self) -> None:
        self.gap = 0.0
        self.at = math.nan
        self._last: float | None = None

    def mark(self, now: float, t: float) -> None:
        """A message arrived at wall time ``now`` [s]; the run is at sample time ``t`` [s]."""
        if self._last is not None and now - self._last > self.gap:
            self.gap, self.at = now - self._last, t
        self._last = now

    def text(self) -> str:
        return f"{self.gap:.3f} s (ending at t = {self.at:.3f} s)"


class Probe(Node):
    """Forwards measurements through a fault; records ground truth, commands, diagnostics."""

    def __init__(self, context: Context, fault: Fault) -> None:
        super().__init__("fault_probe", context=context)
        self.fault = fault
        self.psi: list[tuple[float, float]] = []  # (t, psi)
        self.commands: list[tuple[float, ...]] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.levels: dict[str, int] = {}
        self._meas_pub = self.create_publisher(JointState, topics.MEASURED_POSITIONS, DATA_QOS)
        # The simulator holds the robot and republishes sample 0 until it has come round the
        # loop (through this probe) and back as control_effort, so no start-up help is needed.
        self.create_subscription(JointState, RAW_MEASUREMENTS, self._on_raw, DATA_QOS)
        self.create_subscription(JointState, topics.GROUND_TRUTH_STATE, self._on_truth, DATA_QOS)
        self.create_subscription(
            Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS, self._on_command, DATA_QOS
        )
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diag, DIAGNOSTICS_QOS)
        # Where a stall of the loop was: the measurements this probe forwards (the simulator and
        # this process), the observer's estimates, the controller's commands.
        self.create_subscription(JointState, topics.ESTIMATED_STATE, self._on_estimate,
                                 DATA_QOS, raw=True)
        self.gaps = {"raw measurements": LongestGap(), topics.ESTIMATED_STATE: LongestGap(),
                     topics.WHEEL_EFFORT_COMMANDS: LongestGap()}
        self._delayed: list[tuple[float, int, JointState]] = []
        self._delay_lock = threading.Condition()
        self._delay_seq = 0
        self._stop = False
        self._delayer = threading.Thread(target=self._run_delayer, daemon=True)
        self._delayer.start()

    def send(self, msg: JointState) -> None:
        self._meas_pub.publish(msg)

    def send_later(self, msg: JointState, delay: float) -> None:
        """Forward ``msg`` after ``delay`` wall seconds (from a helper thread)."""
        with self._delay_lock:
            self._delay_seq += 1
            heapq.heappush(self._delayed, (time.monotonic() + delay, self._delay_seq, msg))
            self._delay_lock.notify()

    def _run_delayer(self) -> None:
        with self._delay_lock:
            while not self._stop:
                if not self._delayed:
                    self._delay_lock.wait(0.1)
                    continue
                due = self._delayed[0][0] - time.monotonic()
                if due > 0:
                    self._delay_lock.wait(due)
                    continue
                _, _, msg = heapq.heappop(self._delayed)
                self._meas_pub.publish(msg)

    def stop(self) -> None:
        with self._delay_lock:
            self._stop = True
            self._delay_lock.notify()
        self._delayer.join(timeout=2.0)

    def _on_raw(self, msg: JointState) -> None:
        t = stamp_ns(msg.header.stamp) * 1e-9
        self.gaps["raw measurements"].mark(time.monotonic(), t)
        self.fault.measurement(msg, t, self.send, self)

    def _now_t(self) -> float:
        """The sample time [s] of the last ground truth (NaN before the first)."""
        return self.psi[-1][0] if self.psi else math.nan

    def _on_estimate(self, data: bytes) -> None:
        self.gaps[topics.ESTIMATED_STATE].mark(time.monotonic(), self._now_t())

    def _on_truth(self, msg: JointState) -> None:
        self.psi.append((stamp_ns(msg.header.stamp) * 1e-9, msg.position[1]))

    def _on_command(self, msg: Float64MultiArray) -> None:
        self.gaps[topics.WHEEL_EFFORT_COMMANDS].mark(time.monotonic(), self._now_t())
        self.commands.append(tuple(msg.data))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            name = status.name.rsplit("/", 1)[-1]
            self.diagnostics[name] = values_of(status)
            self.levels[name] = status.level[0] if isinstance(status.level, bytes) else status.level


class GcPauses:
    """The longest garbage collection [s] of this (the test's) process while in use: the
    probe forwards every measurement, so a collection of the test process's large heap
    stalls the loop. Entering also freezes what exists (``gc.freeze``), so the collections
    during the run traverse only the run's own objects."""

    def __init__(self) -> None:
        self.longest = 0.0
        self._start = 0.0

    def _on_gc(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._start = time.perf_counter()
        else:
            self.longest = max(self.longest, time.perf_counter() - self._start)

    def __enter__(self) -> GcPauses:
        gc.collect()
        gc.freeze()
        gc.callbacks.append(self._on_gc)
        return self

    def __exit__(self, *exc: object) -> None:
        gc.callbacks.remove(self._on_gc)
        gc.unfreeze()


def fault_scenario(directory: Path) -> Path:
    """Scenario 1 in operation rather than its violent start (psi(0) = 0.5 rad saturates the
    wheels for 0.1 s, and then any start-up latency makes it fall): upright, with a matching
    initial estimate, a 1 m move from t = 1 s and a 0.05 rad slope from t = 2 s; the paper's
    disturbances stay. Upright, the robot needs about a second to fall without torque, which
    covers a late first command on a loaded machine (DDS matching after the sim's start-up
    barrier)."""
    data = yaml.safe_load(
        (Path(twsbr_core.__file__).parent / "scenarios" / "paper_scenario_1.yaml").read_text()
    )
    data["name"] = "fault_injection"
    data["initial_state"] = [0.0] * 6
    data["observer"]["initial_estimate"] = [0.0] * 6
    data["reference"]["x"]["moves"] = [
        {"start": 1.0, "distance": 1.0, "max_speed": 0.5, "max_acceleration": 0.5}
    ]
    data["slope"]["changes"] = [{"time": 2.0, "value": 0.05, "duration": 0.5}]
    path = directory / "fault_injection.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def graph_processes(duration: float, scenario: Path) -> dict[str, list[str]]:
    """Node command lines: real time, sim measurement remapped, sim keeps spinning at the end."""
    args = argparse.Namespace(
        scenario=str(scenario), mode="realtime", duration=duration, rate=None,
        plant=None, law=None,
    )  # fmt: skip
    cmds = node_commands(args)
    cmds["sim"] += [
        "-p", "wait_for_monitor:=false", "-p", "exit_at_end:=false",
        "-r", f"{topics.MEASURED_POSITIONS}:={RAW_MEASUREMENTS}",
    ]  # fmt: skip
    return cmds


def kill_and_start_again(
    probe: Probe, procs: dict[str, subprocess.Popen[str]], name: str, at_s: float,
    env: dict[str, str], scenario: Path, log: Path,
) -> tuple[float, float]:
    """SIGKILL node ``name`` once the probe's ground truth reaches plant time ``at_s`` [s],
    then start it again at once with its command line (output to ``log``), in ``procs``
    (so the run stops and judges the new process). Returns the plant time [s] of the kill
    and the wall time (``time.time()``) [s] of the new process's start."""
    deadline = time.monotonic() + 30.0
    while probe.psi[-1][0] < at_s and time.monotonic() < deadline:
        time.sleep(0.01)
    killed_at = probe.psi[-1][0]
    procs[name].send_signal(signal.SIGKILL)
    procs[name].wait(timeout=10)
    command = graph_processes(DURATION_S + 30.0, scenario)[name]
    started_wall = time.time()
    procs[name] = subprocess.Popen(command, env=env, stdout=log.open("w"),
                                   stderr=subprocess.STDOUT, text=True)  # fmt: skip
    return killed_at, started_wall


def stop_processes(procs: dict[str, subprocess.Popen]) -> dict[str, int | None]:
    """SIGINT every live process; its exit status (None: it had not stopped 15 s later, and
    SIGUSR1 had its threads' stacks printed to its stderr, where it hung, before SIGTERM)."""
    return processes.stop_processes(procs, sigint_timeout=15.0)


def run_graph(
    env: dict[str, str],
    fault: Fault,
    *,
    duration: float = 5.0,
    log_dir: Path,
    during: Callable[[Probe, dict[str, subprocess.Popen[str]]], dict[str, Any]] | None = None,
    scenario: Path | None = None,
) -> RunResult:
    """Run the real-time graph for ``duration`` seconds of plant time under ``fault``, and
    1.5 s more for the last diagnostics (or until the robot falls).

    ``during(probe, procs)`` runs once the simulation has started (e.g. a flood) and returns
    extra results. ``scenario`` replaces :func:`fault_scenario` (``bench/fault_start.py``
    runs paper scenario 1's own start). Returns after every node has been stopped with
    SIGINT; a node that was not alive at the end, or did not exit with 0, shows in
    ``returncodes``.
    """
    context = Context()
    rclpy.init(context=context, domain_id=int(env["ROS_DOMAIN_ID"]))
    probe = Probe(context, fault)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    spinning = True

    def spin() -> None:
        while spinning and context.ok():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    procs: dict[str, subprocess.Popen[str]] = {}
    logs = {}
    extra: dict[str, Any] = {}
    alive_at_end: dict[str, bool] = {}
    with GcPauses() as pauses:
        try:
            scenario = scenario or fault_scenario(log_dir)
            for name, cmd in graph_processes(duration + 30.0, scenario).items():
                logs[name] = (log_dir / f"{name}.log").open("w+")
                procs[name] = subprocess.Popen(
                    cmd, env=env, stdout=logs[name], stderr=subprocess.STDOUT, text=True
                )
            deadline = time.monotonic() + duration + 60.0
            def running() -> bool:  # past sample 0: the simulator's start-up is over
                return bool(probe.psi) and probe.psi[-1][0] > 0.0

            while not running() and time.monotonic() < deadline:
                time.sleep(0.05)
            if during is not None and running():
                extra = during(probe, procs)
            # The simulator runs longer than ``duration``: the run is judged while the graph is
            # still working (at its end the controller would rightly latch a stale estimate).
            while time.monotonic() < deadline:
                if probe.psi and probe.psi[-1][0] >= duration:
                    break
                if probe.diagnostics.get("twsbr_sim", {}).get("finished") == "True":
                    break  # fell
                if any(p.poll() is not None for p in procs.values()):
                    break
                time.sleep(0.05)
            time.sleep(1.5)  # one more diagnostics period of every node
            alive_at_end = {name: p.poll() is None for name, p in procs.items()}
        finally:
            codes = stop_processes(procs)
            spinning = False
            spinner.join(timeout=5.0)
            probe.stop()
            executor.shutdown()
            probe.destroy_node()
            context.try_shutdown()
    # On stderr, which pytest shows with a failure: whether the test process stalled the loop,
    # and if not, after which hop messages stopped.
    gaps = ", ".join(f"{name} {gap.text()}" for name, gap in probe.gaps.items())
    print(f"fault harness: longest gaps at the probe: {gaps}; longest garbage collection of "
          f"the test process {pauses.longest:.3f} s", file=sys.stderr)
    stderr = {}
    for name, handle in logs.items():
        handle.seek(0)
        stderr[name] = handle.read()
        handle.close()
    returncodes = {n: (codes[n] if alive_at_end.get(n) else -999) for n in codes}
    sim = probe.diagnostics.get("twsbr_sim", {})
    finals = [abs(psi) for t, psi in probe.psi if duration - 1.0 <= t <= duration]
    # The controller's commands: two finite values within the sanity bound (the flood's
    # garbage never is; a plausible-looking one would be indistinguishable, so it sends none).
    controller_commands = [
        c
        for c in probe.commands
        if len(c) == 2 and all(math.isfinite(v) and abs(v) <= EFFORT_LIMIT for v in c)
    ]
    commanded = [abs(v) for c in controller_commands for v in c]
    return RunResult(
        fell=sim.get("fell") == "True",
        finished=sim.get("finished") == "True",
        sample=int(sim.get("sample", "0")),
        max_applied_torque=float(sim.get("max_applied_torque_Nm", "nan")),
        max_commanded_torque=max(commanded, default=0.0),
        last_command=controller_commands[-1] if controller_commands else None,
        psi_final_max=max(finals, default=math.nan),
        diagnostics=probe.diagnostics,
        levels=probe.levels,
        returncodes=returncodes,
        stderr=stderr,
        extra=extra,
        gaps={name: (gap.gap, gap.at) for name, gap in probe.gaps.items()},
    )


# ------------------------------------------------------------------------------------------
# The garbage flooder (a separate process, so that the test process is not the bottleneck).
def _garbage_values(rng: random.Random, n: int) -> list[float]:
    kind = rng.randrange(4)
    if kind == 0:  # wrong length
        return [rng.uniform(-1.0, 1.0) for _ in range(rng.choice([0, 1, n + 1, 7, 50]))]
    if kind == 1:  # NaN / Inf somewhere
        values = [rng.uniform(-1.0, 1.0) for _ in range(n)]
        values[rng.randrange(n)] = rng.choice([math.nan, math.inf, -math.inf])
        return values
    if kind == 2:  # absurd magnitude
        return [rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(5, 300) for _ in range(n)]
    return [rng.uniform(-0.1, 0.1) for _ in range(n)]  # plausible values: bad stamp or names


def _garbage_stamp(rng: random.Random, msg: Any, plausible: bool) -> None:
    if plausible:  # a plausible message gets a far-future or an old stamp or wrong names
        ns = rng.choice([0, 10**18, 2 * 10**9 + rng.randrange(10**9) * 10**6])
    else:
        ns = rng.randrange(2**31 - 1) * 10**9 + rng.randrange(10**9)  # any valid Time
    set_stamp(msg.header.stamp, ns)


def flood(duration: float, rate_hz: float, seed: int = 1) -> dict[str, float]:
    """Publish garbage on every input topic for ``duration`` s at ``rate_hz`` per topic."""
    rclpy.init()
    node = Node("garbage_flood")
    rng = random.Random(seed)
    names3 = list(topics.COORDINATES)
    pubs = {
        topics.MEASURED_POSITIONS: node.create_publisher(
            JointState, topics.MEASURED_POSITIONS, DATA_QOS
        ),
        topics.CONTROL_EFFORT: node.create_publisher(JointState, topics.CONTROL_EFFORT, DATA_QOS),
        topics.ESTIMATED_STATE: node.create_publisher(JointState, topics.ESTIMATED_STATE, DATA_QOS),
        topics.ESTIMATED_SLOPE: node.create_publisher(JointState, topics.ESTIMATED_SLOPE, DATA_QOS),
        topics.REFERENCE: node.create_publisher(JointTrajectory, topics.REFERENCE, DATA_QOS),
        topics.WHEEL_EFFORT_COMMANDS: node.create_publisher(
            Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS, DATA_QOS
        ),
    }
    time.sleep(1.0)  # discovery
    plausible_names = {
        topics.MEASURED_POSITIONS: (names3, ["y", "pitch", "yaw"]),
        topics.ESTIMATED_STATE: (names3, ["x"]),
        topics.ESTIMATED_SLOPE: (["alpha"], ["slope"]),
        topics.CONTROL_EFFORT: (["psi", "delta", "l", "r"], ["a", "b", "c", "d"]),
    }

    def joint_state(topic: str, n: int, field_name: str) -> JointState:
        values = _garbage_values(rng, n)
        plausible = len(values) == n and all(math.isfinite(v) and abs(v) < 1 for v in values)
        good, bad = plausible_names[topic]
        msg = JointState(name=bad if plausible and rng.random() < 0.3 else good)
        setattr(msg, field_name, values)
        if field_name == "position" and topic == topics.ESTIMATED_STATE:
            msg.velocity = _garbage_values(rng, 3)
        _garbage_stamp(rng, msg, plausible)
        return msg

    def trajectory() -> JointTrajectory:
        point = JointTrajectoryPoint(
            positions=_garbage_values(rng, 3),
            velocities=_garbage_values(rng, 3),
            accelerations=_garbage_values(rng, 3),
        )
        msg = JointTrajectory(joint_names=list(names3), points=[point] * rng.choice([0, 1, 2]))
        _garbage_stamp(rng, msg, True)
        return msg

    def wheel_command() -> Float64MultiArray:
        values = _garbage_values(rng, 2)
        if len(values) == 2 and all(math.isfinite(v) and abs(v) < 1 for v in values):
            values.append(0.0)  # never a well-formed, plausible command (indistinguishable)
        return Float64MultiArray(data=values)

    makers: dict[str, Callable[[], Any]] = {
        topics.MEASURED_POSITIONS: lambda: joint_state(topics.MEASURED_POSITIONS, 3, "position"),
        topics.CONTROL_EFFORT: lambda: joint_state(topics.CONTROL_EFFORT, 4, "effort"),
        topics.ESTIMATED_STATE: lambda: joint_state(topics.ESTIMATED_STATE, 3, "position"),
        topics.ESTIMATED_SLOPE: lambda: joint_state(topics.ESTIMATED_SLOPE, 1, "position"),
        topics.REFERENCE: trajectory,
        topics.WHEEL_EFFORT_COMMANDS: wheel_command,
    }
    # A pool of garbage built up front: the loop only publishes (the rate is then limited by
    # rclpy's publish, not by building messages).
    pool = {topic: [make() for _ in range(500)] for topic, make in makers.items()}
    counts = dict.fromkeys(pubs, 0)
    period = 1.0 / rate_hz
    start = time.monotonic()
    next_due = start
    i = 0
    while (now := time.monotonic()) - start < duration:
        if now < next_due:
            time.sleep(min(next_due - now, 0.001))
            continue
        for topic, pub in pubs.items():
            pub.publish(pool[topic][i % 500])
            counts[topic] += 1
        i += 1
        next_due += period
        if now - next_due > 0.1:
            next_due = now  # behind: do not try to catch up in a burst
    elapsed = time.monotonic() - start
    node.destroy_node()
    rclpy.shutdown()
    return {topic: count / elapsed for topic, count in counts.items()}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="Publish garbage on every twsbr input topic.")
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--rate", type=float, default=10000.0, help="per topic [Hz]")
    cli = parser.parse_args()
    print(json.dumps(flood(cli.duration, cli.rate)))
    sys.exit(0)
