"""Start the four real-time node processes one by one, in a given order, and watch the plant.

:func:`run_order` starts ``sim``, ``observer``, ``reference`` and ``controller`` (as
``twsbr-launch`` does, in real time) in the order given: each one once the previous one is
visible in the ROS graph, plus ``gap`` seconds. A probe node in the calling process records
what the plant did: its ground truth (``ground_truth/state``), the torques it integrated
(``ground_truth/effort``, stamped with the start of the step they were applied over) and the
controller's stamped commands (``control_effort``). The probe is the simulator's recorder
(``wait_for_monitor``): it subscribes every topic the start-up barrier counts and sends
``recorder_ready`` once it has the ground truth and the command of sample 0, so it misses
nothing from the first step on. Each run writes ``truth.csv`` and ``effort.csv`` to its log
directory. Used by ``test/graph/test_start_order.py``
(a representative set of orders) and ``bench/start_orders.py`` (all 24).
"""

from __future__ import annotations

import argparse
import itertools
import math
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty
from trajectory_msgs.msg import JointTrajectory

import twsbr_core
from twsbr_bringup.launch import node_commands
from twsbr_common import topics
from twsbr_common.runtime import DATA_QOS, LATCHED_QOS, stamp_ns
from twsbr_testing.fault_harness import stop_processes

#: The four nodes, by their twsbr-launch key, and their ROS node names.
NODE_NAMES = {
    "sim": "twsbr_sim",
    "observer": "twsbr_observer",
    "reference": "twsbr_reference",
    "controller": "twsbr_controller",
}
#: The README's order of a hand start.
README_ORDER = ("sim", "observer", "reference", "controller")


def representative_orders() -> list[tuple[str, ...]]:
    """The four rotations of the README's order and its reverse (the test suite's set)."""
    n = len(README_ORDER)
    return [README_ORDER[i:] + README_ORDER[:i] for i in range(n)] + [README_ORDER[::-1]]


def all_orders() -> list[tuple[str, ...]]:
    """All 24 (``bench/start_orders.py``)."""
    return list(itertools.permutations(README_ORDER))


#: Initial lean [rad] of the start-order scenario: on zero torque the robot falls from it in
#: about 0.6 s (|psi| > 1 rad), and every correct first command is clearly non-zero.
INITIAL_LEAN_RAD = 0.05
#: |psi| [rad] over the last second that counts as balancing (offline it stays below 0.032).
BALANCED_PSI = 0.25
#: |C_L|, |C_R| [N m] below which an applied torque counts as zero.
ZERO_TORQUE = 1e-9


def start_order_scenario(directory: Path, duration: float) -> Path:
    """paper_scenario_1 (gains, disturbances) from a 0.05 rad lean, observer initialised at
    the true state, no move, no slope: a run is about its start; ``duration`` [s]. Written
    to ``directory``."""
    data = yaml.safe_load(
        (Path(twsbr_core.__file__).parent / "scenarios" / "paper_scenario_1.yaml").read_text()
    )
    state = [0.0, INITIAL_LEAN_RAD, 0.0, 0.0, 0.0, 0.0]
    data["name"] = "start_order"
    data["duration"] = float(duration)
    data["initial_state"] = state
    data["observer"]["initial_estimate"] = state
    data["reference"]["x"]["moves"] = []
    data["slope"]["changes"] = []
    path = directory / "start_order.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@dataclass
class OrderResult:
    """What the plant did in one start order (times in plant seconds unless noted)."""

    order: tuple[str, ...]
    fell: bool
    samples: int  # ground-truth samples seen
    psi_max_last_s: float  # max |psi| [rad] over the last second of the run
    first_effort_stamp: float | None  # stamp of the first integrated step (0 = from the start)
    first_effort: tuple[float, float] | None  # (C_L, C_R) [N m] applied over [t_0, t_1]
    command_0: tuple[float, float] | None  # the controller's (C_L, C_R) for sample 0
    #: wall seconds from the controller's first command for sample 0 (as this probe saw it)
    #: to the plant's first integrated step; < 0: torque before the loop was closed
    step_after_loop_s: float
    zero_torque_s: float  # plant time from t = 0 before the first non-zero applied torque
    zero_steps_first_s: int  # steps of the first second integrated with zero torque
    held: bool  # every ground truth stamped 0 read the initial state (not integrated)
    sample0_published: int  # ground truths stamped 0 seen (the priming republications)
    waited_s: float  # wall seconds from the first sample 0 seen to the first integrated step
    #: longest wall gap [s] between two integrated steps (5 ms at 200 Hz; a loop stall shows)
    longest_step_gap_s: float
    returncodes: dict[str, int | None]
    logs: dict[str, str] = field(default_factory=dict)

    def balanced(self) -> bool:
        return (not self.fell and self.samples > 0
                and self.psi_max_last_s < BALANCED_PSI)

    def started_on_the_loop(self) -> bool:
        """Held until the loop was closed, then the first step [t_0, t_1] under the
        controller's command for sample 0, never on zero torque at the start."""
        return (self.held and self.first_effort_stamp == 0.0 and self.command_0 is not None
                and self.first_effort == self.command_0 and self.zero_torque_s == 0.0
                and self.step_after_loop_s > 0.0)

    def line(self) -> str:
        """One line for a table (``bench/start_orders.py``, ``pytest -s``)."""
        c0 = "-" if self.first_effort is None else f"{max(map(abs, self.first_effort)):.1f}"
        return (
            f"{' '.join(self.order):<36} {'fell' if self.fell else 'balanced':<8} "
            f"psi_last_s={self.psi_max_last_s:.3f} zero_torque_s={self.zero_torque_s:.3f} "
            f"zero_steps={self.zero_steps_first_s} first_step_Nm={c0} "
            f"=cmd0={self.first_effort == self.command_0 and self.command_0 is not None} "
            f"held={self.held} sample0_x{self.sample0_published} waited={self.waited_s:.2f}s "
            f"after_loop={self.step_after_loop_s * 1e3:.0f}ms "
            f"longest_step_gap={self.longest_step_gap_s * 1e3:.0f}ms"
        )


