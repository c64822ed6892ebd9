"""ROS graph benchmark: lockstep throughput and real-time latency of the four node processes.

Run from the repository root (about 6 minutes; ``--quick``: lockstep only, about 2)::

    .venv/bin/python bench/graph.py

1. Lockstep throughput: sim + observer + reference + controller as processes (no recorder,
   ``wait_for_monitor:=false``), paper_scenario_1 at 200 Hz for ``LOCKSTEP_S`` of simulated
   time, ``LOCKSTEP_REPEATS`` times; steps/s is parsed from the simulator's final log line
   (samples / wall time from the first published sample to the last command), and the CPU
   time of each process over that window is read from ``/proc``. Each round also runs
   ``twsbr-launch`` (the launcher's monitor records every topic), for comparison (the median
   run). Target:
   median >= ``TARGET_STEPS_S`` steps/s without the monitor. The composed graph runs also
   with ``TWSBR_INTRAPROCESS=off`` (every message through the middleware, as before
   :mod:`twsbr_common.intraprocess`), interleaved with the others.
2. Real-time latency: the graph in ``mode:=realtime`` (wall-clock timer in the simulator,
   zero-order hold) at 1 kHz for ``REALTIME_S``, observed by an in-process rclpy node of this
   script (the probe) that records ``time.perf_counter_ns()`` on receipt of every
   ``measured_positions`` and every ``control_effort`` message, keyed by header stamp.
   Latency of sample k = receipt(control_effort k) - receipt(measured_positions k): the
   measurement -> torque path through observer, reference and controller (three process
   hops). Missed deadlines: samples whose latency exceeds 1 ms or that never got a command
   (">1ms"), and simulator ticks that arrive more than one period later than due, i.e. more
   than 2 T after the previous tick ("late"); "behind" counts the ticks the simulator fell
   behind wall time over the run (timer overruns: rcl skips the missed periods, the plant
   time does not). Target: p99 < 1 ms. The simulator waits for the probe before its first
   tick (``wait_for_monitor:=true``: the probe holds subscriptions on the barrier's topics
   until its first measurement, and sends ``recorder_ready`` on its first command);
   measurements before the first command the probe sees (its link to the controller not
   matched yet) are left out and counted.
3. The same with ``TWSBR_EXECUTOR=single`` (``rclpy.executors.SingleThreadedExecutor`` in the
   four nodes instead of the EventsExecutor), at 1 kHz and 500 Hz; the Single / Events
   latency ratios are printed. The probe always uses the EventsExecutor.

If the robot falls (the real-time graph cannot keep up), the run ends there and the row says
so. Every ROS process runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a ROS domain ID
reserved for this run (a lock file in the directory the tests use, IDs 101-200) and a private
``ROS_LOG_DIR``. The machine (platform, Python, CPU count, load average before and after) is
printed with the table: the graph shares the CPUs with whatever else runs, so compare
numbers from one run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from twsbr_offline.readme import write_section

# The domain locks the tests take too (test/support is on the tests' path, not installed).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test' / 'support'))
from twsbr_testing.domains import lock_free_domain_id  # noqa: E402

SCENARIO = 'paper_scenario_1'
#: Scenario of the real-time runs (paper_scenario_1 started upright; see the file).
REALTIME_SCENARIO = Path(__file__).resolve().with_name('realtime_upright.yaml')
LOCKSTEP_S = 20.0
LOCKSTEP_RATE_HZ = 200.0
#: Lockstep targets [steps/s] (issue 13): composed, four processes; and the largest
#: slow-down the launcher's monitor may cause.
TARGET_COMPOSED_STEPS_S = 3000.0
TARGET_STEPS_S = 2000.0
TARGET_MONITOR_RATIO = 1.2
#: Lockstep runs without the monitor (the median is compared with the target).
LOCKSTEP_REPEATS = 5
REALTIME_S = 60.0
#: Real-time runs: (label, TWSBR_EXECUTOR, rate [Hz], simulated/wall seconds, composed).
REALTIME_RUNS = (
    ('composed', 'events', 1000.0, REALTIME_S, True),
    ('processes', 'events', 1000.0, 30.0, False),
    ('processes', 'events', 500.0, REALTIME_S, False),
)
#: ``--with-single``: the four processes with the SingleThreadedExecutor too.
SINGLE_RUNS = (
    ('single', 'single', 1000.0, 30.0, False),
    ('single', 'single', 500.0, 20.0, False),
)
DEADLINE_NS = 1_000_000
#: p99 latency targets [ns] (issue 13): composed at 1 kHz, four processes at 500 Hz.
TARGET_P99_NS = {(True, 1000.0): 1_000_000, (False, 500.0): 2_000_000}
#: The README block of :func:`markdown` (``--readme``; test/test_bench_graph.py checks it).
README_BEGIN = '<!-- graph-bench:begin -->'
README_END = '<!-- graph-bench:end -->'
NODES = (
    ('observer', 'twsbr_observer.observer_node'),
    ('reference', 'twsbr_reference.reference_node'),
    ('controller', 'twsbr_controller.controller_node'),
)
#: The composition entry point (``twsbr-container``).
CONTAINER = 'twsbr_bringup.container'
STEPS_RE = re.compile(r'(\d+) samples, t = [\d.]+ s, wall ([\d.]+) s \((\d+) steps/s\)')
#: Domain IDs of the bench (the tests take 1..100 from the same lock directory).
DOMAIN_RANGE = range(101, 201)


def reserve_domain_id() -> tuple[int, int]:
    """(domain id, fd of its held lock): a ROS domain no other lock holder uses."""
    return lock_free_domain_id(DOMAIN_RANGE, os.getpid())


def ros_env_for_bench(log_root: Path) -> tuple[dict[str, str], int | None]:
    """(environment, fd of a held domain lock or None) for a bench's ROS processes:
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_DOMAIN_ID`` from the environment (else
    one reserved by :func:`reserve_domain_id`, held until the fd is closed) and
    ``ROS_LOG_DIR`` under ``log_root``. This process's own environment gets the same values."""
    from twsbr_common.executors import default_ros_env

    lock_fd = None
    domain = os.environ.get('ROS_DOMAIN_ID')
    if not domain:
        reserved, lock_fd = reserve_domain_id()
        domain = str(reserved)
    (log_root / 'ros_log').mkdir(parents=True, exist_ok=True)
    env = default_ros_env()
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=domain,
               ROS_LOG_DIR=str(log_root / 'ros_log'), PYTHONUNBUFFERED='1')
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=domain)
    return env, lock_fd


