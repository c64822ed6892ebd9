"""bench/controller_startup.py: the README's startup-bench block is the committed figures."""

from __future__ import annotations

import json

from twsbr_testing.paths import README, bench_module


def test_readme_startup_bench_block_is_the_committed_figures() -> None:
    bench = bench_module('controller_startup.py')
    text = README.read_text(encoding='utf-8')
    block = text[text.index(bench.README_BEGIN):text.index(bench.README_END)
                 + len(bench.README_END)]
    assert block == bench.markdown(json.loads(bench.RESULTS.read_text()))


def test_block_counts_the_restarts_within_the_target() -> None:
    bench = bench_module('controller_startup.py')
    phase = {'median': 0.5, 'max': 0.6}
    fig = {'runs': 3, 'machine': 'test machine', 'load_before': 0.1, 'load_after': 0.2,
           'phases': {'warm': dict.fromkeys(('import', 'construct', 'first_sample'), phase)},
           'first_command_s': {'warm': [0.9, 1.0, 1.2]}}
    block = bench.markdown(fig)
    assert '| restart (design cache) | 0.500 (0.600) | 0.500 (0.600) | 0.500 (0.600) |' in block
    assert '| restart (design cache), nodes\' Fast DDS profile | 3 | 1.00 | 1.20 | 2 of 3 |' \
        in block

