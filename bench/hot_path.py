"""Per-message costs of the graph's hot path, before and after a change, in one run.

Run from the repository root::

    .venv/bin/python bench/hot_path.py --before REV [--json FILE]

times, in this tree and in the source tree of git revision ``REV`` (``git archive``, put first
on ``PYTHONPATH``), the Python work a node does per message besides the middleware: the input
validation of a ``JointState`` (:class:`twsbr_core.safety.VectorCheck`, three named positions;
the controller's six-value ``check_parts``) and the node clock set from a stamp
(:class:`twsbr_common.runtime.StampClock`) and a ground-truth ``JointState`` published with no
subscriber (:func:`twsbr_common.runtime.publish_if_heard`, a plain publish before it existed).
The two trees run alternately, ``ROUNDS`` times
each, in subprocesses; the best of each is reported (us per call) with the ratio
before / after. Other load on the machine inflates both alike; compare within one run.

``--graph``: also the composed graph of each tree (``twsbr-container``, lockstep,
paper_scenario_1, 200 Hz, ``GRAPH_S`` simulated, no recorder), alternately ``ROUNDS`` times:
steps/s from the simulator's final line, best of each. A graph benchmark: run it under
``flock /tmp/twsbr-rt.lock`` with ``ROS_DOMAIN_ID`` and LOCALHOST discovery set.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROUNDS = 5
#: Simulated seconds of a ``--graph`` run.
GRAPH_S = 20.0
STEPS_RE = re.compile(r'(\d+) samples, t = [\d.]+ s, wall ([\d.]+) s')
#: Calls per timing.
CALLS = 20000

TIMING = r'''
import json, math, sys, timeit
from twsbr_core.safety import POSITION_LIMITS, RATE_LIMITS, VectorCheck
names = ['x', 'psi', 'delta']
check = VectorCheck(names, 3, POSITION_LIMITS, max_jump=5.0)
values = [0.1, 0.02, 0.3]
parts = VectorCheck(names, 6, POSITION_LIMITS + RATE_LIMITS, max_jump=5.0)
state = ([0.1, 0.02, 0.3], [0.0, 0.1, 0.2])
stamp = [0.0]
def one():
    stamp[0] += 0.005
    check.check(values, names, stamp[0], allow_repeat=True)
def six():
    stamp[0] += 0.005
    parts.check_parts(state, (3, 3), names, stamp[0], allow_repeat=True)
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from twsbr_common.runtime import StampClock
ctx = Context(); rclpy.init(context=ctx)
node = Node('hot_path', context=ctx, parameter_overrides=[Parameter('use_sim_time', value=True)])
clock = StampClock(node)
ns = [0]
def tick():
    ns[0] += 5_000_000
    clock.set(ns[0])
from sensor_msgs.msg import JointState
from twsbr_common import runtime
from twsbr_common.qos import DATA_QOS
gt_pub = node.create_publisher(JointState, 'hot_path_ground_truth', DATA_QOS)
gt = JointState(name=names, position=values, velocity=values)
# The simulator's ground-truth publish with nobody subscribed: unconditional before
# runtime.publish_if_heard existed.
heard = getattr(runtime, 'publish_if_heard', lambda pub, msg: pub.publish(msg))
def ground_truth():
    heard(gt_pub, gt)
n = int(sys.argv[1])
out = {name: min(timeit.repeat(fn, number=n, repeat=3)) / n * 1e6
       for name, fn in (('check_3', one), ('check_parts_6', six), ('stamp_clock_set', tick),
                        ('ground_truth_unheard', ground_truth))}
node.destroy_node(); ctx.try_shutdown()
print(json.dumps(out))
'''


def extract(rev: str, into: Path) -> Path:
    """The ``src`` tree of ``rev`` under ``into``."""
    data = subprocess.run(['git', '-C', str(ROOT), 'archive', rev, 'src'], check=True,
                          capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(into, filter='data')
    return into / 'src'


def timings(src: Path) -> dict[str, float]:
    """One timing subprocess with the packages of ``src`` first on the path."""
    path = [str(p) for p in sorted(src.iterdir()) if p.is_dir()]
    env = dict(os.environ, PYTHONPATH=':'.join(path), ROS_AUTOMATIC_DISCOVERY_RANGE='OFF')
    proc = subprocess.run([sys.executable, '-c', TIMING, str(CALLS)], env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f'timing in {src} failed:\n{proc.stderr[-2000:]}')
    return json.loads(proc.stdout.strip().splitlines()[-1])


def graph_steps_per_s(src: Path) -> float:
    """Lockstep steps/s of the composed graph of ``src`` (samples / wall of its simulator)."""
    path = [str(p) for p in sorted(src.iterdir()) if p.is_dir()]
    env = dict(os.environ, PYTHONPATH=':'.join(path), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    cmd = [sys.executable, '-m', 'twsbr_bringup.container', 'sim', 'observer', 'reference',
           'controller', '--ros-args', '-p', 'use_sim_time:=true',
           '-p', 'scenario:=paper_scenario_1', '-p', f'twsbr_sim:duration:={GRAPH_S}',
           '-p', 'twsbr_sim:wait_for_monitor:=false', '-p', 'twsbr_sim:exit_at_end:=true']
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180)
    m = STEPS_RE.search(proc.stderr)
    if proc.returncode != 0 or m is None:
        raise RuntimeError(f'composed graph of {src} failed:\n{proc.stderr[-2000:]}')
    return int(m.group(1)) / float(m.group(2))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('--before', required=True, help='git revision of the "before" tree')
    parser.add_argument('--json', type=Path, metavar='FILE', help='write the figures to FILE')
    parser.add_argument('--graph', action='store_true',
                        help='also the lockstep steps/s of the composed graph of each tree')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='twsbr-hot-path-') as tmp:
        trees = {'before': extract(args.before, Path(tmp)), 'after': ROOT / 'src'}
        best: dict[str, dict[str, float]] = {'before': {}, 'after': {}}
        for _ in range(ROUNDS):
            for label, src in trees.items():
                for name, us in timings(src).items():
                    best[label][name] = min(us, best[label].get(name, us))
                if args.graph:
                    rate = graph_steps_per_s(src)
                    runs = best[label].setdefault('graph_runs', [])
                    runs.append(round(rate, 1))
    print(f'per call [us], best of {ROUNDS} alternating rounds; before = {args.before}')
    print(f'  {"piece":<18} {"before":>8} {"after":>8} {"ratio":>6}')
    for name in (n for n in best['after'] if n != 'graph_runs'):
        b, a = best['before'][name], best['after'][name]
        print(f'  {name:<18} {b:>8.2f} {a:>8.2f} {b / a:>6.2f}')
    if args.graph:
        b, a = (max(best[k]['graph_runs']) for k in ('before', 'after'))
        print(f'composed lockstep steps/s (best of {ROUNDS}): before {b:.0f} '
              f'{best["before"]["graph_runs"]}, after {a:.0f} {best["after"]["graph_runs"]}, '
              f'after / before {a / b:.2f}')
    if args.json is not None:
        load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
        args.json.write_text(json.dumps({'before_rev': args.before, 'rounds': ROUNDS,
                                         'load_average': load, **best}, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
