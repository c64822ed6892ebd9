"""Where a composed lockstep step goes: a cProfile of ``twsbr-container``, grouped by cost.

Run from the repository root (about half a minute)::

    .venv/bin/python bench/profile_graph.py [--json FILE]

runs the four nodes composed (lockstep, paper_scenario_1, 200 Hz, ``PROFILE_S`` simulated, no
recorder) in this process under :mod:`cProfile` and splits the time spent spinning into the
groups of :data:`GROUPS`, in us per step and as a share of the spin. cProfile adds a fixed
cost to every Python call, so the Python groups read high against the C ones; the shares
say where to look, the steps/s of ``bench/graph.py`` what a change buys.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import re
import sys
from pathlib import Path

PROFILE_S = 10.0
STEPS = int(PROFILE_S * 200) + 1

#: (group, how its time is read from the profile: 'tottime' or 'cumtime' of the functions
#: whose "file:line(name)" matches the pattern).
GROUPS = (
    ('rclpy publish: serialize + DDS write', 'cumtime',
     r'rclpy/publisher\.py:\d+\(publish\)'),
    ('in-process hand-over: queue and drain (twsbr_common.intraprocess)', 'tottime',
     r'twsbr_common/intraprocess\.py'),
    ('matched-subscription counts (get_subscription_count)', 'cumtime',
     r'rclpy/publisher\.py:\d+\(get_subscription_count\)'),
    ('message objects: built on receipt and for outputs', 'tottime',
     r'/msg/_[a-z_]+\.py:\d+\(__init__\)|/msg/_[a-z_]+\.py:\d+\(__new__\)'),
    ('executor in C++: wait, take, deserialize, dispatch', 'tottime',
     r'spin_until_future_complete'),
    ('input validation (VectorCheck)', 'cumtime', r'twsbr_core/safety\.py:\d+\(check\)$'),
    ('node clocks set from stamps (StampClock)', 'cumtime', r'twsbr_common/runtime\.py:\d+\(set\)'),
    ('compiled algorithms (observer, reference, law, plant)', 'cumtime',
     r'observer\.py:\d+\(update\)|control\.py:\d+\(compute\)|reference\.py:\d+\(sample\)'
     r'|plant\.py:\d+\(advance\)'),
)


def profile() -> tuple[pstats.Stats, float]:
    """The profile of one composed run and its spin time [s]."""
    from twsbr_bringup.container import main

    argv = ['twsbr-container', 'sim', 'observer', 'reference', 'controller', '--ros-args',
            '-p', 'use_sim_time:=true', '-p', 'scenario:=paper_scenario_1',
            '-p', f'twsbr_sim:duration:={PROFILE_S}', '-p', 'twsbr_sim:wait_for_monitor:=false',
            '-p', 'twsbr_sim:exit_at_end:=true']
    prof = cProfile.Profile()
    status = prof.runcall(main, argv)
    if status != 0:
        raise SystemExit(f'the composed graph exited {status}')
    stats = pstats.Stats(prof)
    spin = sum(v[3] for k, v in stats.stats.items() if k[2] == 'spin_until')
    return stats, spin


def groups(stats: pstats.Stats, spin_s: float) -> dict[str, dict[str, float]]:
    """us per step and share of the spin of each group."""
    out = {}
    for name, column, pattern in GROUPS:
        rx = re.compile(pattern)
        total = 0.0
        for (file, line, func), (_cc, _nc, tottime, cumtime, _callers) in stats.stats.items():
            if rx.search(f'{file}:{line}({func})'):
                total += tottime if column == 'tottime' else cumtime
        out[name] = {'us_per_step': round(1e6 * total / STEPS, 1),
                     'share': round(total / spin_s, 3)}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('--json', type=Path, metavar='FILE', help='write the groups to FILE')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    stats, spin = profile()
    result = {'steps': STEPS, 'spin_us_per_step': round(1e6 * spin / STEPS, 1),
              'groups': groups(stats, spin),
              'load_average': ', '.join(f'{v:.2f}' for v in os.getloadavg())}
    print(f'composed lockstep under cProfile: {1e6 * spin / STEPS:.0f} us per step spinning',
          file=sys.stderr)
    for name, g in result['groups'].items():
        print(f'  {name:<55} {g["us_per_step"]:>7.1f} us  {100 * g["share"]:>5.1f} %',
              file=sys.stderr)
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