def _param(name: str, value: object) -> list[str]:
    if isinstance(value, bool):
        value = 'true' if value else 'false'
    return ['-p', f'{name}:={value}']


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for sig, timeout in ((signal.SIGINT, 5.0), (signal.SIGKILL, 5.0)):
        alive = [p for p in procs if p.poll() is None]
        for p in alive:
            p.send_signal(sig)
        for p in alive:
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout)


def _sim_result(stderr: str) -> tuple[int, float, float]:
    """(samples, wall [s], steps/s) from the simulator's final log line."""
    m = STEPS_RE.search(stderr)
    if m is None:
        raise RuntimeError('no final simulator line in:\n' + stderr[-3000:])
    samples, wall = int(m.group(1)), float(m.group(2))
    return samples, wall, samples / wall


_TCK = os.sysconf('SC_CLK_TCK')


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (all its threads) so far."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / _TCK


@dataclass
class GraphRun:
    """Simulator log and CPU seconds per process between start of stepping and the end."""

    stderr: str
    cpu_s: dict[str, float]


def _targeted(node: str, params: list[str]) -> list[str]:
    """``-p name:=value`` rules as rcl's node-targeted ``-p node:name:=value``."""
    return [arg if arg == '-p' else f'{node}:{arg}' for arg in params]


def run_graph(env: dict[str, str], sim_params: list[str], common: list[str],
              timeout: float, rate_hz: float, composed: bool = False) -> GraphRun:
    """Start the three downstream nodes and the simulator; wait for the simulator to exit.

    ``composed``: the four in one ``twsbr-container`` process instead (its CPU time is
    reported as ``container``). The observer gets the rate too: its dropout monitor is sized
    from it."""
    py = sys.executable
    own = {name: _param('rate', rate_hz) if name == 'observer' else [] for name, _ in NODES}
    procs: dict[str, subprocess.Popen[str]] = {}
    if composed:
        cmd = [py, '-m', CONTAINER, 'sim', *(name for name, _ in NODES), '--ros-args', *common,
               *_targeted('twsbr_sim', sim_params),
               *_targeted('twsbr_observer', own['observer'])]
    else:
        procs = {
            name: subprocess.Popen([py, '-m', module, '--ros-args', *common, *own[name]],
                                   env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL, start_new_session=True)
            for name, module in NODES
        }
        cmd = [py, '-m', 'twsbr_sim.sim_node', '--ros-args', *common, *sim_params]
    lines: list[str] = []
    start: dict[str, float] = {}
    end: dict[str, float] = {}
    try:
        sim = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True, start_new_session=True)
        procs['container' if composed else 'sim'] = sim
        timer = threading.Timer(timeout, sim.kill)
        timer.start()
        assert sim.stderr is not None
        for line in sim.stderr:
            lines.append(line)
            if 'graph connected' in line:
                start = {n: _cpu_s(p.pid) for n, p in procs.items()}
            elif 'steps/s' in line:
                end = {n: _cpu_s(p.pid) for n, p in procs.items()}
        sim.wait()
        timer.cancel()
    finally:
        _stop(list(procs.values()))
    stderr = ''.join(lines)
    if sim.returncode != 0:
        raise RuntimeError(f'sim exited {sim.returncode}:\n{stderr[-3000:]}')
    cpu = {n: end[n] - start[n] for n in procs} if start and end else {}
    return GraphRun(stderr, cpu)


