"""bench/graph.py: the README's graph-bench block is the committed figures, which name every
figure issue 13 asks for."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

from twsbr_testing.paths import README

BENCH = Path(__file__).resolve().parents[1] / 'bench'


def _bench_graph():  # noqa: ANN202 - a module loaded from its file (bench/ is no package)
    spec = importlib.util.spec_from_file_location('bench_graph', BENCH / 'graph.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_readme_graph_bench_block_is_the_committed_figures() -> None:
    graph = _bench_graph()
    text = README.read_text(encoding='utf-8')
    block = text[text.index(graph.README_BEGIN):text.index(graph.README_END)
                 + len(graph.README_END)]
    assert block == graph.results_markdown()


def test_committed_figures_name_both_modes() -> None:
    fig = json.loads((BENCH / 'results' / 'graph.json').read_text())
    for key in ('lockstep_composed_steps_per_s', 'lockstep_processes_steps_per_s',
                'lockstep_monitor_ratio', 'realtime_composed_1000hz_p99_us',
                'realtime_composed_1000hz_missed', 'realtime_processes_500hz_p99_us'):
        assert isinstance(fig[key], int | float), key
    cpu = fig['lockstep_cpu_us_per_step']
    assert set(cpu['processes']) == {'sim', 'observer', 'reference', 'controller'}
    assert set(cpu['composed']) == {'container'}
