"""One run of the two-host bed: the robot's graph in real time, the operator's tools remote.

:func:`run_bed` makes a :class:`~twsbr_testing.netbed.TwoHostBed` and runs, in the **robot**
namespace, the four nodes (``mode:=realtime``, 200 Hz) and the latency probe
(:mod:`twsbr_testing.netprobe`), plus, in Discovery Server mode, the server
(``twsbr-discovery-server``); in the **laptop** namespace ``twsbr-record``, ``twsbr-echo``,
the live view when the ``twsbr_foxglove`` package is installed (:data:`LIVE_VIEW_MODULE`),
and three :mod:`~twsbr_testing.remote_subscriber` processes that misbehave on cue. On the
system clock from the first sample:

1. ``settle_s`` of warm-up, then ``alone_s`` of the robot with nothing on the laptop
   (window ``alone``);
2. the laptop's processes start (``laptop_start_s``, not measured); the three remote
   subscribers subscribe to every sample topic;
3. ``pairs`` times a **healthy** window (the three read as fast as they can) and a
   **misbehaving** one, and a last healthy window (so each misbehaving window has a healthy
   one either side): one sleeps ``slow_delay_s`` in each callback (a slow reader), one
   stops spinning its executor (DDS still receives, nobody takes the messages), one is
   stopped with SIGSTOP (its DDS threads frozen too: no acknowledgement at all). The window
   ends :data:`AFTER_RESUME_S` after they are back to normal (SIGCONT), so a catch-up burst
   after the stall counts against it. Transitions are not measured;
4. the three unsubscribe; ``tools_s`` of the recorder, echo and live view alone (window
   ``tools``);
5. the veth down for ``link_down_s``, then up, and ``after_link_s`` more (window ``link``);

after which the sockets of every process are audited, the tools are stopped (the recorder
prints its per-topic summary), then the probe and the robot. Latency of a sample =
publication of ``control_effort`` - publication of ``measured_positions`` (same stamp; DDS
source timestamps, so the probe's own scheduling does not enter).

Load: the robot's processes run ``SCHED_RR`` (:attr:`Plan.robot_priority`), as a robot's
control loop would, on the first CPU; the laptop's ``SCHED_RR`` at a lower priority
(:attr:`Plan.laptop_priority`) on the last (:func:`cpu_prefixes`). Two hosts have a CPU each;
here they share a machine with other jobs, and neither the laptop's CPU time nor that other
load must pass for an effect of the network on the robot. The laptop needs its priority as
much as the robot: with the default scheduler its six processes share one session's slice of
the CPU with every other engineer's session (the kernel's autogroups; nice does not help),
and under a load of 10-15 they got a few per cent each, so the recorder fell tens of seconds
behind and its bag ended before the link loss (3 of 5 runs). What the robot's processes do
for remote readers (sends, repairs, discovery) still competes within the robot, which is what
the bed measures.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from twsbr_bringup.launch import node_commands
from twsbr_common.cdr import cdr_stamp_ns

from .fault_harness import fault_scenario
from .netbed import ROBOT_ADDRESS, Host, TwoHostBed, audit_sockets, netns_inode_of
from .stalls import cpu_ticks, steal_fraction

DISCOVERY_MODES = ('subnet', 'server')
DISCOVERY_SERVER_PORT = 11811
RATE_HZ = 200.0
#: Module of the live view, run on the laptop when installed (the twsbr_foxglove package).
LIVE_VIEW_MODULE = 'twsbr_foxglove.bridge'
#: Topic the laptop's twsbr-echo prints, one CSV line per message.
ECHO_TOPIC = 'estimated_slope'
START_TIMEOUT_S = 90.0
SUPPORT_DIR = Path(__file__).resolve().parents[1]
#: Roles of the misbehaving remote subscribers.
REMOTE_ROLES = ('slow', 'idle', 'stopped')
#: Edge of the link-down interval left out of "published while down" [ns].
DOWN_MARGIN_NS = 50_000_000
#: A misbehaving window goes on this long after the subscribers are back to normal [s].
AFTER_RESUME_S = 1.0


@dataclasses.dataclass
class Plan:
    """What one run does (seconds of wall time)."""

    discovery: str = 'subnet'
    settle_s: float = 3.0
    alone_s: float = 3.0
    laptop_start_s: float = 7.0
    #: Healthy / misbehaving window pairs: the claim is on the median of their p99 ratios,
    #: and with 7 one window hit by a burst of the machine's other load cannot move it.
    pairs: int = 7
    window_s: float = 2.5
    slow_delay_s: float = 0.02
    tools_s: float = 2.5
    link_down_s: float = 2.0
    after_link_s: float = 4.0
    #: QoS of the misbehaving subscribers: 'tools' (what twsbr-record / twsbr-echo choose
    #: with ``tool_args``) or 'reliable' / 'best_effort' (keep-last 1000).
    remote_qos: str = 'tools'
    #: Extra arguments of twsbr-record and twsbr-echo (e.g. ``--best-effort``).
    tool_args: tuple[str, ...] = ()
    #: SCHED_RR priority of the robot's processes (0: the default scheduler).
    robot_priority: int = 20
    #: SCHED_RR priority of the laptop's processes, below the robot's (0: the default
    #: scheduler).
    laptop_priority: int = 10

    @property
    def run_s(self) -> float:
        """Wall seconds from the first sample to the end of the last phase (about)."""
        pair = 2 * self.window_s + AFTER_RESUME_S + 2 * 0.25
        return (self.settle_s + self.alone_s + self.laptop_start_s + 1.0 + self.pairs * pair
                + self.window_s + 1.0 + self.tools_s + self.link_down_s + self.after_link_s)


@dataclasses.dataclass
class Window:
    label: str  # alone | healthy | misbehaving | tools | link
    start_ns: int  # system clock
    end_ns: int
    #: (stolen, total) clock ticks of the robot's CPU over the window (:func:`cpu_ticks`).
    robot_ticks: tuple[int, int] = (0, 0)


@dataclasses.dataclass
class TopicCount:
    """One row of the recorder's summary."""

    received: int
    written: int
    lost: int | None  # None: not known (several publishers)