@dataclass
class Lockstep:
    samples: int
    wall_s: float
    steps_s: float
    cpu_us_per_step: dict[str, float]


def lockstep(env: dict[str, str], composed: bool = False, intraprocess: bool = True
             ) -> Lockstep:
    """Four processes (or the four composed in one), no recorder; ``intraprocess=False``:
    ``TWSBR_INTRAPROCESS=off``, every message of a composed graph through the middleware."""
    env = dict(env, TWSBR_INTRAPROCESS='on' if intraprocess else 'off')
    common = _param('scenario', SCENARIO) + _param('use_sim_time', True)
    sim = (_param('mode', 'lockstep') + _param('wait_for_monitor', False)
           + _param('duration', LOCKSTEP_S) + _param('rate', LOCKSTEP_RATE_HZ))
    run = run_graph(env, sim, common, timeout=120, rate_hz=LOCKSTEP_RATE_HZ, composed=composed)
    n, wall, rate = _sim_result(run.stderr)
    return Lockstep(n, wall, rate, {k: 1e6 * v / n for k, v in run.cpu_s.items()})


def lockstep_launcher(env: dict[str, str], out: Path, composed: bool = False
                      ) -> tuple[int, float, float, float | None]:
    """``twsbr-launch`` (with its monitor; ``--composed``: the nodes in its process):
    (samples, wall, sim steps/s, monitor steps/s)."""
    cmd = [sys.executable, '-m', 'twsbr_bringup.launch', *(['--composed'] if composed else []),
           '--scenario', SCENARIO,
           '--mode', 'lockstep', '--duration', str(LOCKSTEP_S), '--rate', str(LOCKSTEP_RATE_HZ),
           '--no-figures', '--timeout', '120', '--out', str(out)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=150)
    if proc.returncode != 0:
        raise RuntimeError(f'twsbr-launch exited {proc.returncode}:\n{proc.stderr[-3000:]}')
    metrics = json.loads((out / 'metrics.json').read_text())
    return (*_sim_result(proc.stderr), metrics.get('steps_per_second'))


# ----------------------------------------------------------------------------------------
# Real time.
@dataclass
class Latency:
    label: str
    rate_hz: float
    seconds: float
    samples: int = 0  # measurements the probe received
    commanded: int = 0  # of which a control_effort with the same stamp arrived
    p50_ns: float = math.nan
    p99_ns: float = math.nan
    max_ns: float = math.nan
    over_deadline: int = 0  # latency > DEADLINE_NS, or no command at all
    late_ticks: int = 0  # measurement more than one period later than due (gap > 2 T)
    behind: int = 0  # ticks the simulator fell behind wall time over the run
    gap_max_ns: float = math.nan
    fell_at: float | None = None
    composed: bool = False
    unmatched: int = 0  # measurements before the probe's first command (left out)
    cpu_us_per_sample: dict[str, float] = field(default_factory=dict)


def _percentile(sorted_values: list[int], q: float) -> float:
    """Nearest-rank percentile of an ascending list."""
    if not sorted_values:
        return math.nan
    i = min(len(sorted_values) - 1, max(0, math.ceil(q * len(sorted_values)) - 1))
    return float(sorted_values[i])