class _Probe(Node):
    def __init__(self, context: Context) -> None:
        super().__init__("start_order_probe", context=context)
        self.lock = threading.Lock()
        # The recorder the start-up barrier counts (wait_for_monitor) on these topics.
        for msg_type, topic in ((JointState, topics.MEASURED_POSITIONS),
                                (JointState, topics.ESTIMATED_STATE),
                                (JointState, topics.ESTIMATED_SLOPE),
                                (JointTrajectory, topics.REFERENCE)):
            self.create_subscription(msg_type, topic, lambda msg: None, DATA_QOS)
        self._ready_pub = self.create_publisher(Empty, topics.RECORDER_READY, LATCHED_QOS)
        self._ready = False
        self._truth0 = False  # ground truth of sample 0 seen
        self.truth: list[tuple[int, float, tuple[float, ...]]] = []  # (ns, wall, position)
        self.efforts: list[tuple[int, float, tuple[float, float]]] = []  # (ns, wall, (L, R))
        #: control_effort stamp -> (wall time of the first one, (C_L, C_R))
        self.commands: dict[int, tuple[float, tuple[float, float]]] = {}
        self.create_subscription(JointState, topics.GROUND_TRUTH_STATE, self._on_truth,
                                 DATA_QOS)
        self.create_subscription(JointState, topics.GROUND_TRUTH_EFFORT, self._on_effort,
                                 DATA_QOS)
        self.create_subscription(JointState, topics.CONTROL_EFFORT, self._on_command, DATA_QOS)

    def _on_truth(self, msg: JointState) -> None:
        ns = stamp_ns(msg.header.stamp)
        with self.lock:
            self.truth.append((ns, time.monotonic(), tuple(msg.position)))
        self._truth0 = self._truth0 or ns == 0
        self._maybe_ready()

    def _on_effort(self, msg: JointState) -> None:
        with self.lock:
            self.efforts.append((stamp_ns(msg.header.stamp), time.monotonic(),
                                 (msg.effort[0], msg.effort[1])))

    def _on_command(self, msg: JointState) -> None:
        with self.lock:
            self.commands.setdefault(stamp_ns(msg.header.stamp),
                                     (time.monotonic(), (msg.effort[2], msg.effort[3])))
        self._maybe_ready()

    def _maybe_ready(self) -> None:
        """recorder_ready once sample 0's ground truth and command are both in."""
        if not self._ready and self._truth0 and 0 in self.commands:
            self._ready = True
            self._ready_pub.publish(Empty())

    def visible(self, node_name: str) -> bool:
        return node_name in {n for n, _ in self.get_node_names_and_namespaces()}


def order_commands(scenario: Path, duration: float) -> dict[str, list[str]]:
    """The launcher's real-time command lines: the simulator waits for the probe (its
    recorder) and exits at the end (or a fall)."""
    args = argparse.Namespace(scenario=str(scenario), mode="realtime", duration=duration,
                              rate=None, plant=None, law=None)
    cmds = node_commands(args)
    cmds["sim"] += ["-p", "wait_for_monitor:=true", "-p", "exit_at_end:=true"]
    return cmds