@dataclasses.dataclass
class BedRun:
    """What a run measured (see :func:`run_bed`)."""

    plan: Plan
    windows: list[Window]
    #: (stamp, publication of the measurement, of the command or None) [ns, system clock]
    samples: list[tuple[int, int, int | None]]
    psi: list[tuple[int, float]]  # (stamp ns, psi [rad]) of the ground truth
    #: Last /diagnostics values of each node before the end of the measurement.
    diagnostics: dict[str, dict[str, str]]
    record: dict[str, TopicCount]
    record_log: str
    bag: Path
    echo_lines: int
    remote_counts: dict[str, dict[str, int]]
    sockets_seen: int
    socket_violations: list[str]
    outside_netns: list[str]
    interfaces: dict[str, dict[str, list[str]]]
    #: host -> interface -> IPv4 multicast groups joined on it (at the end of the run)
    multicast_groups: dict[str, dict[str, list[str]]]
    link_down_ns: tuple[int, int]
    returncodes: dict[str, int | None]
    logs: dict[str, str]
    load_before: tuple[float, float, float]
    load_after: tuple[float, float, float]
    robot_priority: int  # SCHED_RR priority the robot's processes got (0: none)
    laptop_priority: int  # SCHED_RR priority the laptop's processes got (0: none)
    #: (stolen, total) ticks of the robot's CPU from the first window's start to the last
    #: one's end (:func:`cpu_ticks`).
    robot_ticks: tuple[int, int] = (0, 0)

    # ------------------------------------------------------------------------------
    def period_ns(self) -> int:
        return round(1e9 / RATE_HZ)

    def _in(self, label: str) -> list[tuple[int, int, int | None]]:
        spans = [(w.start_ns, w.end_ns) for w in self.windows if w.label == label]
        return [s for s in self.samples if any(a <= s[1] < b for a, b in spans)]

    def latencies(self, label: str) -> list[int]:
        """Latencies [ns] of the samples measured in windows ``label`` (ascending)."""
        return sorted(e - m for _, m, e in self._in(label) if e is not None)

    def percentile(self, label: str, q: float) -> float:
        return percentile(self.latencies(label), q)

    def missed(self, label: str) -> int:
        """Deadline misses in windows ``label``: a command later than one period, or none."""
        return sum(1 for _, m, e in self._in(label) if e is None or e - m > self.period_ns())

    def late_ticks(self, label: str | None = None) -> int:
        """Measurements more than one period later than due (gap to the previous > 2 T)."""
        t = sorted(m for _, m, _ in (self.samples if label is None else self._in(label)))
        return sum(1 for a, b in zip(t, t[1:]) if b - a > 2 * self.period_ns())

    def misbehaving_ratios(self) -> list[float]:
        """Per misbehaving window: its p99 / the p99 of the healthy windows either side.

        Same-run, neighbouring windows: the other load of the machine, which drifts over a
        run, is about the same in the three, so the ratio is the effect of the misbehaviour.
        """
        ratios = []
        for i, w in enumerate(self.windows):
            if w.label != 'misbehaving':
                continue
            sides = [self.windows[j] for j in (i - 1, i + 1)
                     if 0 <= j < len(self.windows) and self.windows[j].label == 'healthy']
            ref = sorted(v for side in sides for v in self._window_latencies(side))
            own = sorted(self._window_latencies(w))
            if ref and own:
                ratios.append(percentile(own, 0.99) / percentile(ref, 0.99))
        return ratios

    def misbehaving_ratio(self) -> float:
        """:func:`trimmed_mean` of :meth:`misbehaving_ratios`."""
        return trimmed_mean(self.misbehaving_ratios())

    def _window_latencies(self, w: Window) -> list[int]:
        return [e - m for _, m, e in self.samples if e is not None and w.start_ns <= m < w.end_ns]

    def published_while_down(self, margin_ns: int = DOWN_MARGIN_NS) -> list[int]:
        """Stamps of the measurements published while the veth was down, more than
        ``margin_ns`` from either edge (what was in flight at an edge may get through)."""
        down, up = self.link_down_ns
        return [k for k, m, _ in self.samples if down + margin_ns <= m <= up - margin_ns]

    def published_between(self, first_stamp: int, last_stamp: int) -> int:
        """Measurements the robot published with stamps in [first, last]."""
        return sum(1 for k, _, _ in self.samples if first_stamp <= k <= last_stamp)

    def stamp_published_at(self, t_ns: int) -> int | None:
        """Stamp of the first measurement published at or after system time ``t_ns``."""
        return next((k for k, m, _ in self.samples if m >= t_ns), None)

    def max_abs_psi(self) -> float:
        return max((abs(p) for _, p in self.psi), default=math.nan)

    def steal(self, label: str | None = None) -> float:
        """Stolen share of the robot's CPU time in windows ``label`` (None: over the whole
        measured run, transitions included)."""
        if label is None:
            return steal_fraction([self.robot_ticks])
        return steal_fraction([w.robot_ticks for w in self.windows if w.label == label])

    def worst_window_steal(self) -> float:
        """The largest stolen share of the robot's CPU in any one window."""
        return max((steal_fraction([w.robot_ticks]) for w in self.windows), default=0.0)

    def fell(self) -> bool:
        return self.diagnostics.get('twsbr_sim', {}).get('fell') == 'True'

    def bag_stamps(self, topic: str) -> list[int]:
        """Header stamps [ns] of a stamped topic's messages in the bag, ascending."""
        from rosbags.rosbag2 import Reader

        with Reader(self.bag) as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            return sorted(cdr_stamp_ns(data) for _, _, data in reader.messages(connections=conns))

    def bag_counts(self) -> dict[str, int]:
        """Messages per topic in the recorder's bag (raises if it cannot be read)."""
        from rosbags.rosbag2 import Reader

        with Reader(self.bag) as reader:
            return {c.topic: c.msgcount for c in reader.connections}


