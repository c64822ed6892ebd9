"""The README's "Deploying on a robot" tables are bench/network.py's output and hold its claims."""

from __future__ import annotations

from twsbr_testing.network_run import (
    DISCOVERY_MODES,
    readme_block,
    readme_results,
    trimmed_mean,
)
from twsbr_testing.paths import README


def test_network_tables_are_rendered_from_their_data_and_meet_the_claims() -> None:
    block, results, conditions = readme_results(README.read_text(encoding='utf-8'))
    assert block == readme_block(results, conditions)
    after = [r for r in results if '--best-effort' in r['tool_args']]
    before = [r for r in results if '--best-effort' not in r['tool_args']]
    assert sorted(r['discovery'] for r in after) == sorted(DISCOVERY_MODES) and before
    assert trimmed_mean([x for r in after for x in r['misbehaving_ratios']]) < 1.10
    for r in after:
        lat = r['latency']
        assert r['misbehaving_ratio'] < 1.20, r['misbehaving_ratios']
        base = (lat['alone']['missed'] + lat['tools']['missed']) / (
            lat['alone']['samples'] + lat['tools']['samples'])
        for label in ('healthy', 'misbehaving', 'link'):
            assert lat[label]['missed'] / lat[label]['samples'] <= base + 0.005, label
        assert not r['fell'] and r['fault'] == 'none'
        lost = [c['lost'] for c in r['record'].values()]
        assert min(lost) >= r['published_while_down'] > 0
        assert r['socket_violations'] == []
    # "before" (reliable remote readers) fails what the best-effort runs pass: the robot's
    # repairs show as p99 growth of the misbehaving windows or as deadline misses.
    for r in before:
        lat = r['latency']
        base = (lat['alone']['missed'] + lat['tools']['missed']) / (
            lat['alone']['samples'] + lat['tools']['samples'])
        worst = max(lat[k]['missed'] / lat[k]['samples'] for k in ('healthy', 'misbehaving'))
        assert r['misbehaving_ratio'] >= 1.10 or worst > base + 0.005, r
