"""bench/profile_processes.py: perf's samples and /proc's thread times into the groups the
README's four-process profile shows."""

from __future__ import annotations

import os
import threading
import time

from twsbr_testing.paths import bench_module

PID = 4242


def test_samples_go_to_their_thread_and_the_executors_to_their_library() -> None:
    prof = bench_module('profile_processes.py')
    groups = dict((name.split(' ')[0], name) for name, _ in prof.LIBRARY_GROUPS)
    lines = [  # `perf script -F comm,pid,tid,ip,dso -G`
        '          python  4242/4242       7f8576 (/x/lib/libpython3.11.so.1.0)',
        '          python  4242/4242   ffffffff81477f04 ([kernel.kallsyms])',
        '          python  4242/4242       7f8577 (/x/lib/libpython3.11.so.1.0)',
        '          python  4242/4242       7f8578 (/x/rclpy/_rclpy_pybind11.cpython-311-x86_64'
        '-linux-gnu.so)',
        '          python  4242/4242       7f8579 (/x/lib/libsensor_msgs__rosidl_generator_py.so)',
        '          python  4242/4242       7f857a (/x/lib/libfastrtps.so.2.14)',
        '          python  4242/4242       7f857b (/x/lib/libsensor_msgs__rosidl_typesupport_'
        'fastrtps_c.so)',
        '          python  4242/4242       7f857c (/tmp/perf-4242.map)',
        '          python  4242/4242       7f857d (/usr/lib/x86_64-linux-gnu/libc.so.6)',
        '          python  4242/4242       7f857e (/x/numpy/core/_multiarray_umath.cpython-311'
        '-x86_64-linux-gnu.so)',
        '          python  4242/4242       7f857f (/x/lib/libunknown.so)',
        '   dds.shm.48911  4242/4250       7f8580 (/x/lib/libfastrtps.so.2.14)',
        '        dds.ev.0  4242/4251   ffffffff81477f04 ([kernel.kallsyms])',
        '          python  4242/4252       7f8581 (/x/lib/libstdc++.so.6.0.30)',
        '          python  4343/4343       7f8582 (/x/lib/libpython3.11.so.1.0)',
        'not a sample line',
    ]
    counts = prof.parse_samples(lines)
    assert counts[4343] == {groups['Python']: 1}
    assert counts[PID] == {groups['Python']: 3, groups['kernel']: 1, groups['rclpy,']: 2,
                           groups['Fast']: 2, groups['compiled']: 1, groups['C/C++']: 1,
                           prof.OTHER_LIBRARY: 1, prof.FAST_DDS: 2, prof.OTHER_THREADS: 1}


def test_thread_cpu_from_proc_counts_each_thread_by_group() -> None:
    prof = bench_module('profile_processes.py')
    assert prof.thread_group('python', PID, PID) == prof.EXECUTOR
    assert prof.thread_group('dds.shm.7411', PID + 1, PID) == prof.FAST_DDS
    assert prof.thread_group('python', PID + 2, PID) == prof.OTHER_THREADS
    stop = threading.Event()

    def burn() -> None:
        while not stop.is_set():
            sum(range(1000))

    worker = threading.Thread(target=burn)
    before = prof.thread_cpu(os.getpid())
    worker.start()
    time.sleep(0.5)
    after = prof.thread_cpu(os.getpid())
    stop.set()
    worker.join()
    assert worker.native_id in after and worker.native_id not in before
    spent_s = after[worker.native_id][1]
    assert spent_s >= 0.2  # a thread that started meanwhile counts from zero
    spent = prof.cpu_by_thread(before, after, os.getpid())
    assert spent[prof.OTHER_THREADS] >= spent_s and prof.EXECUTOR in spent


def test_context_switches_grow_with_every_wait() -> None:
    prof = bench_module('profile_processes.py')
    before = prof.context_switches(os.getpid())
    for _ in range(20):
        time.sleep(0.001)  # each sleep gives the CPU up: a voluntary switch
    assert prof.context_switches(os.getpid()) - before >= 20