#: Fraction of the pair ratios :func:`trimmed_mean` leaves out at each end.
TRIM = 0.15


def trimmed_mean(values: Sequence[float], trim: float = TRIM) -> float:
    """Mean of ``values`` without the ``floor(trim * n)`` smallest and largest (nan if none).

    For the window-pair p99 ratios: a burst of the machine's other load in one window moves
    one ratio a lot, which the trimming drops, while the mean of the rest uses every other
    pair (a median would throw more of them away and be about a third noisier).
    """
    ordered = sorted(values)
    k = int(trim * len(ordered))
    kept = ordered[k:len(ordered) - k]
    return sum(kept) / len(kept) if kept else math.nan


def percentile(sorted_values: list[int], q: float) -> float:
    """Nearest-rank percentile of an ascending list (nan when empty)."""
    if not sorted_values:
        return math.nan
    i = min(len(sorted_values) - 1, max(0, math.ceil(q * len(sorted_values)) - 1))
    return float(sorted_values[i])


# ----------------------------------------------------------------------------------------
#: A per-topic row of the summary: topic, type, received, lost, written (and notes).
SUMMARY_ROW = re.compile(r'^\s+(/\S+)\s+\S+\s+(\d+)\s+(\d+)\s+(\d+)\b')


def parse_record_summary(text: str) -> dict[str, TopicCount]:
    """The per-topic rows of ``twsbr-record``'s exit summary."""
    out: dict[str, TopicCount] = {}
    for line in text.splitlines():
        m = SUMMARY_ROW.match(line)
        if m:
            out[m.group(1)] = TopicCount(int(m.group(2)), int(m.group(4)), int(m.group(3)))
    return out