def realtime(env: dict[str, str], label: str, executor: str, rate_hz: float,
             seconds: float, composed: bool = False) -> Latency:
    """The graph in real-time mode (``composed``: in one container process), observed by an
    in-process probe node."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.task import Future
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Empty
    from trajectory_msgs.msg import JointTrajectory

    from twsbr_common import topics
    from twsbr_common.executors import make_executor
    from twsbr_common.runtime import DATA_QOS, LATCHED_QOS, spin_until

    meas: dict[int, int] = {}
    effort: dict[int, int] = {}
    clock = time.perf_counter_ns
    context = Context()
    rclpy.init(context=context, domain_id=int(env['ROS_DOMAIN_ID']))
    node = Node('twsbr_bench_probe', context=context)
    # Only for the simulator's start-up barrier (wait_for_monitor counts a recorder on these
    # topics, so no sample is published before the probe is matched); destroyed at the first
    # measurement, so they cost nothing while measuring.
    barrier = [
        node.create_subscription(msg_type, topic, lambda msg: None, DATA_QOS)
        for msg_type, topic in ((JointState, topics.GROUND_TRUTH_STATE),
                                (JointState, topics.ESTIMATED_STATE),
                                (JointState, topics.ESTIMATED_SLOPE),
                                (JointTrajectory, topics.REFERENCE))
    ]

    def on_meas(msg: JointState) -> None:
        now = clock()
        s = msg.header.stamp
        meas.setdefault(s.sec * 1_000_000_000 + s.nanosec, now)
        while barrier:
            node.destroy_subscription(barrier.pop())

    def on_effort(msg: JointState) -> None:
        now = clock()
        s = msg.header.stamp
        effort.setdefault(s.sec * 1_000_000_000 + s.nanosec, now)
        if not ready_sent:  # the recorder handshake (wait_for_monitor): the probe is matched
            ready_sent.append(True)
            ready_pub.publish(Empty())

    ready_sent: list[bool] = []
    ready_pub = node.create_publisher(Empty, topics.RECORDER_READY, LATCHED_QOS)
    node.create_subscription(JointState, topics.MEASURED_POSITIONS, on_meas, DATA_QOS)
    node.create_subscription(JointState, topics.CONTROL_EFFORT, on_effort, DATA_QOS)
    spin_exec = make_executor(context, 'events')  # the probe's own: always the EventsExecutor
    spin_exec.add_node(node)
    stopped = Future()
    spinner = threading.Thread(target=spin_until, args=(spin_exec, stopped, context),
                               daemon=True)
    spinner.start()
    node_env = dict(env, TWSBR_EXECUTOR=executor)
    common = _param('scenario', REALTIME_SCENARIO)
    sim = (_param('mode', 'realtime') + _param('rate', rate_hz)
           + _param('duration', seconds) + _param('wait_for_monitor', True))
    result = Latency(label, rate_hz, seconds, composed=composed)
    try:
        run = run_graph(node_env, sim, common, timeout=seconds + 60, rate_hz=rate_hz,
                        composed=composed)
        time.sleep(0.2)  # last messages in flight
    finally:
        stopped.set_result(None)
        spinner.join(5.0)
        node.destroy_node()
        context.try_shutdown()
    fell = re.search(r'robot fell at t = ([\d.]+) s', run.stderr)
    result.fell_at = float(fell.group(1)) if fell else None
    period_ns = round(1e9 / rate_hz)
    result.cpu_us_per_sample = {k: 1e6 * v / max(1, len(meas)) for k, v in run.cpu_s.items()}
    # Measurements before the first command the probe received: the probe's link to the
    # controller was not matched yet (the start-up barrier counts discovered subscriptions);
    # they are left out, and counted.
    first = min(effort) if effort else math.inf
    result.unmatched = sum(1 for k in meas if k < first)
    meas = {k: t for k, t in meas.items() if k >= first}
    result.samples = len(meas)
    lat = sorted(effort[k] - t for k, t in meas.items() if k in effort)
    result.commanded = len(lat)
    result.p50_ns = _percentile(lat, 0.50)
    result.p99_ns = _percentile(lat, 0.99)
    result.max_ns = float(lat[-1]) if lat else math.nan
    result.over_deadline = sum(1 for v in lat if v > DEADLINE_NS) + (result.samples - len(lat))
    arrivals = [meas[k] for k in sorted(meas)]
    gaps = [b - a for a, b in zip(arrivals, arrivals[1:])]
    if gaps:
        result.late_ticks = sum(1 for g in gaps if g > 2 * period_ns)
        result.gap_max_ns = float(max(gaps))
        ticks = sorted(meas)
        due = round((arrivals[-1] - arrivals[0]) / period_ns)
        result.behind = max(0, due - (ticks[-1] - ticks[0]) // period_ns)
    return result


# ----------------------------------------------------------------------------------------
def _machine() -> str:
    load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    return (f'{platform.platform()}; {platform.processor() or platform.machine()}; '
            f'cpu count {os.cpu_count()}; python {platform.python_version()}; '
            f'load average {load}')


def _us(ns: float) -> str:
    return '-' if math.isnan(ns) else f'{ns / 1000:.0f}'


def _cpu(per: dict[str, float]) -> str:
    if not per:
        return 'n/a'
    parts = ', '.join(f'{k} {v:.0f}' for k, v in per.items())
    return f'{parts}; total {sum(per.values()):.0f}'


def _missed(r: Latency) -> int:
    """Missed deadlines of a real-time run: samples over 1 ms or without a command, plus the
    ticks the simulator fell behind wall time."""
    return r.over_deadline + r.behind


def _latency_row(r: Latency) -> dict[str, object]:
    def us(ns: float) -> float | None:
        return None if math.isnan(ns) else round(ns / 1000, 1)

    return {
        'label': r.label, 'composed': r.composed, 'rate_hz': r.rate_hz, 'seconds': r.seconds,
        'samples': r.samples, 'commanded': r.commanded, 'p50_us': us(r.p50_ns),
        'p99_us': us(r.p99_ns), 'max_us': us(r.max_ns), 'over_deadline': r.over_deadline,
        'late_ticks': r.late_ticks, 'behind': r.behind, 'missed': _missed(r),
        'fell_at_s': r.fell_at, 'unmatched': r.unmatched,
        'cpu_us_per_sample': {k: round(v, 1) for k, v in r.cpu_us_per_sample.items()},
    }


def figures(composed: list[Lockstep], processes: list[Lockstep],
            launcher: dict[str, tuple[int, float, float, float | None]],
            latencies: list[Latency], middleware: list[Lockstep]) -> dict[str, object]:
    """The named figures of one bench run (``--json``; issue 13); ``middleware``: the
    composed runs with ``TWSBR_INTRAPROCESS=off``."""
    med_c = statistics.median(r.steps_s for r in composed)
    med_p = statistics.median(r.steps_s for r in processes)
    best_c = max(composed, key=lambda r: r.steps_s)
    best_p = max(processes, key=lambda r: r.steps_s)
    out: dict[str, object] = {
        'lockstep_composed_steps_per_s': round(med_c, 1),
        'lockstep_processes_steps_per_s': round(med_p, 1),
        'lockstep_composed_runs': [round(r.steps_s, 1) for r in composed],
        'lockstep_processes_runs': [round(r.steps_s, 1) for r in processes],
        'lockstep_composed_middleware_steps_per_s': round(
            statistics.median(r.steps_s for r in middleware), 1),
        'lockstep_composed_middleware_runs': [round(r.steps_s, 1) for r in middleware],
        'lockstep_launcher_processes_steps_per_s': round(launcher['processes'][2], 1),
        'lockstep_launcher_composed_steps_per_s': round(launcher['composed'][2], 1),
        'lockstep_monitor_ratio': round(med_p / launcher['processes'][2], 3),
        'lockstep_composed_monitor_ratio': round(med_c / launcher['composed'][2], 3),
        'lockstep_cpu_us_per_step': {
            'processes': {k: round(v, 1) for k, v in best_p.cpu_us_per_step.items()},
            'composed': {k: round(v, 1) for k, v in best_c.cpu_us_per_step.items()},
        },
        'realtime': [_latency_row(r) for r in latencies],
    }
    for r in latencies:
        key = f'realtime_{r.label}_{r.rate_hz:.0f}hz'
        if r.label not in ('composed', 'processes'):
            continue
        out[f'{key}_p99_us'] = _latency_row(r)['p99_us']
        out[f'{key}_missed'] = _missed(r)
        out[f'{key}_fell_at_s'] = r.fell_at
    return out


def _runs(rates: list[float]) -> str:
    return ', '.join(f'{r:.0f}' for r in sorted(rates))


def _met(ok: bool) -> str:
    return 'met' if ok else 'not met'


def markdown(fig: dict[str, object], hot: dict[str, object] | None = None,
             prof: dict[str, object] | None = None,
             prof_processes: dict[str, object] | None = None) -> str:
    """The README block (between :data:`README_BEGIN` and :data:`README_END`) of one run's
    figures, as written by ``--json``; with ``hot`` (``bench/hot_path.py --json``) the hot
    path before / after, with ``prof`` (``bench/profile_graph.py --json``) the composed
    profile, with ``prof_processes`` (``bench/profile_processes.py --json``) the perf profile
    of the four processes and of the composed graph."""
    if not fig:
        return _hot_and_profile([README_BEGIN], hot, prof, prof_processes)
    cpu = fig['lockstep_cpu_us_per_step']
    proc_cpu = cpu['processes']
    comp, proc = fig['lockstep_composed_steps_per_s'], fig['lockstep_processes_steps_per_s']
    launch_c = fig['lockstep_launcher_composed_steps_per_s']
    launch_p = fig['lockstep_launcher_processes_steps_per_s']
    lines = [
        README_BEGIN,
        f'One run of `python bench/graph.py` ({fig["machine_before"]}; load average after: '
        f'{fig["load_after"]}), `bench/results/graph.json`:',
        '',
        '| lockstep, paper_scenario_1, 200 Hz, 20 s | composed (1 process) | 4 processes |',
        '|---|---|---|',
        f'| no monitor, steps/s (median of {len(fig["lockstep_composed_runs"])}) | '
        f'{comp:.0f} | {proc:.0f} |',
        f'| the runs, steps/s | {_runs(fig["lockstep_composed_runs"])} | '
        f'{_runs(fig["lockstep_processes_runs"])} |',
        f'| target | >= {TARGET_COMPOSED_STEPS_S:.0f}: {_met(comp >= TARGET_COMPOSED_STEPS_S)} | '
        f'>= {TARGET_STEPS_S:.0f}: {_met(proc >= TARGET_STEPS_S)} |',
        f'| every message through the middleware (`TWSBR_INTRAPROCESS=off`), steps/s | '
        f'{fig["lockstep_composed_middleware_steps_per_s"]:.0f} | - |',
        f'| `twsbr-launch` (monitor), steps/s (median) | {launch_c:.0f} | {launch_p:.0f} |',
        f'| no monitor / monitor (target <= {TARGET_MONITOR_RATIO}) | '
        f'{fig["lockstep_composed_monitor_ratio"]:.2f}: '
        f'{_met(fig["lockstep_composed_monitor_ratio"] <= TARGET_MONITOR_RATIO)} | '
        f'{fig["lockstep_monitor_ratio"]:.2f}: '
        f'{_met(fig["lockstep_monitor_ratio"] <= TARGET_MONITOR_RATIO)} |',
        f'| CPU per step [us] | {sum(cpu["composed"].values()):.0f} | '
        + ', '.join(f'{k} {v:.0f}' for k, v in proc_cpu.items())
        + f' ({sum(proc_cpu.values()):.0f}) |',
        '',
        '| real time, `bench/realtime_upright.yaml` | Hz | s | samples | p50 [us] | p99 [us] '
        '| max [us] | missed | target |',
        '|---|---|---|---|---|---|---|---|---|',
    ]
    for row in fig['realtime']:
        target = TARGET_P99_NS.get((row['composed'], row['rate_hz']))
        if target is None:
            verdict = '-'
        else:
            ok = (row['p99_us'] is not None and row['p99_us'] * 1000 < target
                  and row['fell_at_s'] is None
                  and (not row['composed'] or row['missed'] == 0))
            verdict = f'p99 < {target / 1e6:g} ms' + (', 0 missed' if row['composed'] else '') \
                + f': {_met(ok)}'
        fell = f' (fell at {row["fell_at_s"]:.2f} s)' if row['fell_at_s'] is not None else ''

        def us(v: object) -> str:
            return '-' if v is None else f'{v:.0f}'

        lines.append(f'| {row["label"]} | {row["rate_hz"]:.0f} | {row["seconds"]:.0f} | '
                     f'{row["samples"]}{fell} | {us(row["p50_us"])} | {us(row["p99_us"])} | '
                     f'{us(row["max_us"])} | {row["missed"]} | {verdict} |')
    lines += ['', 'missed: samples whose measurement -> command latency exceeds 1 ms or that got '
              'no command, plus the ticks the simulator fell behind wall time.']
    return _hot_and_profile(lines, hot, prof, prof_processes)


def _hot_and_profile(lines: list[str], hot: dict[str, object] | None,
                     prof: dict[str, object] | None,
                     prof_processes: dict[str, object] | None = None) -> str:
    """:func:`markdown`'s hot-path and profile tables after ``lines``, and the end marker."""
    if hot is not None:
        before, after = hot['before'], hot['after']
        graph = ' --graph' if 'graph_runs' in after else ''
        lines += ['', f'Hot path, `bench/hot_path.py --before {hot["before_rev"]}{graph}` '
                  '(`bench/results/hot_path.json`; both trees alternately in one run, best of '
                  f'{hot.get("rounds", "their")} rounds, load average {hot.get("load_average")}):',
                  '',
                  '| per message [us] | before | after | before / after |', '|---|---|---|---|']
        for name in (n for n in after if n != 'graph_runs'):
            lines.append(f'| `{name}` | {before[name]:.2f} | {after[name]:.2f} | '
                         f'{before[name] / after[name]:.2f} |')
        if 'graph_runs' in after:
            b, a = max(before['graph_runs']), max(after['graph_runs'])
            lines.append(f'| composed lockstep, steps/s (best of {len(after["graph_runs"])}; '
                         f'last column after / before) | {b:.0f} | {a:.0f} | {a / b:.2f} |')
    if prof is not None:
        lines += ['', f'Profile of a composed lockstep step (`bench/profile_graph.py`, cProfile, '
                  f'`bench/results/profile.json`, load average {prof["load_average"]}): '
                  f'{prof["spin_us_per_step"]:.0f} us per step spinning under the profiler, '
                  'of which:', '',
                  '| group | us per step | share |', '|---|---|---|']
        for name, g in prof['groups'].items():
            lines.append(f'| {name} | {g["us_per_step"]:.0f} | {100 * g["share"]:.0f} % |')
    if prof_processes is not None:
        lines += ['', *processes_profile_lines(prof_processes)]
    lines.append(README_END)
    return '\n'.join(lines)


