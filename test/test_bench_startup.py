"""bench/controller_startup.py: the README's startup-bench block is the committed figures, and
the "before" profile it measures differs from the nodes' only in the announcement period."""

from __future__ import annotations

import json
from pathlib import Path
from xml.etree import ElementTree

from twsbr_common.qos import FASTDDS_PROFILES_FILE
from twsbr_testing.paths import README, bench_module

NAMESPACE = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'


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
           'first_command_s': {'warm': [0.9, 1.0, 1.2],
                               'warm_default_announcements': [0.9, 3.1, 2.0]}}
    block = bench.markdown(fig)
    assert '| warm | 0.500 (0.600) | 0.500 (0.600) | 0.500 (0.600) |' in block
    assert '| restart (design cache), nodes\' Fast DDS profile | 3 | 1.00 | 1.20 | 2 of 3 |' \
        in block
    assert '(every 3 s) | 3 | 2.00 | 3.10 | 1 of 3 |' in block


def test_the_before_profile_only_drops_the_announcement_period(tmp_path: Path) -> None:
    bench = bench_module('controller_startup.py')
    before = ElementTree.parse(bench.default_announcements_profile(str(tmp_path))).getroot()
    nodes = ElementTree.parse(FASTDDS_PROFILES_FILE).getroot()
    announcement = f'.//{NAMESPACE}leaseAnnouncement'
    assert nodes.find(announcement) is not None and before.find(announcement) is None
    nodes.find(f'.//{NAMESPACE}discovery_config').remove(nodes.find(announcement))
    assert ElementTree.tostring(before) == ElementTree.tostring(nodes)