def ros_env(base: dict[str, str], discovery: str, log_dir: Path, *, super_client: bool
            ) -> dict[str, str]:
    """The environment of one bed process (the README's "Deploying on a robot").

    SUBNET discovery in both modes (the discovery range applies; ``LOCALHOST`` would keep
    every participant on loopback); in Discovery Server mode also ``ROS_DISCOVERY_SERVER``
    (the robot's veth address), and ``ROS_SUPER_CLIENT`` for processes that read the graph
    beyond their own topics: the simulator (its start-up barrier counts every node's
    endpoints) and the tools (topic types, publishers' QoS). A plain client only learns of
    the endpoints that match its own.
    """
    env = dict(base)
    for key in ('ROS_DISCOVERY_SERVER', 'ROS_SUPER_CLIENT', 'ROS_STATIC_PEERS'):
        env.pop(key, None)
    env.update(
        ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
        ROS_LOG_DIR=str(log_dir),
        PYTHONUNBUFFERED='1',
        PYTHONPATH=os.pathsep.join(filter(None, (str(SUPPORT_DIR), base.get('PYTHONPATH')))),
    )
    if discovery == 'server':
        env['ROS_DISCOVERY_SERVER'] = f'{ROBOT_ADDRESS}:{DISCOVERY_SERVER_PORT}'
        if super_client:
            env['ROS_SUPER_CLIENT'] = 'TRUE'
    return env


class _Lines:
    """Collects a process's output lines in a thread; ``wait_for(prefix)`` blocks on one."""

    def __init__(self, stream: IO[str]) -> None:
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()

    def wait_for(self, prefix: str, timeout: float) -> str | None:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for line in self.lines:
                    if line.startswith(prefix):
                        return line
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)

    def text(self) -> str:
        self._thread.join(timeout=5.0)
        return ''.join(self.lines)


def _stop(proc: subprocess.Popen[Any], timeout: float = 10.0) -> int | None:
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None


class _Processes:
    """The bed's processes by name, with their log files."""

    def __init__(self, bed: TwoHostBed, workdir: Path) -> None:
        self.bed = bed
        self.workdir = workdir
        self.procs: dict[str, subprocess.Popen[Any]] = {}
        self._logs: dict[str, IO[str]] = {}

    def start(self, name: str, host: Host, cmd: list[str], env: dict[str, str],
              **kwargs: Any) -> subprocess.Popen[Any]:
        if 'stdout' not in kwargs:
            kwargs['stdout'] = self._log(name)
            kwargs.setdefault('stderr', subprocess.STDOUT)
        else:
            kwargs.setdefault('stderr', self._log(name))
        self.procs[name] = self.bed.popen(host, cmd, env=env, text=True, **kwargs)
        return self.procs[name]

    def _log(self, name: str) -> IO[str]:
        self._logs[name] = (self.workdir / f'{name}.log').open('w+')
        return self._logs[name]

    def stop(self, order: tuple[str, ...]) -> dict[str, int | None]:
        """SIGINT each (those in ``order`` first, in that order); exit status per name."""
        names = dict.fromkeys([n for n in order if n in self.procs] + list(self.procs))
        return {n: _stop(self.procs[n]) for n in names}

    def logs(self) -> dict[str, str]:
        texts = {}
        for name, handle in self._logs.items():
            handle.seek(0)
            texts[name] = handle.read()
            handle.close()
        return texts


