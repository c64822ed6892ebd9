"""How long a (re)started controller takes to command, and where the time goes.

Run from the repository root::

    flock /tmp/twsbr-rt.lock .venv/bin/python bench/controller_startup.py [--runs 10] [--json FILE]

1. **Phases**, each in a fresh interpreter (``--runs`` times): ``import`` of
   ``twsbr_controller.node`` (rclpy, numpy, the core; numba not, as in a
   controller process: :mod:`twsbr_core.compilation`), ``construct`` (``rclpy.init`` and the
   node on wall time: the law's design, with scipy.signal's pole placement unless cached) and
   ``first_sample`` (the first ``controller.compute``, plain Python). The row ``compiled`` is
   the same start with the kernels compiled (what a controller process did before, and does
   in lockstep): numba's import and its first dispatch, which loads numba's registries.
2. **In the graph**: this process plays observer and reference (``estimated_state``,
   ``estimated_slope`` and ``reference`` at 200 Hz, the robot upright) and starts
   ``controller_node`` (``twsbr-launch``'s real-time command line) ``--runs`` times; the time
   from ``Popen`` to its first ``wheel_effort_commands`` is what a restarted controller costs
   the robot (its wheels get no command meanwhile; the simulator zeroes them after 0.2 s).

Both are measured in one run with ``cold``, an empty design cache (each process designs the
law and imports scipy.signal: the start-up before ``twsbr_controller.design_cache``), and
``warm``, the cache a previous start wrote (a restart). Each in-graph series runs in its own
process (a process reads the Fast DDS profile once).

``--json FILE`` writes the figures (``bench/results/controller_startup.json``);
``--readme README.md`` rewrites the README's block from that file.

Every ROS process uses ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and ``ROS_DOMAIN_ID`` from
the environment (default 120). Real time on a shared machine: hold ``/tmp/twsbr-rt.lock``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

PHASES = r"""
import json, sys, time
t0 = time.monotonic()
if sys.argv[1] == "deferred":  # what a controller process does (twsbr_core.compilation)
    from twsbr_core import compilation
    compilation.defer()
import twsbr_controller.node as c
t1 = time.monotonic()
import rclpy
from rclpy.context import Context
ctx = Context()
rclpy.init(context=ctx)
node = c.ControllerNode(context=ctx)
t2 = time.monotonic()
from twsbr_core.reference import ReferenceSample
node.controller.compute((0.0,) * 6, 0.0, ReferenceSample(0.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3))
t3 = time.monotonic()
print(json.dumps({"import": t1 - t0, "construct": t2 - t1, "first_sample": t3 - t2}))
node.destroy_node()
ctx.try_shutdown()
"""


def phases(env: dict[str, str], kernels: str = "deferred") -> dict[str, float]:
    """Seconds of each phase of one start; ``kernels``: ``deferred`` or ``compiled``."""
    out = subprocess.run([sys.executable, "-c", PHASES, kernels], env=env, capture_output=True,
                         text=True, timeout=120, check=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def in_graph(env: dict[str, str], runs: int) -> list[float]:
    """Seconds from Popen to the first wheel command of a new controller process, per run."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from twsbr_bringup.launch import node_commands
    from twsbr_common import topics
    from twsbr_common.qos import use_fastdds_profiles
    from twsbr_common.runtime import DATA_QOS, set_stamp

    args = argparse.Namespace(scenario="paper_scenario_1", mode="realtime", duration=None,
                              rate=None, plant=None, law=None)
    command = node_commands(args)["controller"]
    use_fastdds_profiles(os.environ)  # as the observer and reference it plays (run_nodes)
    context = Context()
    rclpy.init(context=context, domain_id=int(env["ROS_DOMAIN_ID"]))
    node = Node("startup_bench", context=context)
    est = node.create_publisher(JointState, topics.ESTIMATED_STATE, DATA_QOS)
    slope = node.create_publisher(JointState, topics.ESTIMATED_SLOPE, DATA_QOS)
    ref = node.create_publisher(JointTrajectory, topics.REFERENCE, DATA_QOS)
    first: list[float] = []
    node.create_subscription(Float64MultiArray, topics.WHEEL_EFFORT_COMMANDS,
                             lambda m: first.append(time.monotonic()), DATA_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def loop() -> None:  # observer + reference at 200 Hz, stamps from the run's start
        k, start = 0, time.monotonic()
        state = JointState(name=list(topics.COORDINATES), position=[0.0, 0.02, 0.0],
                           velocity=[0.0] * 3)
        alpha = JointState(name=list(topics.SLOPE), position=[0.0], effort=[1.0])
        trajectory = JointTrajectory(joint_names=list(topics.COORDINATES), points=[
            JointTrajectoryPoint(positions=[0.0] * 3, velocities=[0.0] * 3,
                                 accelerations=[0.0] * 3)])
        while not stop.is_set():
            ns = round(k * 5e6)
            for msg in (state, alpha, trajectory):
                set_stamp(msg.header.stamp, ns)
            slope.publish(alpha)  # the observer's order: slope, then state
            ref.publish(trajectory)
            est.publish(state)
            executor.spin_once(timeout_sec=0.0)
            k += 1
            time.sleep(max(0.0, start + k * 0.005 - time.monotonic()))

    feeder = threading.Thread(target=loop, daemon=True)
    feeder.start()
    delays = []
    try:
        for _ in range(runs):
            first.clear()
            started = time.monotonic()
            proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)  # fmt: skip
            while not first and time.monotonic() < started + 60.0:
                time.sleep(0.005)
            delays.append(first[0] - started if first else float("inf"))
            proc.terminate()
            proc.wait(timeout=15)
            time.sleep(1.0)
    finally:
        stop.set()
        feeder.join(timeout=2.0)
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    return delays


