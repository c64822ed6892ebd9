"""The robot's graph and an operator's laptop on two hosts (network namespaces + a veth pair).

One run of :func:`twsbr_testing.network_run.run_bed` per discovery mode (SUBNET multicast
discovery confined to the veth; the Fast DDS Discovery Server with multicast switched off on
the veth), with the laptop's tools as the README's "Deploying on a robot" prescribes them
(``--best-effort``): about 90 s per mode. It asserts, for each run, that

* the robot balances throughout and its controller never faults;
* the laptop receives every topic, and the recorder's count is exact: what it received plus
  what it reports lost is what the robot published over its recording; echo and the live
  view (``twsbr-foxglove --best-effort``) receive their topics too;
* remote readers reading cost at most :data:`MAX_READING_EXTRA_MISSED` of the samples in
  deadlines against the robot with only the tools on the laptop, and misbehaving readers at
  most :data:`MAX_EXTRA_MISSED` against the same readers reading (the healthy windows either
  side: the same load of the machine);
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

The loop's timing (balance, deadlines, p99 ratios) is only the graph's while the hypervisor
lets the VM run the robot's CPU: in an attempt (both modes) in which the host took a share of
it beyond :data:`MAX_RUN_STEAL` (or :data:`MAX_WINDOW_STEAL` of one window; steal time, which
the bed reads from ``/proc/stat``) every other claim must hold, but the timing measured the
host and does not count, and the bed is run again; a failed attempt is run once more, and all
of the claims must then hold (:data:`MAX_ATTEMPTS` in all). When the host starved every
attempt, the test is skipped with what it took. (Measured on this shared VM: up to 22 % of
the robot's CPU stolen over 2 s while the VM itself left it 25 % idle, and healthy-window
p99s of 10 ms in that run against 2.7 ms in the next.) Real time: run it alone
(``flock /tmp/twsbr-rt.lock``); ``pytest -s`` prints the numbers.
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
#: Deadline misses misbehaving remote readers may add to those of the same readers reading
#: normally (the healthy windows either side), as a fraction of the window's samples (the
#: graph misses a few on its own on this shared machine).
MAX_EXTRA_MISSED = 0.005
#: Deadline misses the three readers reading (or the link loss) may add to those of the robot
#: with the tools alone: they are 3600 more sends a second from the robot's one CPU (3 readers,
#: 6 topics, 200 Hz). Measured in runs the host did not starve (steal 0.0-0.2 %): 0.0-0.85 %
#: more here, 0.59 % in a CI run.
MAX_READING_EXTRA_MISSED = 0.01
#: What the live view subscribes to (twsbr_foxglove.bridge).
LIVE_VIEW_TOPICS = (topics.GROUND_TRUTH_STATE, topics.GROUND_TRUTH_SLOPE, topics.ESTIMATED_STATE,
                    topics.ESTIMATED_SLOPE, topics.REFERENCE, topics.CONTROL_EFFORT)
#: |psi| bound of the scenario's move and slope with the link lost [rad] (0.114 measured).
MAX_PSI_RAD = 0.2
#: The hypervisor of a shared VM takes its CPUs away at times (steal time,
#: ``stalls.cpu_ticks``): in an attempt in which it took more than this share of the robot's
#: CPU over the run, or more than :data:`MAX_WINDOW_STEAL` of any one window, the loop's
#: timing measured the host, not the graph or the network, and does not count. A window's
#: bound is the share of its samples the deadline claims allow: each 5 ms period stolen can
#: cost a deadline. Runs here: 0.0-0.2 % over the run, 0.3-0.8 % in the worst window, and
#: bursts of 2-22 % in a window.
MAX_RUN_STEAL = 0.005
MAX_WINDOW_STEAL = MAX_READING_EXTRA_MISSED
#: Attempts at most (about 3 minutes each, both modes): one that does not count is run again,
#: and so is a failed one, once.
MAX_ATTEMPTS = 3


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(900)
def test_remote_tools_over_a_network(ros_env: dict[str, str], tmp_path: Path) -> None:
    if UNAVAILABLE is not None:
        # CI installs the tools (.ci/run): there only missing privileges may skip the test.
        if netbed.missing_tools() and os.environ.get('CI') == 'true':
            pytest.fail(f'network bed tools missing in CI: {UNAVAILABLE}')
        pytest.skip(f'no network namespaces: {UNAVAILABLE}')
    failed: list[AssertionError] = []
    starved: list[str] = []
    for attempt in range(1, MAX_ATTEMPTS + 1):
        runs = run_modes(ros_env, tmp_path / f'attempt{attempt}')
        reason = host_starved(runs)
        try:
            check_bed(runs, timing=reason is None)
        except AssertionError as error:
            if failed:
                raise
            failed.append(error)
            print(f'attempt {attempt} failed, running the bed once more:\n{str(error)[:3000]}')
            continue
        if reason is None:
            return
        print(f'attempt {attempt}: all but the timing claims hold; its timing does not count: '
              f'{reason}')
        starved.append(reason)
    if failed:
        raise failed[0]
    pytest.skip(f"timing not assessed, the host took the robot's CPU in every attempt (all "
                f"other claims held): {'; '.join(starved)}")


def run_modes(ros_env: dict[str, str], workdir: Path) -> dict[str, BedRun]:
    """One bed run per discovery mode, each printed on one line."""
    runs = {
        d: run_bed(Plan(discovery=d, tool_args=('--best-effort',)), ros_env, workdir / d)
        for d in DISCOVERY_MODES
    }
    for run in runs.values():
        print(one_line(summary(run)))
    return runs


def host_starved(runs: dict[str, BedRun]) -> str | None:
    """Why an attempt measured the host rather than the graph (None: it did not)."""
    for discovery, run in runs.items():
        if run.steal() > MAX_RUN_STEAL or run.worst_window_steal() > MAX_WINDOW_STEAL:
            return (f'{discovery}: the hypervisor took {run.steal():.1%} of the robot\'s CPU '
                    f'over the run, {run.worst_window_steal():.1%} in its worst window')
    return None


def check_bed(runs: dict[str, BedRun], *, timing: bool) -> None:
    """Every claim of the module docstring on both discovery modes' runs; those on the loop's
    timing (latency, deadlines, balance) only with ``timing``."""
    ratios = sorted(r for run in runs.values() for r in run.misbehaving_ratios())
    pooled = trimmed_mean(ratios)
    print(f'misbehaving / healthy p99, both runs\' {len(ratios)} pairs: {pooled:.3f}')
    for discovery, run in runs.items():
        check_run(discovery, run)
        if timing:
            check_timing(run)
    if not timing:
        return
    # Misbehaving remote subscribers do not reach the loop: same p99 as when they read
    # normally (check_timing: and no more deadline misses than with only the tools).
    assert pooled < MAX_P99_RATIO, ratios
    for discovery, run in runs.items():
        assert run.misbehaving_ratio() < MAX_MODE_P99_RATIO, (discovery, run.misbehaving_ratios())


def check_run(discovery: str, run: BedRun) -> None:
    """Every claim of one discovery mode's run that does not depend on the loop's timing."""
    s = summary(run)
    logs = {name: text[-2000:] for name, text in run.logs.items()}

    # Every process ran to the end and stopped cleanly; the recorder with status 1, as it
    # does when it lost messages (the 2 s link loss, best effort) and said so.
    expected = {name: 1 if name == 'record' else 0 for name in run.returncodes}
    assert run.returncodes == expected, (run.returncodes, logs)
    assert 'twsbr-record: LOST ' in run.logs['record'], logs['record']

    # The probe measured the loop from the start.
    assert s['latency']['alone']['samples'] > 0.9 * run.plan.alone_s * 200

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


def check_timing(run: BedRun) -> None:
    """The claims of one run on the loop's timing: balance, deadlines (not the p99 ratios,
    which :func:`check_bed` pools over both runs)."""
    s = summary(run)
    # The graph balances, whatever the laptop does.
    assert not s['fell'] and s['max_abs_psi_rad'] < MAX_PSI_RAD, s
    assert s['fault'] == 'none', run.diagnostics.get('twsbr_controller')

    # Remote readers reading and the link loss cost (almost) no deadlines against the robot
    # with only the tools on the laptop; misbehaving readers none against the same readers
    # reading, in the healthy windows either side of theirs (reliable readers, which the robot
    # repairs, show in the p99 ratios: the README's table). That pairing is the one of the p99
    # ratios: the machine's other load drifts over a run, and a window of the test's first 5 s
    # (alone, tools) does not see the load the later ones do (a CI run: 0.68 % misbehaving against
    # 0.09 % at the start, p99 4.0 ms).
    lat = s['latency']

    def missed_rate(*labels: str) -> float:
        return sum(lat[k]['missed'] for k in labels) / sum(lat[k]['samples'] for k in labels)

    base = missed_rate('alone', 'tools')
    for label in ('healthy', 'link'):
        assert missed_rate(label) <= base + MAX_READING_EXTRA_MISSED, (label, lat)
    reading = max(base, missed_rate('healthy'))
    assert missed_rate('misbehaving') <= reading + MAX_EXTRA_MISSED, lat