def can_use_priority(priority: int) -> bool:
    """Whether processes may be started with ``chrt -r priority`` here."""
    if priority <= 0 or shutil.which('chrt') is None:
        return False
    return subprocess.run(['chrt', '-r', str(priority), 'true'], capture_output=True,
                          timeout=10).returncode == 0


def cpu_prefixes() -> tuple[list[str], list[str]]:
    """``taskset`` prefixes (robot, laptop): the first and the last CPU of this process's
    set, as two hosts would each have their own (nothing with a single CPU)."""
    cpus = host_cpus()
    if cpus is None:
        return [], []
    return ['taskset', '-c', str(cpus[0])], ['taskset', '-c', str(cpus[1])]


def host_cpus() -> tuple[int, int] | None:
    """(robot, laptop) CPU: the first and the last of this process's set (None: one CPU)."""
    cpus = sorted(os.sched_getaffinity(0))
    return (cpus[0], cpus[-1]) if len(cpus) >= 2 else None


def run_bed(plan: Plan, base_env: dict[str, str], workdir: Path) -> BedRun:
    """Run the bed once (see the module doc); returns what it measured."""
    py = sys.executable
    workdir.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()
    robot_env = ros_env(base_env, plan.discovery, workdir / 'robot_log', super_client=False)
    sim_env = ros_env(base_env, plan.discovery, workdir / 'robot_log', super_client=True)
    laptop_env = ros_env(base_env, plan.discovery, workdir / 'laptop_log', super_client=True)
    robot_cpu, laptop_cpu = cpu_prefixes()
    robot_cpu_index = (host_cpus() or (0, 0))[0]

    priority = plan.robot_priority if can_use_priority(plan.robot_priority) else 0

    def rt(offset: int = 0) -> list[str]:
        return [*robot_cpu, *(['chrt', '-r', str(priority + offset)] if priority else [])]

    laptop_priority = plan.laptop_priority if can_use_priority(plan.laptop_priority) else 0
    laptop_cpu = [*laptop_cpu, *(['chrt', '-r', str(laptop_priority)] if laptop_priority else [])]

    with TwoHostBed(lifetime_s=plan.run_s + 240.0,
                    multicast=plan.discovery == 'subnet') as bed:
        ps = _Processes(bed, workdir)
        robot, laptop = bed.robot, bed.laptop
        if plan.discovery == 'server':
            ps.start('server', robot, [*rt(), py, '-m', 'twsbr_bringup.discovery_server',
                                       '--port', str(DISCOVERY_SERVER_PORT)], robot_env)
        args = argparse.Namespace(scenario=str(fault_scenario(workdir)), mode='realtime',
                                  duration=plan.run_s + 60.0, rate=RATE_HZ, plant=None, law=None)
        for name, cmd in node_commands(args).items():
            extra = ['-p', 'exit_at_end:=false'] if name == 'sim' else []
            ps.start(name, robot, [*rt(), *cmd, *extra], sim_env if name == 'sim' else robot_env)
        probe_out = workdir / 'probe.json'
        probe = ps.start('probe', robot, [*rt(-1), py, '-m', 'twsbr_testing.netprobe', '--out',
                                          str(probe_out)], robot_env, stdout=subprocess.PIPE)
        probe_lines = _Lines(probe.stdout)
        bag = workdir / 'bag'
        echo_csv = workdir / 'echo.csv'
        windows: list[Window] = []
        link_down = (0, 0)
        run_ticks = (0, 0)
        sockets_seen, violations, outside = 0, [], []
        interfaces = {}
        groups = {}
        remote: dict[str, subprocess.Popen[Any]] = {}

        def tell(command: str, *roles: str) -> None:
            for role in roles or REMOTE_ROLES:
                stdin = remote[role].stdin
                assert stdin is not None
                stdin.write(command + '\n')
                stdin.flush()

        now = time.time_ns

        def ticks_since(before: tuple[int, int]) -> tuple[int, int]:
            stolen, total = cpu_ticks(robot_cpu_index)
            return stolen - before[0], total - before[1]

        def window(label: str, seconds: float) -> None:
            start, ticks = now(), cpu_ticks(robot_cpu_index)
            time.sleep(seconds)
            windows.append(Window(label, start, now(), ticks_since(ticks)))

        try:
            first = probe_lines.wait_for('first-sample', START_TIMEOUT_S)
            if first is None:
                raise RuntimeError(f'the robot graph did not start within {START_TIMEOUT_S:g} s')
            time.sleep(max(0.0, plan.settle_s - (now() - int(first.split()[1])) * 1e-9))
            run_start = cpu_ticks(robot_cpu_index)
            window('alone', plan.alone_s)
            # The laptop.
            ps.start('record', laptop, [*laptop_cpu, py, '-m', 'twsbr_tools.record', '-o', str(bag),
                                        *plan.tool_args], laptop_env,
                     stdout=subprocess.DEVNULL)
            with echo_csv.open('w') as out:  # the child has its own copy of the descriptor
                ps.start('echo', laptop,
                         [*laptop_cpu, py, '-m', 'twsbr_tools.echo', ECHO_TOPIC, '--csv',
                          'header.stamp.sec,header.stamp.nanosec,position[0]', *plan.tool_args],
                         laptop_env, stdout=out)
            if importlib.util.find_spec(LIVE_VIEW_MODULE.split('.')[0]) is not None:
                ps.start('live_view', laptop, [*laptop_cpu, py, '-m', LIVE_VIEW_MODULE, '--host',
                                               '127.0.0.1', *plan.tool_args], laptop_env)
            for role in REMOTE_ROLES:
                remote[role] = ps.start(
                    f'sub_{role}', laptop,
                    [*laptop_cpu, py, '-m', 'twsbr_testing.remote_subscriber', '--reliability',
                     plan.remote_qos, *[a for a in plan.tool_args if a == '--best-effort']],
                    laptop_env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                )
            time.sleep(plan.laptop_start_s)
            tell('sub')
            time.sleep(1.0)  # matched (not measured)
            for _ in range(plan.pairs):
                window('healthy', plan.window_s)
                tell(f'sleep {plan.slow_delay_s}', 'slow')
                tell('spin off', 'idle')
                remote['stopped'].send_signal(signal.SIGSTOP)
                time.sleep(0.25)
                start, ticks = now(), cpu_ticks(robot_cpu_index)
                time.sleep(plan.window_s)
                remote['stopped'].send_signal(signal.SIGCONT)
                tell('sleep 0', 'slow')
                tell('spin on', 'idle')
                time.sleep(AFTER_RESUME_S)  # a catch-up burst after the stall counts too
                windows.append(Window('misbehaving', start, now(), ticks_since(ticks)))
                time.sleep(0.25)
            window('healthy', plan.window_s)  # every misbehaving window has one either side
            tell('unsub')
            time.sleep(1.0)  # unmatched (not measured)
            window('tools', plan.tools_s)
            start, ticks = now(), cpu_ticks(robot_cpu_index)
            # The interval the link was certainly down: from the down command's return to the
            # up command's start (the link comes up inside that command, and on a loaded
            # machine `ip` may return tens of milliseconds later).
            bed.set_link(False)
            down = now()
            time.sleep(plan.link_down_s)
            link_down = (down, now())
            bed.set_link(True)
            time.sleep(plan.after_link_s)
            windows.append(Window('link', start, now(), ticks_since(ticks)))
            run_ticks = ticks_since(run_start)
            # Every process of the bed, while all are still running.
            live = {n: p for n, p in ps.procs.items() if p.poll() is None}
            sockets_seen, violations = audit_sockets(p.pid for p in live.values())
            inodes = {bed.netns_inode(h) for h in bed.hosts}
            outside = [n for n, p in live.items() if netns_inode_of(p.pid) not in inodes]
            interfaces = {h.role: bed.interfaces(h) for h in bed.hosts}
            groups = {h.role: bed.multicast_groups(h) for h in bed.hosts}
        finally:
            for p in remote.values():
                with contextlib.suppress(OSError, ValueError):
                    p.send_signal(signal.SIGCONT)
            with contextlib.suppress(OSError, ValueError, KeyError):
                tell('quit')
            # The tools first (the recorder closes its bag and prints its summary), the
            # probe (it writes its file), then the robot, the server last.
            codes = ps.stop(('record', 'echo', 'live_view', 'sub_slow', 'sub_idle',
                             'sub_stopped', 'probe', 'sim', 'observer', 'reference',
                             'controller', 'server'))
            remote_counts = {}
            for role, p in remote.items():
                out = p.stdout.read() if p.stdout else ''
                with contextlib.suppress(json.JSONDecodeError, IndexError):
                    remote_counts[role] = json.loads(out.strip().splitlines()[-1])
            probe_lines.text()
            texts = ps.logs()
    data = json.loads(probe_out.read_text()) if probe_out.exists() else {}
    end = windows[-1].end_ns if windows else math.inf
    diagnostics = {node: values for t, node, values in data.get('diagnostics', []) if t <= end}
    return BedRun(
        plan=plan,
        windows=windows,
        samples=[tuple(s) for s in data.get('samples', [])],
        psi=[tuple(p) for p in data.get('psi', [])],
        diagnostics=diagnostics,
        record=parse_record_summary(texts.get('record', '')),
        record_log=texts.get('record', ''),
        bag=bag,
        echo_lines=sum(1 for _ in echo_csv.open()) if echo_csv.exists() else 0,
        remote_counts=remote_counts,
        sockets_seen=sockets_seen,
        socket_violations=violations,
        outside_netns=outside,
        interfaces=interfaces,
        multicast_groups=groups,
        link_down_ns=link_down,
        returncodes=codes,
        logs=texts,
        load_before=load_before,
        load_after=os.getloadavg(),
        robot_priority=priority,
        laptop_priority=laptop_priority,
        robot_ticks=run_ticks,
    )