def run_order(env: dict[str, str], order: tuple[str, ...], *, gap: float, duration: float,
              log_dir: Path, timeout: float = 90.0) -> OrderResult:
    """Start the nodes in ``order``, ``gap`` wall seconds after each one appears in the graph;
    judge the run once the plant has run ``duration`` [s] (or fell, or ``timeout``)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    scenario = start_order_scenario(log_dir, duration)
    commands = order_commands(scenario, duration)
    context = Context()
    rclpy.init(context=context, domain_id=int(env["ROS_DOMAIN_ID"]))
    probe = _Probe(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    spinning = threading.Event()
    spinning.set()

    def spin() -> None:
        while spinning.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    procs: dict[str, subprocess.Popen[bytes]] = {}
    handles = {}
    deadline = time.monotonic() + timeout
    try:
        for i, name in enumerate(order):
            if i:
                time.sleep(gap)
            handles[name] = (log_dir / f"{name}.log").open("w+b")
            procs[name] = subprocess.Popen(commands[name], env=env, stdout=handles[name],
                                           stderr=subprocess.STDOUT)
            while not probe.visible(NODE_NAMES[name]) and time.monotonic() < deadline:
                if procs[name].poll() is not None:
                    break
                time.sleep(0.05)
        while time.monotonic() < deadline and procs["sim"].poll() is None:
            time.sleep(0.05)
        time.sleep(0.3)  # the last messages in flight
    finally:
        codes = stop_processes(procs)
        spinning.clear()
        spinner.join(timeout=5.0)
        executor.shutdown()
        probe.destroy_node()
        context.try_shutdown()
    logs = {}
    for name, handle in handles.items():
        handle.seek(0)
        logs[name] = handle.read().decode(errors="replace")
        handle.close()
    _write_series(probe, log_dir)
    return _judge(tuple(order), probe, duration, codes, logs)


def _write_series(probe: _Probe, log_dir: Path) -> None:
    """truth.csv (t [s], wall [s], x, psi, delta) and effort.csv (t, wall, C_L, C_R [N m])."""
    with (log_dir / "truth.csv").open("w") as f:
        f.write("t,wall,x,psi,delta\n")
        for ns, wall, pos in sorted(probe.truth):
            f.write(f"{ns * 1e-9:.3f},{wall:.6f},{','.join(f'{v:.6g}' for v in pos)}\n")
    with (log_dir / "effort.csv").open("w") as f:
        f.write("t,wall,c_left,c_right\n")
        for ns, wall, (c_left, c_right) in sorted(probe.efforts):
            f.write(f"{ns * 1e-9:.3f},{wall:.6f},{c_left:.6g},{c_right:.6g}\n")


def _judge(order: tuple[str, ...], probe: _Probe, duration: float,
           codes: dict[str, int | None], logs: dict[str, str]) -> OrderResult:
    truth = sorted(probe.truth)
    efforts = sorted(probe.efforts)
    psi = [(ns * 1e-9, pos[1]) for ns, _, pos in truth]
    fell = any(not abs(p) <= 1.0 for _, p in psi) or "robot fell" in logs.get("sim", "")
    end = max((t for t, _ in psi), default=0.0)
    last = [abs(p) for t, p in psi if t >= end - 1.0]
    sample0 = [(wall, pos) for ns, wall, pos in truth if ns == 0]
    initial = (0.0, INITIAL_LEAN_RAD, 0.0)
    held = bool(sample0) and all(
        all(math.isclose(a, b, abs_tol=1e-12) for a, b in zip(pos, initial))
        for _, pos in sample0)
    nonzero = [ns * 1e-9 for ns, _, c in efforts if max(map(abs, c)) > ZERO_TORQUE]
    first_nonzero = min(nonzero, default=math.inf)
    zero_steps = sum(1 for ns, _, c in efforts
                     if ns * 1e-9 < 1.0 and max(map(abs, c)) <= ZERO_TORQUE)
    first_effort = efforts[0] if efforts else None
    waited = (first_effort[1] - sample0[0][0]) if first_effort and sample0 else math.nan
    command_0 = probe.commands.get(0)
    after_loop = (first_effort[1] - command_0[0]) if first_effort and command_0 else math.nan
    walls = [wall for _, wall, _ in efforts]
    longest_gap = max((b - a for a, b in zip(walls, walls[1:])), default=math.nan)
    return OrderResult(
        order=order,
        fell=fell,
        samples=len({ns for ns, _, _ in truth}),
        psi_max_last_s=max(last, default=math.nan),
        first_effort_stamp=None if first_effort is None else first_effort[0] * 1e-9,
        first_effort=None if first_effort is None else first_effort[2],
        command_0=None if command_0 is None else command_0[1],
        step_after_loop_s=after_loop,
        zero_torque_s=first_nonzero if math.isfinite(first_nonzero) else end,
        zero_steps_first_s=zero_steps,
        held=held,
        sample0_published=len(sample0),
        waited_s=waited,
        longest_step_gap_s=longest_gap,
        returncodes=codes,
        logs=logs,
    )
