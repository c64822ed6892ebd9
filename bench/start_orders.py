"""Every start order of the four real-time nodes: does the robot start on the loop's torque?

Run from the repository root (all 24 orders, 2 s apart: about 12 minutes)::

    flock /tmp/twsbr-rt.lock .venv/bin/python bench/start_orders.py [--gap 5] [--orders all]

For each order of ``sim``, ``observer``, ``reference``, ``controller`` the four nodes are
started as processes in real time (``twsbr-launch``'s command lines), each ``--gap`` seconds
after the previous one is visible in the ROS graph (the README's hand start is 5 s apart),
on paper_scenario_1's gains and disturbances from a 0.05 rad lean (on zero torque the robot
falls from it in about 0.6 s), for ``--duration`` seconds of plant time. A probe node in this
process, the simulator's recorder (``wait_for_monitor``), records what the plant integrated
(``ground_truth/effort``, one message per step) and the controller's command for sample 0
(``control_effort``), via :mod:`twsbr_testing.start_order` (the same helper as the fault
suite's start-order tests). One line per order:

* ``balanced`` / ``fell`` and max |psi| over the last second [rad];
* ``zero_torque_s``: plant time from t = 0 before the first non-zero applied torque (0: the
  first step already had torque) and ``zero_steps``: steps of the first second at zero;
* ``first_step_Nm`` and ``=cmd0``: the largest wheel torque of the first step [t_0, t_1] and
  whether it is the controller's command for sample 0;
* ``held``: every ground truth of sample 0 read the initial state (the plant was not
  integrated while waiting); ``sample0_xN``: how often sample 0 went out (the priming);
  ``waited``: wall seconds from the first sample 0 to the first integrated step.

Exit status 0 when every order balanced from the first step on, 1 otherwise. Every ROS
process uses ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_DOMAIN_ID`` from the
environment (else one reserved like ``bench/graph.py``'s) and a private ``ROS_LOG_DIR``.
Real time on a shared machine: hold ``/tmp/twsbr-rt.lock``, and compare runs from one sitting.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test' / 'support'))

def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('--gap', type=float, default=2.0,
                        help='seconds between a node appearing and the next start (%(default)s)')
    parser.add_argument('--duration', type=float, default=4.0,
                        help='plant seconds per run (%(default)s)')
    parser.add_argument('--orders', default='all',
                        help="'all' (24), 'representative' (the test suite's 5), or orders "
                             "like sim,observer,reference,controller separated by ';'")
    parser.add_argument('--logs', type=Path, help='keep the node logs here (default: a temp dir)')
    args = parser.parse_args(argv)
    from twsbr_testing.start_order import README_ORDER, all_orders, representative_orders

    if args.orders == 'all':
        orders = all_orders()
    elif args.orders == 'representative':
        orders = representative_orders()
    else:
        orders = [tuple(o.split(',')) for o in args.orders.split(';')]
        bad = [o for o in orders if sorted(o) != sorted(README_ORDER)]
        if bad:
            print(f'start_orders: not an order of {README_ORDER}: {bad}', file=sys.stderr)
            return 2

    from twsbr_testing.start_order import run_order

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from graph import ros_env_for_bench  # bench/graph.py

    log_root = args.logs or Path(tempfile.mkdtemp(prefix='twsbr-start-orders-'))
    env, lock_fd = ros_env_for_bench(log_root)
    domain = env['ROS_DOMAIN_ID']
    print(f'{platform.platform()}; cpu count {os.cpu_count()}; python '
          f'{platform.python_version()}; load average {os.getloadavg()[0]:.2f} (before)')
    print(f'{len(orders)} orders, gap {args.gap:g} s, {args.duration:g} s each, '
          f'ROS_DOMAIN_ID={domain}, logs in {log_root}', flush=True)
    t0 = time.monotonic()
    results = []
    try:
        for i, order in enumerate(orders):
            result = run_order(env, order, gap=args.gap, duration=args.duration,
                               log_dir=log_root / f'{i:02d}_{"-".join(order)}')
            results.append(result)
            codes = '' if set(result.returncodes.values()) == {0} else f' exit {result.returncodes}'
            print(f'{i + 1:2d} {result.line()}{codes}', flush=True)
    finally:
        if lock_fd is not None:
            os.close(lock_fd)
    ok = [r for r in results if r.balanced() and r.started_on_the_loop()]
    waited = [r.waited_s for r in results if r.waited_s == r.waited_s]
    print(f'\n{len(ok)} of {len(results)} orders balanced from the first step on under the '
          f'command for sample 0; fell: {sum(r.fell for r in results)}; zero-torque steps in '
          f'the first second: {sum(r.zero_steps_first_s for r in results)}; sample 0 sent '
          f'{min(r.sample0_published for r in results)}-'
          f'{max(r.sample0_published for r in results)} times; waited '
          f'{min(waited, default=0):.2f}-{max(waited, default=0):.2f} s; '
          f'{time.monotonic() - t0:.0f} s, load average {os.getloadavg()[0]:.2f} (after)')
    return 0 if len(ok) == len(results) else 1


if __name__ == '__main__':
    raise SystemExit(main())