#: Topics the robot publishes at the control rate (what the laptop records, bar /diagnostics).
RATE_TOPICS = ('/measured_positions', '/ground_truth/state', '/ground_truth/slope',
               '/estimated_state', '/estimated_slope', '/reference', '/wheel_effort_commands',
               '/control_effort', '/sliding_variables')
LABELS = ('alone', 'tools', 'healthy', 'misbehaving', 'link')


def summary(run: BedRun) -> dict[str, Any]:
    """The numbers of a run that the test checks and the README table shows (JSON-able)."""
    latency = {}
    for label in LABELS:
        values = run.latencies(label)
        latency[label] = {
            'samples': len(values),
            'p50_ms': round(percentile(values, 0.50) / 1e6, 3),
            'p99_ms': round(percentile(values, 0.99) / 1e6, 3),
            'max_ms': round(values[-1] / 1e6, 3) if values else math.nan,
            'missed': run.missed(label),
            'late_ticks': run.late_ticks(label),
        }
    record = {t: dataclasses.asdict(c) for t, c in run.record.items() if t in RATE_TOPICS}
    return {
        'discovery': run.plan.discovery,
        'tool_args': list(run.plan.tool_args),
        'remote_qos': run.plan.remote_qos,
        'latency': latency,
        'misbehaving_ratios': [round(r, 3) for r in run.misbehaving_ratios()],
        'misbehaving_ratio': round(run.misbehaving_ratio(), 3),
        'record': record,
        'published_while_down': len(run.published_while_down()),
        'max_abs_psi_rad': round(run.max_abs_psi(), 4),
        'fell': run.fell(),
        'fault': run.diagnostics.get('twsbr_controller', {}).get('fault'),
        'robot_priority': run.robot_priority,
        'laptop_priority': run.laptop_priority,
        'sockets': run.sockets_seen,
        'socket_violations': run.socket_violations,
        'load_before': [round(v, 1) for v in run.load_before],
        'load_after': [round(v, 1) for v in run.load_after],
        # Stolen share of the robot's CPU: per window kind, the worst window, the whole run.
        'steal': {label: round(run.steal(label), 4) for label in LABELS},
        'steal_worst_window': round(run.worst_window_steal(), 4),
        'steal_run': round(run.steal(), 4),
    }


