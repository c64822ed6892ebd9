"""Recorded lockstep runs: messages lost per run, and whether the tools said so (issue 15).

Run from the repository root (about 20 s per run on the shared 2-core VM)::

    .venv/bin/python bench/record_loss.py                 # 20 runs
    .venv/bin/python bench/record_loss.py --runs 5 --stall 1.5

Each run is ``twsbr-launch --scenario paper_scenario_1 --mode lockstep --duration 10 --record``
(2001 samples), one after the other. Afterwards the bag is checked independently of the
launcher's and the recorder's own checks (:func:`twsbr_tools.loss.lockstep_losses`): every
stamped sample topic must hold each of the 2001 sample stamps, ``/clock`` too, and
``wheel_effort_commands`` as many messages as ``control_effort``. One row per run: the
launcher's exit status, wall time, messages missing from the bag (in all and per topic), the
recorder's own "lost" total and whether the launcher failed with its "the bag lost messages"
line. A loss the tools did not report is a *silent* loss; the last line counts them.

``--stall S`` stops the recorder (SIGSTOP, as if it were descheduled on a loaded machine) for
S seconds at a random time of each run (seeded, ``--seed``): the cause of the losses in issue
15 made controllable. A stall longer than the writers' keep-last history (1000 samples: about
2.5-5 s of a lockstep run) must lose messages; the tools must then say so.

Every process uses ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ROS domain ID reserved
for this run (bench/graph.py's lock files, IDs 101-200). The machine's load average before
and after is printed with the table: other engineers' jobs share the CPUs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from graph import reserve_domain_id  # noqa: E402 - the bench scripts' shared domain locks

from twsbr_tools.loss import lockstep_losses  # noqa: E402

SCENARIO = 'paper_scenario_1'
DURATION_S = 10.0
STEP_NS = 5_000_000  # 200 Hz
SAMPLES = int(DURATION_S * 200) + 1
READY_LINE = 'published /recorder_ready/bag'


def _children(pid: int, needle: str) -> list[int]:
    out = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        for child in (task / 'children').read_text().split():
            cmdline = Path(f'/proc/{child}/cmdline').read_bytes().replace(b'\0', b' ')
            if needle.encode() in cmdline:
                out.append(int(child))
    return out


def one_run(out: Path, env: dict[str, str], stall: float, stall_at: float,
            python: str = sys.executable) -> dict:
    cmd = [python, '-m', 'twsbr_bringup.launch', '--scenario', SCENARIO, '--mode',
           'lockstep', '--duration', str(DURATION_S), '--record', '--no-figures',
           '--timeout', '180', '--out', str(out)]
    start = time.monotonic()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    lines: list[str] = []
    stalled: list[float] = []

    def stall_recorder() -> None:
        pids = _children(proc.pid, 'twsbr_tools.record')
        time.sleep(stall_at)
        for pid in pids:
            os.kill(pid, signal.SIGSTOP)
        t0 = time.monotonic()
        time.sleep(stall)
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGCONT)
        stalled.append(time.monotonic() - t0)

    threads = []
    assert proc.stderr is not None
    for line in proc.stderr:
        lines.append(line)
        if stall and READY_LINE in line and not threads:
            threads.append(threading.Thread(target=stall_recorder, daemon=True))
            threads[0].start()
    proc.wait()
    for t in threads:
        t.join()
    err = ''.join(lines)
    said = re.search(r'received messages written, (\d+) lost', err)
    try:
        lost = lockstep_losses(out / 'bag', SAMPLES, STEP_NS)
    except Exception as exc:  # no bag at all
        lost = {'(bag unreadable)': SAMPLES}
        print(f'  cannot read {out / "bag"}: {exc}', file=sys.stderr)
    return {
        'status': proc.returncode,
        'wall': time.monotonic() - start,
        'lost': lost,
        'recorder_lost': int(said.group(1)) if said else None,
        'launcher_said': 'twsbr-launch: error: the bag' in err,
        'stalled': stalled[0] if stalled else 0.0,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--runs', type=int, default=20)
    parser.add_argument('--stall', type=float, default=0.0, metavar='S',
                        help='SIGSTOP the recorder for S seconds once per run (default: none)')
    parser.add_argument('--seed', type=int, default=1, help='seed of the stall times')
    parser.add_argument('--out', type=Path, help='keep the runs here (default: a temp dir)')
    parser.add_argument('--python', default=sys.executable,
                        help='interpreter that runs twsbr-launch, e.g. another checkout\'s '
                        'venv for a before/after comparison (default: this one)')
    args = parser.parse_args(argv)

    domain, _lock = reserve_domain_id()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
               PYTHONUNBUFFERED='1')
    tmp = None
    if args.out is None:
        tmp = tempfile.TemporaryDirectory(prefix='twsbr-record-loss-')
        root = Path(tmp.name)
    else:
        root = args.out
        root.mkdir(parents=True, exist_ok=True)
    env.setdefault('ROS_LOG_DIR', str(root / 'ros_log'))
    rng = random.Random(args.seed)
    load_before = os.getloadavg()
    print(f'{args.runs} runs of {SCENARIO}, lockstep, {DURATION_S:g} s ({SAMPLES} samples), '
          f'--record; stall {args.stall:g} s; ROS_DOMAIN_ID={domain}; {args.python}')
    print(f'{"run":>3}  {"exit":>4}  {"wall s":>6}  {"stall s":>7}  {"lost":>5}  '
          f'{"recorder":>8}  {"launcher":>8}  per topic')
    rows = []
    for run in range(1, args.runs + 1):
        # The run starts ~0.1-3 s of sample time after the handshake: somewhere in the run.
        row = one_run(root / f'run{run:02d}', env, args.stall, rng.uniform(0.0, 3.0),
                      args.python)
        rows.append(row)
        total = sum(row['lost'].values())
        per_topic = ', '.join(f'{t} {n}' for t, n in sorted(row['lost'].items())) or '-'
        print(f'{run:>3}  {row["status"]:>4}  {row["wall"]:>6.1f}  {row["stalled"]:>7.2f}  '
              f'{total:>5}  {row["recorder_lost"]!s:>8}  '
              f'{"error" if row["launcher_said"] else "ok":>8}  {per_topic}', flush=True)
    lossy = [r for r in rows if r['lost']]
    silent = [r for r in lossy if r['status'] == 0 or not r['launcher_said']]
    false_alarms = [r for r in rows if not r['lost'] and (r['status'] != 0 or r['launcher_said'])]
    print(f'runs with messages missing from the bag: {len(lossy)} of {len(rows)} '
          f'({sum(sum(r["lost"].values()) for r in rows)} messages); silent losses (exit 0 or '
          f'no launcher error): {len(silent)}; false alarms: {len(false_alarms)}')
    print(f'load average before {load_before[0]:.1f}, after {os.getloadavg()[0]:.1f} '
          f'({os.cpu_count()} CPUs)')
    if tmp is not None:
        tmp.cleanup()
    return 1 if silent or false_alarms else 0


if __name__ == '__main__':
    raise SystemExit(main())
