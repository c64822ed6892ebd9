"""How long a (re)started controller takes to command, and where the time goes.

Run from the repository root::

    flock /tmp/twsbr-rt.lock .venv/bin/python bench/controller_startup.py [--runs 5]

1. **Phases**, each in a fresh interpreter (``--runs`` times): ``import`` of
   ``twsbr_controller.controller_node`` (rclpy, numpy, the core with numba), ``construct``
   (``rclpy.init`` and the node: the law's design, with scipy.signal's pole placement) and
   ``first_sample`` (the first ``controller.compute``: the compiled kernels loaded from
   numba's cache).
2. **In the graph**: this process plays observer and reference (``estimated_state``,
   ``estimated_slope`` and ``reference`` at 200 Hz, the robot upright) and starts
   ``controller_node`` (``twsbr-launch``'s real-time command line) ``--runs`` times; the time
   from ``Popen`` to its first ``wheel_effort_commands`` is what a restarted controller costs
   the robot (its wheels get no command meanwhile; the simulator zeroes them after 0.2 s).

Both are measured twice in one run: ``cold`` with an empty design cache (each process designs
the law and imports scipy.signal: the start-up before ``twsbr_controller.design_cache``) and
``warm`` with the cache a previous start wrote (a restart).

Every ROS process uses ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and ``ROS_DOMAIN_ID`` from
the environment (default 120). Real time on a shared machine: hold ``/tmp/twsbr-rt.lock``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time

PHASES = r"""
import json, time
t0 = time.monotonic()
import twsbr_controller.controller_node as c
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


def phases(env: dict[str, str]) -> dict[str, float]:
    out = subprocess.run([sys.executable, "-c", PHASES], env=env, capture_output=True,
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="runs of each (%(default)s)")
    args = parser.parse_args(argv)
    base = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    base.setdefault("ROS_DOMAIN_ID", "120")
    print(f"load average {os.getloadavg()[0]:.2f} (before); {args.runs} runs")
    with tempfile.TemporaryDirectory() as warm_dir:
        for label in ("cold", "warm"):
            env = dict(base)
            if label == "cold":  # a cache that can be neither read nor written
                env["TWSBR_CACHE_DIR"] = os.path.join(os.devnull, "twsbr")
            else:
                env["TWSBR_CACHE_DIR"] = warm_dir
                phases(env)  # writes the cache
            rows = [phases(env) for _ in range(args.runs)]
            for key in ("import", "construct", "first_sample"):
                values = [r[key] for r in rows]
                print(f"{label} {key:>13}: median {statistics.median(values):.3f} s, "
                      f"max {max(values):.3f} s")
            delays = in_graph(env, args.runs)
            print(f"{label} first command after Popen: median {statistics.median(delays):.3f} s,"
                  f" max {max(delays):.3f} s ({', '.join(f'{d:.2f}' for d in delays)})")
    print(f"load average {os.getloadavg()[0]:.2f} (after)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