def one_line(s: dict[str, Any]) -> str:
    """A one-line account of :func:`summary` for logs (``pytest -s``, the bench)."""
    lat = s['latency']
    lost = [c['lost'] for c in s['record'].values() if c['lost'] is not None]
    received = [c['received'] for c in s['record'].values()]
    return (
        f"{s['discovery']}: p99 [ms] alone {lat['alone']['p99_ms']}, tools "
        f"{lat['tools']['p99_ms']}, healthy {lat['healthy']['p99_ms']}, misbehaving "
        f"{lat['misbehaving']['p99_ms']} (ratio {s['misbehaving_ratio']}, "
        f"{s['misbehaving_ratios']}), link {lat['link']['p99_ms']}; missed "
        + ', '.join(f"{k} {v['missed']}/{v['samples']}" for k, v in lat.items())
        + f"; recorder received {min(received, default=0)}-{max(received, default=0)}, lost "
        f"{min(lost, default=0)}-{max(lost, default=0)} per topic "
        f"({s['published_while_down']} published while down); max|psi| "
        f"{s['max_abs_psi_rad']}; load {s['load_before']} -> {s['load_after']}; robot CPU "
        f"stolen {s['steal_run']:.1%} (worst window {s['steal_worst_window']:.1%})"
    )


# ----------------------------------------------------------------------------------------
# The README block (bench/network.py writes it, test/test_readme_network.py checks it).
README_BEGIN = '<!-- network:begin -->'
README_END = '<!-- network:end -->'
DATA_PREFIX = '<!-- network-data '