def test_the_table_has_a_column_per_process_and_the_proc_check() -> None:
    graph = bench_module('graph.py')

    def node(python: float, kernel: float, dds: float, proc: float, switches: float
             ) -> dict[str, object]:
        return {'us_per_step': {'Python interpreter': python, 'kernel': kernel,
                                'Fast DDS threads (dds.*)': dds},
                'samples': 1000, 'proc_us_per_step': proc, 'context_switches_per_step': switches}

    run = {'window_s': 7.2, 'period_us': 250.0, 'load_average': '1.00'}
    prof = {'processes': {**run, 'steps_per_s': 840.0,
                          'nodes': {'observer': node(100.0, 70.0, 90.0, 460.0, 11.6),
                                    'sim': node(90.0, 50.0, 60.0, 340.0, 8.4)}},
            'composed': {**run, 'steps_per_s': 2600.0,
                         'nodes': {'composed': node(200.0, 10.0, 20.0, 300.0, 1.2)}}}
    lines = graph.processes_profile_lines(prof)
    assert '| | observer | sim | composed |' in lines
    assert '| executor: Python interpreter | 100 | 90 | 200 |' in lines
    assert '| Fast DDS threads (dds.*) | 90 | 60 | 20 |' in lines
    assert '| all samples | 260 | 200 | 230 |' in lines
    assert "| the process's CPU time (`/proc`) | 460 | 340 | 300 |" in lines
    assert '| not sampled (`/proc` minus the samples) | 200 | 140 | 70 |' in lines
    assert '| context switches per step, all threads (`/proc`) | 12 | 8 | 1 |' in lines
    # 460 of 800 us; 230 of 300 us
    assert lines[-1].startswith('The samples cover 58 % (four processes) and 77 % (composed)')
    assert 'one sample per 250 us of its CPU time' in lines[0]
    assert 'four-process run at 840 steps/s and of a composed run at 2600 steps/s' in lines[0]


def test_what_the_readme_says_of_the_committed_profile_holds() -> None:
    """The README's reading of ``bench/results/profile_processes.json``, claim by claim."""
    import json
    import re

    from twsbr_testing.paths import BENCH, README

    prof = bench_module('profile_processes.py')
    graph = bench_module('graph.py')
    data = json.loads((BENCH / 'results' / 'profile_processes.json').read_text())
    groups = {name.split(' ')[0]: name for name, _ in prof.LIBRARY_GROUPS}
    hand_offs = (groups['kernel'], prof.FAST_DDS, groups['Fast'], groups['rclpy,'],
                 groups['C/C++'])
    for name, node in data['processes']['nodes'].items():
        us = node['us_per_step']
        executor = {g: us[g] for g, _ in prof.LIBRARY_GROUPS}
        python = us[groups['Python']]
        assert us[groups['compiled']] < 10.0, name  # "a few microseconds per process"
        assert max(executor, key=executor.get) == groups['Python'], name  # the largest group
        assert python < 0.5 * sum(us.values()), name  # "less than half of the samples"
        assert sum(us[g] for g in hand_offs) > python, name  # "together cost more"
    cores = int(re.search(r'cpu count (\d+)', data['processes']['machine'])[1])
    budget = cores * 1e6 / graph.TARGET_STEPS_S
    assert sum(sum(n['us_per_step'].values())
               for n in data['processes']['nodes'].values()) > budget
    text = ' '.join(README.read_text().split())
    assert (f'At the four-process target the two cores give a step {budget:.0f} us of CPU time '
            'in all') in text and cores == 2


def test_what_the_readme_says_of_the_composed_step_holds() -> None:
    """The README's reading of the composed column and of the committed graph.json."""
    import json

    from twsbr_testing.paths import BENCH

    prof = bench_module('profile_processes.py')
    graph = bench_module('graph.py')
    results = BENCH / 'results'
    data = json.loads((results / 'profile_processes.json').read_text())
    groups = {name.split(' ')[0]: name for name, _ in prof.LIBRARY_GROUPS}
    composed = data['composed']['nodes']['composed']
    us = composed['us_per_step']
    assert us[groups['Python']] > 0.75 * sum(us.values())  # "almost all of it"
    assert us[groups['kernel']] < 5.0 and composed['context_switches_per_step'] < 1.0
    assert us[groups['compiled']] < 10.0  # "the few microseconds of its own row"
    assert composed['proc_us_per_step'] < 250.0  # "a small part of the 1 ms period"
    fig = json.loads((results / 'graph.json').read_text())
    assert fig['lockstep_composed_steps_per_s'] >= graph.TARGET_COMPOSED_STEPS_S  # "meets"
    assert fig['lockstep_monitor_ratio'] <= graph.TARGET_MONITOR_RATIO  # four processes: within
    assert fig['lockstep_composed_monitor_ratio'] > graph.TARGET_MONITOR_RATIO  # composed: not
