"""Two-host bench: the robot's loop latency and the laptop's recording, over a veth pair.

Run from the repository root, as root, alone on the machine's real-time lock (about 4-5
minutes)::

    flock /tmp/twsbr-rt.lock .venv/bin/python bench/network.py [--readme README.md]

Three runs of the bed of ``test/graph/test_network.py`` (:mod:`twsbr_testing.network_run`:
network namespaces "robot" and "laptop" joined by a veth; the four nodes in real time at
200 Hz on the robot, ``twsbr-record``, ``twsbr-echo``, ``twsbr-foxglove`` and three remote
subscribers that misbehave on cue on the laptop, then the veth down for 2 s):

1. the laptop's subscribers best effort (``--best-effort``, the README's recommendation),
   SUBNET discovery;
2. the same with the Fast DDS Discovery Server (multicast off on the veth);
3. before: the tools' default QoS (reliable, as the publishers offer), SUBNET.

Prints one line per run and the README section (tables: loop latency p50 / p99 and deadline
misses per phase, the p99 ratio of misbehaving to healthy remote readers, what the recorder
received and lost); ``--readme`` replaces the section between ``<!-- network:begin -->`` and
``<!-- network:end -->`` (``test/test_readme_network.py`` checks the tables against the data
embedded there and the claims against the numbers).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test' / 'support'))

from graph import reserve_domain_id  # noqa: E402  (bench/graph.py: IDs 101-200)

from twsbr_testing import netbed  # noqa: E402
from twsbr_testing.network_run import (  # noqa: E402
    AFTER_RESUME_S,
    RATE_HZ,
    README_BEGIN,
    README_END,
    REMOTE_ROLES,
    Plan,
    one_line,
    readme_block,
    run_bed,
    summary,
)
from twsbr_testing.remote_subscriber import LOOP_TOPICS  # noqa: E402

#: (discovery, arguments of the laptop's tools) of the runs, in the table's order.
RUNS = (
    ('subnet', ('--best-effort',)),
    ('server', ('--best-effort',)),
    ('subnet', ()),
)


def conditions(results: list[dict[str, Any]], seconds: float) -> str:
    """The load conditions line under the tables (phases: :class:`Plan`'s defaults)."""
    p = Plan()
    load = ', '.join(f"{r['load_before'][0]:.1f}" for r in results)
    priority = ', '.join(sorted({str(r['robot_priority']) for r in results}))
    laptop = ', '.join(sorted({str(r.get('laptop_priority', 0)) for r in results}))
    return (
        f'Conditions: {platform.system()} {platform.release()}, {os.cpu_count()} CPUs shared '
        f'with the other engineers\' jobs (1-min load average at the start of each run: '
        f'{load}); {len(results)} runs in {seconds:.0f} s. The robot\'s processes run '
        f'SCHED_RR (priority {priority}, as a robot\'s control loop would; without '
        'it the machine\'s other load sets the tail) on the first CPU, the laptop\'s '
        f'SCHED_RR priority {laptop} on the last (two hosts, a CPU each; without it the '
        'laptop\'s tools fall behind). Scenario: upright start, a 1 m move, a 0.05 rad slope '
        'and scenario 1\'s disturbances, '
        f'{RATE_HZ:g} Hz. Phases of one run: robot alone {p.alone_s:g} s; recorder, echo and '
        f'live view {p.tools_s:g} s (after the readers below leave); {p.pairs} pairs of '
        f'{p.window_s:g} s windows with {len(REMOTE_ROLES)} more remote readers of the '
        f'loop\'s {len(LOOP_TOPICS)} topics reading normally, then misbehaving (one sleeps '
        f'{1000 * p.slow_delay_s:g} ms per message, one stops spinning, one SIGSTOPped; '
        f'each misbehaving window ends {AFTER_RESUME_S:g} s after they are back to normal, so '
        'a catch-up burst counts against it), and a last healthy window; then the veth '
        f'down {p.link_down_s:g} s and {p.after_link_s:g} s after (last column).'
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('--readme', type=Path, help='replace the generated section of this file')
    args = parser.parse_args(argv)
    reason = netbed.unavailable_reason()
    if reason is not None:
        print(f'bench/network.py: error: {reason}', file=sys.stderr)
        return 2
    domain, lock_fd = reserve_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
               AMENT_PREFIX_PATH=str(Path(sys.prefix)))
    results = []
    start = time.monotonic()
    try:
        with tempfile.TemporaryDirectory(prefix='twsbr-bench-network-') as tmp:
            for i, (discovery, tool_args) in enumerate(RUNS):
                run = run_bed(Plan(discovery=discovery, tool_args=tool_args), env,
                              Path(tmp) / f'run{i}')
                s = summary(run)
                results.append(s)
                print(f'{"before " if not tool_args else ""}{one_line(s)}', flush=True)
    finally:
        os.close(lock_fd)
    block = readme_block(results, conditions(results, time.monotonic() - start))
    print()
    print(block)
    if args.readme is not None:
        text = args.readme.read_text(encoding='utf-8')
        begin, end = text.index(README_BEGIN), text.index(README_END) + len(README_END)
        args.readme.write_text(text[:begin] + block + text[end:], encoding='utf-8')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