def processes_profile_lines(prof: dict[str, dict[str, object]]) -> list[str]:
    """The perf profile (``bench/profile_processes.py --json``: its ``processes`` and
    ``composed`` runs) as a table: CPU per step [us] of each process by group, the samples'
    sum, the process's ``/proc`` time and context switches; a column per process."""
    runs = [prof['processes'], prof['composed']]
    columns = [(run, name) for run in runs for name in run['nodes']]
    groups = list(dict.fromkeys(g for run, name in columns
                                for g in run['nodes'][name]['us_per_step']))

    def node(run: dict[str, object], name: str) -> dict[str, object]:
        return run['nodes'][name]  # type: ignore[index]

    def row(label: str, values: list[float]) -> str:
        return f'| {label} | ' + ' | '.join(f'{v:.0f}' for v in values) + ' |'

    sampled = [sum(node(r, n)['us_per_step'].values()) for r, n in columns]
    proc = [node(r, n)['proc_us_per_step'] for r, n in columns]
    p, c = runs
    cover = [100 * sum(sum(node(run, n)['us_per_step'].values()) for n in run['nodes'])
             / sum(node(run, n)['proc_us_per_step'] for n in run['nodes']) for run in runs]
    header = [n for _, n in columns]
    return [f'Profile of a lockstep step (`bench/profile_processes.py`, '
            f'`bench/results/profile_processes.json`: `perf record -e cpu-clock` of every '
            f'thread, one sample per {p["period_us"]:g} us of its CPU time, '
            f'{p["window_s"]:.0f} s of a four-process run at {p["steps_per_s"]:.0f} steps/s '
            f'and of a composed run at {c["steps_per_s"]:.0f} steps/s, load average '
            f'{c["load_average"]}), CPU per step [us]:', '',
            f'| | {" | ".join(header)} |', '|---|' + '---|' * len(columns),
            *(row(f'executor: {g}' if not g.startswith(('Fast DDS threads', 'other threads'))
                  else g, [node(r, n)['us_per_step'].get(g, 0.0) for r, n in columns])
              for g in groups),
            row('all samples', sampled),
            row('the process\'s CPU time (`/proc`)', proc),
            row('not sampled (`/proc` minus the samples)', [b - a for a, b in zip(sampled, proc)]),
            row('context switches per step, all threads (`/proc`)',
                [node(r, n)['context_switches_per_step'] for r, n in columns]),
            '', f'The samples cover {cover[0]:.0f} % (four processes) and {cover[1]:.0f} % '
            '(composed) of the CPU time `/proc` counts (see the bench\'s docstring).']


