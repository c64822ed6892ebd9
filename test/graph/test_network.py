"""The robot's graph and an operator's laptop on two hosts (network namespaces + a veth pair).

One run of :func:`twsbr_testing.network_run.run_bed` per discovery mode (SUBNET multicast
discovery confined to the veth; the Fast DDS Discovery Server with multicast switched off on
the veth), with the laptop's tools as the README's "Deploying on a robot" prescribes them
(``--best-effort``): about 90 s per mode. It asserts, for each run, that

* the robot balances throughout and its controller never faults;
* the laptop receives every topic, and the recorder's count is exact: what it received plus
  what it reports lost is what the robot published over its recording; echo and the live
  view (``twsbr-foxglove --best-effort``) receive their topics too;
* remote readers reading cost no deadlines against the robot with only the tools on the
  laptop, and misbehaving readers none against the same readers reading (the healthy windows
  either side: the same load of the machine);
* the veth down for 2 s is survived (balance, no fault, no extra deadline misses), reported
  (each topic's lost count covers what was published meanwhile, none of which is in the
  bag), and recovered from (the bag, readable, goes on after the link is back);
* every process lives in the bed's namespaces, each of which has only ``lo`` and its veth
  end, and no socket of any process uses an address outside loopback and the veth's subnet;
  SUBNET discovery joined its multicast group on the veth, the Discovery Server mode did not;

and over both runs, that remote subscribers that are slow, stop spinning or are stopped
(SIGSTOP) leave the loop's measurement -> command p99 within 10 % of the same subscribers
reading normally: the trimmed mean of the 14 same-run window-pair ratios
(``BedRun.misbehaving_ratios``, ``network_run.trimmed_mean``; the machine's other load
moves a single window's p99 by about 10 %, so one run's 7 pairs alone would make a flaky
test), and each run's own below 1.2.

A failed attempt is run once more (both modes): the shared machine's other load can starve
the bed for seconds. Real time: run it alone (``flock /tmp/twsbr-rt.lock``); ``pytest -s``
prints the numbers.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from twsbr_common import topics
from twsbr_testing import netbed
from twsbr_testing.network_run import (
    DISCOVERY_MODES,
    RATE_TOPICS,
    BedRun,
    Plan,
    one_line,
    run_bed,
    summary,
    trimmed_mean,
)

UNAVAILABLE = netbed.unavailable_reason()
#: The claim: misbehaving remote subscribers move the loop's p99 by less than this (trimmed
#: mean of the p99 ratios of both runs' window pairs: 14 same-run comparisons).
MAX_P99_RATIO = 1.10
#: Each discovery mode's own trimmed mean must stay below this (a gross effect of one mode
#: shows even in its 7 pairs).
MAX_MODE_P99_RATIO = 1.20
#: Deadline misses remote readers (or the link loss) may add to those of the robot with the
#: tools alone, as a fraction of the window's samples (the graph misses a few on its own on
#: this shared machine).
MAX_EXTRA_MISSED = 0.005
#: What the live view subscribes to (twsbr_foxglove.bridge).
LIVE_VIEW_TOPICS = (topics.GROUND_TRUTH_STATE, topics.GROUND_TRUTH_SLOPE, topics.ESTIMATED_STATE,
                    topics.ESTIMATED_SLOPE, topics.REFERENCE, topics.CONTROL_EFFORT)
#: |psi| bound of the scenario's move and slope with the link lost [rad] (0.114 measured).
MAX_PSI_RAD = 0.2


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(900)
def test_remote_tools_over_a_network(ros_env: dict[str, str], tmp_path: Path) -> None:
    if UNAVAILABLE is not None:
        # CI installs the tools (.ci/run): there only missing privileges may skip the test.
        if netbed.missing_tools() and os.environ.get('CI') == 'true':
            pytest.fail(f'network bed tools missing in CI: {UNAVAILABLE}')
        pytest.skip(f'no network namespaces: {UNAVAILABLE}')
    try:
        check_bed(ros_env, tmp_path / 'first')
    except AssertionError as first:
        # The shared machine's other load can starve the bed for seconds (a CI run: load
        # average 2.8 -> 14.3 during the SUBNET run, p99 32 ms in its healthy windows, the
        # robot swung to 0.49 rad; the Discovery Server run after it was clean). One rerun of
        # both modes, all of whose claims must then hold; the first failure is printed.
        print(f'first attempt failed, running the bed once more:\n{str(first)[:3000]}')
        check_bed(ros_env, tmp_path / 'second')


def check_bed(ros_env: dict[str, str], workdir: Path) -> None:
    """Both discovery modes' runs and every claim of the module docstring."""
    runs = {
        d: run_bed(Plan(discovery=d, tool_args=('--best-effort',)), ros_env, workdir / d)
        for d in DISCOVERY_MODES
    }
    ratios = sorted(r for run in runs.values() for r in run.misbehaving_ratios())
    pooled = trimmed_mean(ratios)
    for run in runs.values():
        print(one_line(summary(run)))
    print(f'misbehaving / healthy p99, both runs\' {len(ratios)} pairs: {pooled:.3f}')
    for discovery, run in runs.items():
        check_run(discovery, run)
    # Misbehaving remote subscribers do not reach the loop: same p99 as when they read
    # normally (check_run: and no more deadline misses than with only the tools).
    assert pooled < MAX_P99_RATIO, ratios
    for discovery, run in runs.items():
        assert run.misbehaving_ratio() < MAX_MODE_P99_RATIO, (discovery, run.misbehaving_ratios())


