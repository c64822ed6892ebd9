"""The robot's graph and an operator's laptop on two hosts (network namespaces + a veth pair).

One run of :func:`twsbr_testing.network_run.run_bed` per discovery mode (SUBNET multicast
discovery confined to the veth; the Fast DDS Discovery Server with multicast switched off on
the veth), with the laptop's tools as the README's "Deploying on a robot" prescribes them
(``--best-effort``). About 75 s per mode. Each asserts that

* the robot balances throughout and its controller never faults;
* the laptop receives every topic, and the recorder's count is exact: what it received plus
  what it reports lost is what the robot published over its recording;
* remote subscribers that are slow, stop spinning or are stopped (SIGSTOP) leave the loop's
  measurement -> command p99 within 10 % of the same subscribers reading normally (median
  over the run's window pairs, see ``BedRun.misbehaving_ratio``) and cost no deadline;
* the veth down for 2 s is survived (balance, no fault, no extra deadline misses), reported
  (each topic's lost count covers what was published meanwhile, none of which is in the
  bag), and recovered from (the bag, readable, goes on after the link is back);
* every process lives in the bed's namespaces, each of which has only ``lo`` and its veth
  end, and no socket of any process uses an address outside loopback and the veth's subnet.

Real time: run it alone (``flock /tmp/twsbr-rt.lock``); ``pytest -s`` prints the numbers.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from twsbr_testing import netbed
from twsbr_testing.network_run import (
    DISCOVERY_MODES,
    RATE_TOPICS,
    Plan,
    one_line,
    run_bed,
    summary,
)

UNAVAILABLE = netbed.unavailable_reason()
#: The claim: misbehaving remote subscribers move the loop's p99 by less than this.
MAX_P99_RATIO = 1.10
#: Deadline misses the misbehaving subscribers (or the link loss) may add, as a fraction of
#: the window's samples (the graph misses a few on its own on this shared machine).
MAX_EXTRA_MISSED = 0.005
#: |psi| bound of the scenario's move and slope with the link lost [rad] (0.114 measured).
MAX_PSI_RAD = 0.2


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.skipif(UNAVAILABLE is not None, reason=f'no network namespaces: {UNAVAILABLE}')
@pytest.mark.parametrize('discovery', DISCOVERY_MODES)
def test_remote_tools_over_a_network(
    discovery: str, ros_env: dict[str, str], tmp_path: Path
) -> None:
    run = run_bed(Plan(discovery=discovery, tool_args=('--best-effort',)), ros_env, tmp_path)
    s = summary(run)
    print(one_line(s))
    logs = {name: text[-2000:] for name, text in run.logs.items()}

    # Every process ran to the end and stopped cleanly.
    assert all(code == 0 for code in run.returncodes.values()), (run.returncodes, logs)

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

    # Misbehaving remote subscribers do not reach the loop.
    lat = s['latency']
    assert s['misbehaving_ratio'] < MAX_P99_RATIO, s['misbehaving_ratios']
    healthy_rate = lat['healthy']['missed'] / lat['healthy']['samples']
    for label in ('misbehaving', 'link'):
        rate = lat[label]['missed'] / lat[label]['samples']
        assert rate <= healthy_rate + MAX_EXTRA_MISSED, (label, lat)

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