def qos_label(s: dict[str, Any]) -> str:
    """How the laptop's subscribers were set up in a run."""
    if '--best-effort' in s['tool_args']:
        return 'best effort (`--best-effort`)'
    return 'reliable (before: the tools\' default)'


def _cell(lat: dict[str, Any]) -> str:
    return f"{lat['p50_ms']:.2f} / {lat['p99_ms']:.2f} ({lat['missed']}/{lat['samples']})"


def readme_block(results: list[dict[str, Any]], conditions: str) -> str:
    """The generated README section: two tables from :func:`summary` results."""
    lines = [
        README_BEGIN,
        '',
        '_Generated by `python bench/network.py --readme README.md`; every number below is '
        'measured._',
        '',
        'Loop latency, measurement published -> command published [ms], p50 / p99 '
        '(deadline misses: command later than the 5 ms period, or none / samples):',
        '',
        '| laptop subscribers | discovery | robot alone | + recorder, echo | '
        '+ 3 readers reading | + 3 readers slow, not spinning, SIGSTOPped | '
        'p99 ratio misbehaving / reading | veth down 2 s and back |',
        '|---|---|---|---|---|---|---|---|',
    ]
    for s in results:
        lat = s['latency']
        lines.append(
            f"| {qos_label(s)} | {s['discovery']} | {_cell(lat['alone'])} | "
            f"{_cell(lat['tools'])} | {_cell(lat['healthy'])} | {_cell(lat['misbehaving'])} | "
            f"{s['misbehaving_ratio']:.2f} | {_cell(lat['link'])} |"
        )
    best = [r for s in results if '--best-effort' in s['tool_args']
            for r in s['misbehaving_ratios']]
    if best:
        lines += ['', f'Ratio column: the {TRIM:.0%}-trimmed mean of the per-pair ratios '
                  'p99(misbehaving window) / p99(the healthy windows either side); over the '
                  f'best-effort runs\' {len(best)} pairs together: '
                  f'**{trimmed_mean(best):.2f}**.']
    lines += [
        '',
        'What the laptop\'s `twsbr-record` got, over the 9 topics the robot publishes at '
        '200 Hz (min - max over the topics):',
        '',
        '| laptop subscribers | discovery | received | lost (its own count) | '
        f'published while the veth was down (> {DOWN_MARGIN_NS // 1_000_000} ms from the '
        'edges) | robot: max \\|psi\\| [rad], fault |',
        '|---|---|---|---|---|---|',
    ]
    for s in results:
        rec = s['record'].values()
        received = [c['received'] for c in rec]
        lost = [c['lost'] for c in rec if c['lost'] is not None]
        lines.append(
            f"| {qos_label(s)} | {s['discovery']} | {min(received)} - {max(received)} | "
            f"{min(lost)} - {max(lost)} | {s['published_while_down']} | "
            f"{s['max_abs_psi_rad']:.3f}, {s['fault']} |"
        )
    lines += ['', conditions, '', DATA_PREFIX + json.dumps(results) + ' -->', '', README_END]
    return '\n'.join(lines)


def readme_results(text: str) -> tuple[str, list[dict[str, Any]], str]:
    """(block, results, conditions line) of the README's generated section."""
    block = text[text.index(README_BEGIN):text.index(README_END) + len(README_END)]
    data_line = next(ln for ln in block.splitlines() if ln.startswith(DATA_PREFIX))
    results = json.loads(data_line[len(DATA_PREFIX):-len(' -->')])
    lines = block.splitlines()
    conditions = lines[lines.index(data_line) - 2]
    return block, results, conditions
