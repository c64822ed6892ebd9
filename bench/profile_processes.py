"""Where a lockstep step of the four node processes, and of the composed graph, goes: ``perf``
samples of every thread of each process, by thread and by the library the sampled
instruction is in.

Run from the repository root (about half a minute; needs Linux ``perf``, Debian package
``linux-perf``; root or ``kernel.perf_event_paranoid`` <= 1 to sample other processes)::

    flock /tmp/twsbr-rt.lock .venv/bin/python bench/profile_processes.py [--json FILE]

The four nodes run as processes in lockstep (paper_scenario_1, 200 Hz, ``SIM_S`` simulated, no
recorder, as ``bench/graph.py``'s four-process rows), then composed in one ``twsbr-container``
process (``composed``), one run each. From ``START_S`` after the graph is connected, for
``WINDOW_S``, ``perf record -e cpu-clock -c PERIOD_NS`` samples every thread of the graph's
processes once per ``PERIOD_NS`` of its CPU time (a software event: this VM has no hardware
counters), so samples x period is CPU time. Each sample is put in a group by
its thread (:func:`thread_group`: the executor, i.e. the main thread, where rclpy runs every
callback; Fast DDS's own threads) and, for the executor, by the library of the sampled
instruction (:data:`LIBRARY_GROUPS`). The CPU time of every thread from ``/proc`` over the
same window is the check (``proc_us_per_step``): the samples add up to about 70 % of it here,
at any period tried (0.1, 0.25 and 1 ms), while ``perf stat``'s counted (not sampled)
``task-clock`` gives about 94 %; the table shows the samples as they are and the rest on a
row of its own. ``/proc`` also gives each process's context switches (voluntary and not, all
threads) over the window.

Steps in the window are the run's mean steps/s (the simulator's final line) times the window:
``perf`` itself costs the graph about a percent. Every ROS process runs with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a domain reserved as ``bench/graph.py`` does.
``bench/graph.py --readme README.md`` puts the committed
``bench/results/profile_processes.json`` in the README.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from graph import (  # noqa: E402  (bench/graph.py, not a package)
    CONTAINER,
    LOCKSTEP_RATE_HZ,
    NODES,
    SCENARIO,
    STEPS_RE,
    ros_env_for_bench,
)

#: Simulated seconds of a run: four processes, composed (several times faster).
SIM_S = {False: 60.0, True: 600.0}
#: Seconds after "graph connected" before the window opens (the first steps, warming up).
START_S = 2.0
#: Seconds of the window.
WINDOW_S = 6.0
#: CPU time between two samples of a thread [ns].
PERIOD_NS = 250_000
_TCK = os.sysconf('SC_CLK_TCK')

EXECUTOR = 'executor (main thread)'
FAST_DDS = 'Fast DDS threads (dds.*: shared-memory receive, events, UDP)'
OTHER_THREADS = 'other threads'
#: (group, pattern of the library's file name) for the executor's samples, first match.
LIBRARY_GROUPS = (
    ('compiled algorithms (numba JIT code and dispatch)',
     r'^perf-\d+\.map$|^\[JIT\]|^_dispatcher\.|^_nrt_python\.|^libllvmlite'),
    ('rclpy, rcl and the message type support in C/C++ (executor, conversions)',
     r'^_rclpy_pybind11\.|^librcl|^librcutils|^librosidl|^libtracetools'
     r'|__rosidl_(?:generator|typesupport)_(?:c|py)\.so$'),
    ('Fast DDS, CDR and rmw (write, take, (de)serialization)',
     r'^libfast(?:rtps|dds|cdr)|^librmw|__rosidl_typesupport_fastrtps_c'),
    ('Python interpreter (libpython, its C modules: array, math, numpy)',
     r'^libpython|\.cpython-\d+|^python3'),
    ('C/C++ runtime (malloc, locks, the dynamic linker)',
     r'^libc\.|^libc-|^libstdc\+\+|^ld-linux|^libm\.|^libgcc|^libpthread'),
    ('kernel (scheduling, futex wake-ups and waits, system calls)',
     r'^\[kernel|^\[vdso\]'),
)
OTHER_LIBRARY = 'other libraries'
SAMPLE_RE = re.compile(r'^\s*(\S.*?)\s+(\d+)/(\d+)\s+[0-9a-f]+\s+\((.*)\)\s*$')


def thread_group(name: str, tid: int, pid: int) -> str:
    """:data:`EXECUTOR` (the main thread), :data:`FAST_DDS` or :data:`OTHER_THREADS`."""
    if tid == pid:
        return EXECUTOR
    return FAST_DDS if name.startswith('dds.') else OTHER_THREADS


def library_group(dso: str) -> str:
    """The :data:`LIBRARY_GROUPS` group of a library path (``[kernel.kallsyms]``, ...)."""
    base = dso.rsplit('/', 1)[-1]
    return next((name for name, pattern in LIBRARY_GROUPS if re.search(pattern, base)),
                OTHER_LIBRARY)


def parse_samples(lines: Iterable[str]) -> dict[int, Counter[str]]:
    """pid -> samples per group (:data:`FAST_DDS`, :data:`OTHER_THREADS`, and the executor's
    by library) from ``perf script -F comm,pid,tid,ip,dso -G`` (one sample per line:
    ``comm pid/tid address (library)``)."""
    out: dict[int, Counter[str]] = {}
    for line in lines:
        m = SAMPLE_RE.match(line)
        if m is None:
            continue
        comm, pid, tid, dso = m.group(1), int(m.group(2)), int(m.group(3)), m.group(4)
        group = thread_group(comm, tid, pid)
        out.setdefault(pid, Counter())[library_group(dso) if group == EXECUTOR else group] += 1
    return out


def thread_cpu(pid: int) -> dict[int, tuple[str, float]]:
    """tid -> (thread name, user + system CPU seconds so far) of every thread of ``pid``."""
    out = {}
    for task in Path(f'/proc/{pid}/task').glob('*'):
        try:
            stat = (task / 'stat').read_text()
        except OSError:
            continue  # the thread ended
        name = stat[stat.index('(') + 1:stat.rindex(')')]
        fields = stat[stat.rindex(')') + 2:].split()
        out[int(task.name)] = (name, (int(fields[11]) + int(fields[12])) / _TCK)
    return out


def context_switches(pid: int) -> int:
    """Context switches (voluntary and involuntary) of every thread of ``pid`` so far."""
    total = 0
    for task in Path(f'/proc/{pid}/task').glob('*'):
        try:
            status = (task / 'status').read_text()
        except OSError:
            continue
        total += sum(int(n) for n in re.findall(r'^(?:non)?voluntary_ctxt_switches:\s+(\d+)$',
                                                status, re.MULTILINE))
    return total


def cpu_by_thread(before: dict[int, tuple[str, float]], after: dict[int, tuple[str, float]],
                  pid: int) -> dict[str, float]:
    """CPU seconds per :func:`thread_group` between two :func:`thread_cpu` snapshots."""
    out: Counter[str] = Counter()
    for tid, (name, cpu) in after.items():
        out[thread_group(name, tid, pid)] += cpu - before.get(tid, (name, 0.0))[1]
    return dict(out)


def _start_graph(env: dict[str, str], composed: bool) -> dict[str, subprocess.Popen[str]]:
    """The node processes by name, the one that logs the simulator's lines last (``sim``, or
    ``composed``: the container)."""
    py = sys.executable
    common = ['-p', f'scenario:={SCENARIO}', '-p', 'use_sim_time:=true']
    sim = ['mode:=lockstep', 'wait_for_monitor:=false', f'duration:={SIM_S[composed]}',
           f'rate:={LOCKSTEP_RATE_HZ}']
    observer = [f'rate:={LOCKSTEP_RATE_HZ}']
    if composed:
        cmd = [py, '-m', CONTAINER, 'sim', *(name for name, _ in NODES), '--ros-args', *common,
               *(a for v in sim for a in ('-p', f'twsbr_sim:{v}')),
               *(a for v in observer for a in ('-p', f'twsbr_observer:{v}'))]
        procs = {}
        last = 'composed'
    else:
        procs = {name: subprocess.Popen(
            [py, '-m', module, '--ros-args', *common,
             *(a for v in observer for a in ('-p', v) if name == 'observer')],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True,
            start_new_session=True) for name, module in NODES}
        cmd = [py, '-m', 'twsbr_sim.sim_node', '--ros-args', *common,
               *(a for v in sim for a in ('-p', v))]
        last = 'sim'
    procs[last] = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.PIPE, text=True, start_new_session=True)
    return procs


def profile(perf: str, work: Path, composed: bool = False) -> dict[str, object]:
    """One lockstep run of the four processes (or ``composed``) under ``perf`` (see the module
    docstring)."""
    env, _lock = ros_env_for_bench(work)
    procs = _start_graph(env, composed)
    sim = procs['composed' if composed else 'sim']
    connected, lines = threading.Event(), []

    def follow() -> None:
        assert sim.stderr is not None
        for line in sim.stderr:
            lines.append(line)
            if 'graph connected' in line:
                connected.set()

    reader = threading.Thread(target=follow, daemon=True)
    reader.start()
    data = work / 'perf.data'
    try:
        if not connected.wait(60.0):
            raise SystemExit('profile_processes: the graph did not connect:\n' + ''.join(lines))
        time.sleep(START_S)
        before = {name: thread_cpu(p.pid) for name, p in procs.items()}
        switches = {name: context_switches(p.pid) for name, p in procs.items()}
        t0 = time.monotonic()
        rec = subprocess.run(
            [perf, 'record', '-q', '-e', 'cpu-clock', '-c', str(PERIOD_NS), '-o', str(data),
             '-p', ','.join(str(p.pid) for p in procs.values()), '--', 'sleep', str(WINDOW_S)],
            capture_output=True, text=True, check=False)
        window = time.monotonic() - t0
        after = {name: thread_cpu(p.pid) for name, p in procs.items()}
        switches = {name: context_switches(procs[name].pid) - n for name, n in switches.items()}
        if rec.returncode != 0:
            raise SystemExit(f'profile_processes: perf record failed: {rec.stderr.strip()}')
        sim.wait(timeout=SIM_S[composed] * 10)
        reader.join(timeout=5.0)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(2)
        for p in procs.values():
            try:
                p.wait(timeout=15.0)
            except subprocess.TimeoutExpired:
                p.kill()
    m = STEPS_RE.search(''.join(lines))
    if m is None:
        raise SystemExit('profile_processes: no final simulator line:\n' + ''.join(lines)[-3000:])
    steps_s = int(m.group(1)) / float(m.group(2))
    script = subprocess.run([perf, 'script', '-i', str(data), '-F', 'comm,pid,tid,ip,dso', '-G'],
                            capture_output=True, text=True, check=True)
    samples = parse_samples(script.stdout.splitlines())
    steps = steps_s * window
    us_per_sample = PERIOD_NS / 1e3 / steps  # [us per step] of one sample
    order = (*(g for g, _ in LIBRARY_GROUPS), OTHER_LIBRARY, FAST_DDS, OTHER_THREADS)
    nodes = {}
    for name, p in procs.items():
        counts = samples.get(p.pid, Counter())
        threads = cpu_by_thread(before[name], after[name], p.pid)
        nodes[name] = {
            'us_per_step': {g: round(us_per_sample * counts[g], 1) for g in order},
            'samples': sum(counts.values()),
            'proc_us_per_step': round(1e6 * sum(threads.values()) / steps, 1),
            'context_switches_per_step': round(switches[name] / steps, 1),
        }
    return {'steps_per_s': round(steps_s, 1), 'window_s': round(window, 2),
            'period_us': PERIOD_NS / 1e3,
            'machine': f'{platform.platform()}; cpu count {os.cpu_count()}; python '
                       f'{platform.python_version()}',
            'load_average': ', '.join(f'{v:.2f}' for v in os.getloadavg()),
            'nodes': nodes}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('--json', type=Path, metavar='FILE', help='write the figures to FILE')
    args = parser.parse_args(argv)
    perf = shutil.which('perf')
    if perf is None:
        print('profile_processes: error: perf not found (Debian: apt-get install linux-perf)',
              file=sys.stderr)
        return 2
    results = {}
    for mode in ('processes', 'composed'):
        work = Path(tempfile.mkdtemp(prefix=f'twsbr-profile-{mode}-'))
        results[mode] = result = profile(perf, work, composed=mode == 'composed')
        print(f"{mode}, lockstep, {result['steps_per_s']:.0f} steps/s under perf, window "
              f"{result['window_s']:.1f} s; CPU per step [us]:", file=sys.stderr)
        for name, node in result['nodes'].items():
            total = sum(node['us_per_step'].values())
            print(f'{name}: {total:.0f} in {node["samples"]} samples (/proc: '
                  f'{node["proc_us_per_step"]:.0f}); {node["context_switches_per_step"]:.1f} '
                  'context switches per step', file=sys.stderr)
            for group, us in node['us_per_step'].items():
                print(f'    {group:<75} {us:>7.1f}', file=sys.stderr)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