#: The committed figures the README block is made of (``--readme``).
RESULTS = Path(__file__).resolve().with_name('results')


def results_markdown(results: Path = RESULTS) -> str:
    """:func:`markdown` of the committed ``graph.json``, ``hot_path.json``, ``profile.json``,
    ``profile_processes.json``."""
    def load(name: str) -> dict[str, object] | None:
        path = results / name
        return json.loads(path.read_text()) if path.exists() else None

    fig = load('graph.json')
    extra = load('hot_path.json'), load('profile.json'), load('profile_processes.json')
    if fig is None:  # no run committed yet: say so rather than show numbers of another tree
        block = markdown({}, *extra)
        return block.replace(README_BEGIN, README_BEGIN + '\nNo run of `bench/graph.py` on this '
                             'tree committed yet (`bench/results/graph.json`).', 1)
    return markdown(fig, *extra)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='lockstep only')
    parser.add_argument('--repeats', type=int, default=LOCKSTEP_REPEATS,
                        help='lockstep runs without monitor, per mode (default: %(default)s)')
    parser.add_argument('--with-single', action='store_true',
                        help='also the four processes with the SingleThreadedExecutor')
    parser.add_argument('--json', type=Path, metavar='FILE', help='write the figures to FILE')
    parser.add_argument('--readme', type=Path, metavar='README',
                        help="rewrite README's graph-bench block from bench/results/*.json, "
                             'no run')
    args = parser.parse_args(argv)
    if args.readme is not None:
        write_section(args.readme, results_markdown(), README_BEGIN, README_END)
        return 0
    from twsbr_common.executors import default_ros_env

    domain, lock_fd = reserve_domain_id()
    log_dir = tempfile.mkdtemp(prefix='twsbr-bench-roslog-')
    env = default_ros_env()
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
               ROS_LOG_DIR=log_dir, PYTHONUNBUFFERED='1')
    env.pop('TWSBR_EXECUTOR', None)
    # The probe node of this process uses the same settings.
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
                      ROS_LOG_DIR=log_dir)
    machine_before = _machine()
    print(f'machine (before): {machine_before}')
    print(f'ROS_DOMAIN_ID={domain}, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, '
          f'ROS_LOG_DIR={log_dir}', flush=True)
    t0 = time.monotonic()
    latencies: list[Latency] = []
    runs: dict[str, list[Lockstep]] = {'composed': [], 'processes': [], 'middleware': []}
    try:
        launches: dict[str, list[tuple[int, float, float, float | None]]] = {
            'composed': [], 'processes': []}
        for _ in range(max(1, args.repeats)):  # interleaved: the modes see the same load
            for mode in runs:
                runs[mode].append(lockstep(env, composed=mode != 'processes',
                                           intraprocess=mode != 'middleware'))
            for mode, done in launches.items():
                with tempfile.TemporaryDirectory(prefix='twsbr-bench-') as tmp:
                    done.append(lockstep_launcher(env, Path(tmp), composed=mode == 'composed'))
        # the median run by steps/s (the machine's load varies from run to run)
        launcher = {mode: sorted(done, key=lambda r: r[2])[len(done) // 2]
                    for mode, done in launches.items()}
        if not args.quick:
            for label, executor, rate_hz, seconds, composed in (
                    REALTIME_RUNS + (SINGLE_RUNS if args.with_single else ())):
                latencies.append(realtime(env, label, executor, rate_hz, seconds, composed))
    finally:
        os.close(lock_fd)
    elapsed = time.monotonic() - t0
    fig = figures(runs['composed'], runs['processes'], launcher, latencies, runs['middleware'])
    fig['machine_before'] = machine_before
    fig['load_after'] = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    fig['bench_wall_s'] = round(elapsed)

    print()
    print(f'lockstep, {SCENARIO}, {LOCKSTEP_RATE_HZ:g} Hz, {LOCKSTEP_S:g} s simulated; '
          "steps/s from the simulator's final log line")
    print(f'  {"run":<38} {"steps/s":>8}  note')
    for mode, target in (('composed', TARGET_COMPOSED_STEPS_S), ('processes', TARGET_STEPS_S)):
        rates = sorted(r.steps_s for r in runs[mode])
        median = statistics.median(rates)
        n2, wall2, rate2, mon = launcher[mode]
        print(f'  {mode + ", no monitor":<38} {median:>8.0f}  median of {len(rates)} '
              f'({", ".join(f"{r:.0f}" for r in rates)}); target >= {target:.0f}: '
              f'{_met(median >= target).upper()}')
        print(f'  {mode + ", twsbr-launch (monitor)":<38} {rate2:>8.0f}  {n2} steps in '
              f'{wall2:.2f} s' + (f' (monitor: {mon:.0f})' if mon else '')
              + f'; no monitor / monitor = {median / rate2:.2f} (target <= '
              f'{TARGET_MONITOR_RATIO})')
        best = max(runs[mode], key=lambda r: r.steps_s)
        print(f'  {mode}: CPU per step [us], best no-monitor run: {_cpu(best.cpu_us_per_step)}')
    rates = sorted(r.steps_s for r in runs['middleware'])
    print(f'  {"composed, TWSBR_INTRAPROCESS=off":<38} {statistics.median(rates):>8.0f}  median '
          f'of {len(rates)} ({", ".join(f"{r:.0f}" for r in rates)}): every message through '
          'the middleware')
    if latencies:
        print()
        print(f'realtime, {REALTIME_SCENARIO.name}: measured_positions -> control_effort '
              'latency [us], probe receipt times')
        print(f'  {"graph":<10} {"Hz":>5} {"s":>3} {"samples":>7} {"p50":>6} {"p99":>6} '
              f'{"max":>7} {">1ms":>6} {"late":>5} {"behind":>6} {"gap max":>7}')
        for r in latencies:
            notes = []
            if r.samples > r.commanded:
                notes.append(f'{r.samples - r.commanded} without command')
            if r.unmatched:
                notes.append(f'first {r.unmatched} left out: probe not yet matched')
            if r.fell_at is not None:
                notes.append(f'robot fell at t = {r.fell_at:.2f} s')
            print(f'  {r.label:<10} {r.rate_hz:>5.0f} {r.seconds:>3.0f} {r.samples:>7} '
                  f'{_us(r.p50_ns):>6} {_us(r.p99_ns):>6} {_us(r.max_ns):>7} '
                  f'{r.over_deadline:>6} {r.late_ticks:>5} {r.behind:>6} '
                  f'{_us(r.gap_max_ns):>7}' + (f'  ({"; ".join(notes)})' if notes else ''))
        print('  >1ms: latency over 1 ms or no command; late: tick more than one period '
              'later than due (gap > 2 T); behind: ticks the simulator fell behind wall time')
    print()
    print(f'machine (after): {_machine()}')
    print(f'bench wall time: {elapsed:.0f} s')
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(fig, indent=2) + '\n')
        print(f'figures: {args.json}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