#: The README block of :func:`markdown` (``--readme``; test/test_bench_startup.py checks it).
README_BEGIN = "<!-- startup-bench:begin -->"
README_END = "<!-- startup-bench:end -->"
#: Issue 15: a restarted controller commands within this many seconds of its process start.
TARGET_S = 1.0
#: The committed figures (``--json bench/results/controller_startup.json``).
RESULTS = Path(__file__).resolve().with_name("results") / "controller_startup.json"
LABELS = {
    "cold": "first start (no design cache), nodes' Fast DDS profile",
    "warm": "restart (design cache), nodes' Fast DDS profile",
}
#: The rows of the phase table.
PHASE_LABELS = {
    "cold": "first start (no design cache)",
    "warm": "restart (design cache)",
    "compiled": "restart, kernels compiled (as in lockstep)",
}


def _machine() -> str:
    return (f"{platform.platform()}; cpu count {os.cpu_count()}; "
            f"python {platform.python_version()}")


def measure(runs: int) -> dict[str, object]:
    """Every figure of the block: phases and in-graph delays [s], ``runs`` of each."""
    from twsbr_common.qos import FASTDDS_PROFILES_ENV

    base = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    base.setdefault("ROS_DOMAIN_ID", "120")
    for name in FASTDDS_PROFILES_ENV:  # the nodes' profile, as run_nodes sets it
        base.pop(name, None)
    fig: dict[str, object] = {"runs": runs, "machine": _machine(),
                              "load_before": round(os.getloadavg()[0], 2)}
    print(f"load average {fig['load_before']} (before); {runs} runs")
    phase_rows: dict[str, dict[str, dict[str, float]]] = {}
    first_command: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as warm_dir:
        envs = {
            "cold": dict(base, TWSBR_CACHE_DIR=os.path.join(os.devnull, "twsbr")),  # unusable
            "warm": dict(base, TWSBR_CACHE_DIR=warm_dir),
        }
        phases(envs["warm"], "compiled")  # writes the design cache and numba's
        series = [("cold", envs["cold"], "deferred"), ("warm", envs["warm"], "deferred"),
                  ("compiled", envs["warm"], "compiled")]
        for label, env, kernels in series:
            rows = [phases(env, kernels) for _ in range(runs)]
            phase_rows[label] = {}
            for key in ("import", "construct", "first_sample"):
                values = [r[key] for r in rows]
                phase_rows[label][key] = {"median": round(statistics.median(values), 3),
                                          "max": round(max(values), 3)}
                print(f"{label} {key:>13}: median {statistics.median(values):.3f} s, "
                      f"max {max(values):.3f} s")
        for key, env in envs.items():
            delays = in_graph_process(env, runs)
            first_command[key] = [round(d, 3) for d in delays]
            print(f"{key} first command after Popen: median {statistics.median(delays):.3f} s,"
                  f" max {max(delays):.3f} s ({', '.join(f'{d:.2f}' for d in delays)})")
    fig["phases"] = phase_rows
    fig["first_command_s"] = first_command
    fig["load_after"] = round(os.getloadavg()[0], 2)
    print(f"load average {fig['load_after']} (after)")
    return fig


def in_graph_process(env: dict[str, str], runs: int) -> list[float]:
    """:func:`in_graph` in a child process: its own participant reads the Fast DDS profile of
    ``env`` (a process reads it once, at its first participant), as the controller does."""
    out = subprocess.run([sys.executable, __file__, "--in-graph-child", str(runs)], env=env,
                         capture_output=True, text=True, timeout=120 + 30 * runs, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def markdown(fig: dict) -> str:
    """The README block of one run's figures (``--json`` output)."""
    lines = [
        README_BEGIN,
        f"One run of `bench/controller_startup.py` ({fig['machine']}; load average "
        f"{fig['load_before']} before, {fig['load_after']} after), "
        "`bench/results/controller_startup.json`. Phases in a fresh interpreter, median (max) "
        f"of {fig['runs']}:",
        "",
        "| start | import [s] | construction [s] | first sample [s] |",
        "|---|---|---|---|",
    ]
    for label, rows in fig["phases"].items():
        cells = " | ".join(f"{rows[k]['median']:.3f} ({rows[k]['max']:.3f})"
                           for k in ("import", "construct", "first_sample"))
        lines.append(f"| {PHASE_LABELS[label]} | {cells} |")
    lines += [
        "",
        "In the graph: seconds from `Popen` of `controller_node` to its first "
        "`wheel_effort_commands` (this process plays observer and reference at 200 Hz):",
        "",
        f"| start | runs | median [s] | max [s] | within {TARGET_S:g} s |",
        "|---|---|---|---|---|",
    ]
    for key, delays in fig["first_command_s"].items():
        within = sum(1 for d in delays if d <= TARGET_S)
        lines.append(f"| {LABELS[key]} | {len(delays)} | {statistics.median(delays):.2f} | "
                     f"{max(delays):.2f} | {within} of {len(delays)} |")
    lines.append(README_END)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--runs", type=int, default=10, help="runs of each (%(default)s)")
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the figures to FILE")
    parser.add_argument("--readme", type=Path, metavar="README",
                        help=f"rewrite README's startup-bench block from {RESULTS.name}, no run")
    parser.add_argument("--in-graph-child", type=int, metavar="RUNS", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.in_graph_child is not None:
        print(json.dumps(in_graph(dict(os.environ), args.in_graph_child)))
        return 0
    if args.readme is not None:
        from twsbr_offline.readme import write_section

        block = markdown(json.loads(RESULTS.read_text()))
        write_section(args.readme, block, README_BEGIN, README_END)
        return 0
    fig = measure(args.runs)
    if args.json is not None:
        args.json.write_text(json.dumps(fig, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