def check_run(discovery: str, run: BedRun) -> None:
    """Everything of one discovery mode's run but the pooled p99 ratio."""
    s = summary(run)
    logs = {name: text[-2000:] for name, text in run.logs.items()}

    # Every process ran to the end and stopped cleanly; the recorder with status 1, as it
    # does when it lost messages (the 2 s link loss, best effort) and said so.
    expected = {name: 1 if name == 'record' else 0 for name in run.returncodes}
    assert run.returncodes == expected, (run.returncodes, logs)
    assert 'twsbr-record: LOST ' in run.logs['record'], logs['record']

    # The graph balances, whatever the laptop does.
    assert s['latency']['alone']['samples'] > 0.9 * run.plan.alone_s * 200
    assert not s['fell'] and s['max_abs_psi_rad'] < MAX_PSI_RAD, s
    assert s['fault'] == 'none', run.diagnostics.get('twsbr_controller')

    # The laptop receives the topics, and the recorder's accounting is exact.
    bag = run.bag_counts()  # readable
    for topic in RATE_TOPICS:
        count = run.record[topic]
        assert count.lost is not None, topic
        assert count.written == count.received == bag[topic], (topic, count, bag[topic])
    stamps = run.bag_stamps('/measured_positions')
    published = run.published_between(stamps[0], stamps[-1])
    count = run.record['/measured_positions']
    assert count.received + count.lost == published, (count, published)
    assert count.received > 0.5 * published, (count, published)
    assert run.echo_lines > 0.5 * published
    # The live view (twsbr-foxglove --best-effort) takes the loop's signals on the laptop too
    # (its own /diagnostics counts, which the robot's probe received over the veth).
    view = run.diagnostics.get('twsbr_foxglove', {})
    for topic in LIVE_VIEW_TOPICS:
        assert int(view.get(f'{topic}.accepted', 0)) > 0.5 * published, (topic, view, logs)

    # Remote readers reading and the link loss cost no deadlines against the robot with only
    # the tools on the laptop (reliable remote readers fail this: the robot repairs them, see
    # the README's table); misbehaving readers none against the same readers reading, in the
    # healthy windows either side of theirs. That pairing is the one of the p99 ratios: the
    # machine's other load drifts over a run, and a window of the test's first 5 s (alone,
    # tools) does not see the load the later ones do (a CI run: 0.68 % misbehaving against
    # 0.09 % at the start, p99 4.0 ms).
    lat = s['latency']

    def missed_rate(*labels: str) -> float:
        return sum(lat[k]['missed'] for k in labels) / sum(lat[k]['samples'] for k in labels)

    base = missed_rate('alone', 'tools')
    for label in ('healthy', 'link'):
        assert missed_rate(label) <= base + MAX_EXTRA_MISSED, (label, lat)
    reading = max(base, missed_rate('healthy'))
    assert missed_rate('misbehaving') <= reading + MAX_EXTRA_MISSED, lat

    # A 2 s link loss: reported per topic, nothing of it in the bag, recording resumed.
    down = run.published_while_down()
    assert len(down) > 0.9 * run.plan.link_down_s * 200
    for topic in RATE_TOPICS:
        assert run.record[topic].lost >= len(down), (topic, run.record[topic], len(down))
    assert not set(down) & set(stamps)
    resumed = run.stamp_published_at(run.link_down_ns[1] + 1_000_000_000)
    assert resumed is not None and stamps[-1] > resumed
    assert 'messages lost' in run.record_log

    # Nothing but loopback and the veth.
    assert run.outside_netns == []
    assert sorted(run.interfaces) == ['laptop', 'robot']
    for host, interfaces in run.interfaces.items():
        veth = netbed.ROBOT_ADDRESS if host == 'robot' else netbed.LAPTOP_ADDRESS
        assert len(interfaces) == 2 and interfaces.get('lo') == ['127.0.0.1'], interfaces
        assert [a for i, a in interfaces.items() if i != 'lo'] == [[veth]], interfaces
    assert run.sockets_seen > 0 and run.socket_violations == []
    # SUBNET discovery multicasts on the veth (no route needed); the Discovery Server mode
    # ran with multicast off there.
    joined = {h: g[i] for h, g in run.multicast_groups.items() for i in g if i != 'lo'}
    spdp = netbed.SPDP_GROUP
    assert all((spdp in g) == (discovery == 'subnet') for g in joined.values()), joined
