"""bench/graph.py: the README's graph-bench block is the committed figures, which name every
figure issue 13 asks for."""

from __future__ import annotations

import json

from twsbr_testing.paths import README, bench_module


def test_readme_graph_bench_block_is_the_committed_figures() -> None:
    graph = bench_module('graph.py')
    text = README.read_text(encoding='utf-8')
    block = text[text.index(graph.README_BEGIN):text.index(graph.README_END)
                 + len(graph.README_END)]
    assert block == graph.results_markdown()


def test_figures_name_what_issue_13_asks_for_and_the_block_shows_both_modes() -> None:
    graph = bench_module('graph.py')
    cpu_p = {'sim': 300.0, 'observer': 400.0, 'reference': 200.0, 'controller': 400.0}
    composed = [graph.Lockstep(4001, 2.0, r, {'container': 500.0}) for r in (1900.0, 2000.0)]
    processes = [graph.Lockstep(4001, 4.0, r, cpu_p) for r in (900.0, 1000.0)]
    launcher = {'composed': (4001, 2.5, 1600.0, 1600.0), 'processes': (4001, 5.0, 800.0, 800.0)}
    rt = graph.Latency('composed', 1000.0, 60.0, samples=60000, commanded=60000, p50_ns=300e3,
                       p99_ns=900e3, max_ns=3e6, over_deadline=2, behind=1, composed=True)
    rt_p = graph.Latency('processes', 500.0, 60.0, samples=30000, commanded=29990,
                         p50_ns=1.2e6, p99_ns=2.5e6, max_ns=9e6, over_deadline=9000)
    middleware = [graph.Lockstep(4001, 3.0, r, {'container': 700.0}) for r in (1300.0, 1200.0)]
    fig = graph.figures(composed, processes, launcher, [rt, rt_p], middleware)
    assert fig['lockstep_composed_middleware_steps_per_s'] == 1250.0
    assert fig['lockstep_composed_steps_per_s'] == 1950.0
    assert fig['lockstep_processes_steps_per_s'] == 950.0
    assert fig['lockstep_monitor_ratio'] == round(950.0 / 800.0, 3)
    assert fig['lockstep_composed_monitor_ratio'] == round(1950.0 / 1600.0, 3)
    assert fig['realtime_composed_1000hz_p99_us'] == 900.0
    assert fig['realtime_composed_1000hz_missed'] == 3  # over 1 ms + ticks behind
    assert fig['realtime_processes_500hz_p99_us'] == 2500.0
    assert fig['lockstep_cpu_us_per_step']['processes'] == cpu_p
    fig.update(machine_before='test machine', load_after='1.00')
    block = graph.markdown(json.loads(json.dumps(fig)))  # as read back from --json
    assert '| no monitor, steps/s (median of 2) | 1950 | 950 |' in block
    assert '| the runs, steps/s | 1900, 2000 | 900, 1000 |' in block
    assert '| every message through the middleware (`TWSBR_INTRAPROCESS=off`), steps/s | 1250 ' \
        '| - |' in block
    assert '| composed | 1000 | 60 | 60000 | 300 | 900 | 3000 | 3 | p99 < 1 ms, 0 missed: ' \
        'not met |' in block
    assert '| processes | 500 | 60 | 30000 | 1200 | 2500 | 9000 | 9000 | p99 < 2 ms: not met |' \
        in block
