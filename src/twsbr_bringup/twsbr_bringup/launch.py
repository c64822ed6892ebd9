"""``twsbr-launch``: run the four nodes as processes, record the run, write CSV + metrics.

::

    twsbr-launch --scenario paper_scenario_1 --mode lockstep --duration 25 --out runs/demo

starts ``twsbr_sim``, ``twsbr_observer``, ``twsbr_reference`` and ``twsbr_controller``
(``python -m <package>.<module> --ros-args -p ...``, with ``use_sim_time`` in lockstep) in
an environment from :func:`~twsbr_common.executors.default_ros_env` (LOCALHOST discovery
unless the user chose otherwise), and an in-process monitor node that subscribes to every
topic of the graph (serialized messages, filed by stamp and decoded after the run) and
assembles one row per sample stamp in the columns of :data:`twsbr_core.loop.COLUMNS`. The
simulator waits for the monitor before step 0 (``wait_for_monitor``), so every sample is
recorded. When the simulator exits (end of the
scenario or a fall) the other nodes are stopped (SIGINT, then SIGTERM / SIGKILL after
timeouts) and ``DIR/timeseries.csv``, ``DIR/metrics.json`` and ``DIR/figures/*.png`` are
written with the offline simulator's writers (:mod:`twsbr_offline.io`,
:mod:`twsbr_offline.figures`); the verdict line (:func:`twsbr_offline.metrics.run_verdict`) goes
to stderr. SIGINT / SIGTERM to the launcher are forwarded. When the monitor lacks samples (rows
without ground truth, or incomplete ones) the metrics are still written, with a warning that
says how many. With ``--record`` a ``twsbr-record`` process writes ``DIR/bag``; afterwards the
bag is compared with the monitor, topic by topic and stamp by stamp, and a bag that lacks
samples the monitor has fails the run with one line naming the topics and counts.

``--composed`` runs the four nodes in the launcher's own process instead
(:func:`twsbr_bringup.container.compose`, as ``twsbr-container`` does), in the monitor's
context and executor (one EventsExecutor), with the same parameters. The monitor's callbacks
then run in the order the messages arrived, between the graph's, so it cannot fall behind and
lose samples however fast the graph runs; with ``--record`` the bag recorder joins them
(:class:`twsbr_bringup.container.BagRecorder`) for the same reason.

Exit status: 0 on a completed run (a fall is a completed run: see ``metrics.json``), 1 when
a node died or exited early, or the recorder lost messages, 2 on a bad configuration,
130 / 143 when interrupted.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty
from trajectory_msgs.msg import JointTrajectory

from twsbr_bringup.container import GRAPH, BagRecorder, compose
from twsbr_bringup.processes import SIGINT_TIMEOUT_S, exited_early, stop_processes
from twsbr_common import intraprocess, topics
from twsbr_common.cdr import cdr_stamp_ns
from twsbr_common.executors import check_environment, default_ros_env, make_executor
from twsbr_common.params import node_parameters, process_commands
from twsbr_common.qos import RECORDING_QOS
from twsbr_common.runtime import (
    CONFIG_ERRORS,
    LATCHED_QOS,
    one_line,
    spin_until,
    stamp_ns,
)
from twsbr_common.series import SERIES_TOPICS, SeriesBuilder, row_values
from twsbr_core.params import ConfigError
from twsbr_core.scenario import load_scenario
from twsbr_core.timebase import ns_from_time, period_ns
from twsbr_core.tunables import TUNABLES, add_flags, flag, flag_values, tunable
from twsbr_offline.cli import _error as report_error
from twsbr_offline.cli import (
    _Parser,
    add_plant_flag,
    parse_command_line,
    scenario_block,
)
from twsbr_offline.figures import write_figures
from twsbr_offline.io import write_json_atomic, write_timeseries_csv
from twsbr_offline.metrics import compute_metrics, run_verdict

#: Node processes: (name, module ``<package>.<executable>``; see :func:`node_executable`).
NODES = (
    ('sim', 'twsbr_sim.sim_node'),
    ('observer', 'twsbr_observer.observer_node'),
    ('reference', 'twsbr_reference.reference_node'),
    ('controller', 'twsbr_controller.controller_node'),
)
#: Seconds to wait for the monitor to receive the last samples after the simulator exits.
DRAIN_TIMEOUT_S = 3.0

PROG = 'twsbr-launch'
EXIT_NODE_FAILED = 1
EXIT_CONFIG = 2

#: The bit of each monitored topic in a row's mask, in the order of
#: :data:`twsbr_common.series.SERIES_TOPICS`; a complete row has them all.
TOPIC_BITS = tuple((topic, 1 << i) for i, topic in enumerate(SERIES_TOPICS))
ALL_TOPICS = (1 << len(TOPIC_BITS)) - 1
_GT = dict(TOPIC_BITS)[topics.GROUND_TRUTH_STATE]
#: The message class of each monitored topic, from its type in
#: :data:`twsbr_common.series.SERIES_TOPICS` (a type added there must be added here).
MONITORED_TYPES = {
    topic: {'sensor_msgs/msg/JointState': JointState,
            'trajectory_msgs/msg/JointTrajectory': JointTrajectory}[type_name]
    for topic, (type_name, _first, _extract) in SERIES_TOPICS.items()
}


#: twsbr-record's handshake topic when the launcher records a bag; the monitor relays it.
BAG_READY = 'recorder_ready/bag'


#: Seconds the recorder gets to drain and close its bag after SIGINT (it may lag the graph).
RECORDER_STOP_TIMEOUT_S = 30.0


def record_command(out: Path, lockstep: bool = False) -> list[str]:
    """The ``twsbr-record`` process that writes ``out/bag`` (MCAP) during a launch.

    In lockstep it also audits the sample stamps (``--check-stamps``): every sample topic
    has one message per sample, so a stamp one topic lacks is a lost message.
    """
    return [sys.executable, '-m', 'twsbr_tools.record', '-o', str(out / 'bag'),
            '--ready-topic', BAG_READY, *(['--check-stamps'] if lockstep else [])]


class Monitor(Node):
    """Records every topic of the graph into rows keyed by stamp (integer ns).

    Off the graph's critical path: it subscribes to the serialized messages (``raw``), files
    each by its header stamp (:func:`~twsbr_common.cdr.cdr_stamp_ns`) and decodes them
    with the ROS type support only when :meth:`series` is asked for, after the run; into the
    rows of :class:`~twsbr_common.series.SeriesBuilder`, as a bag's are (``twsbr-report``).

    With ``wait_for_bag`` it signals ``recorder_ready`` only once the bag recorder has also
    seen all of sample 0, so neither misses the start.
    """

    def __init__(self, context: Context, wait_for_bag: bool = False) -> None:
        super().__init__('twsbr_monitor', context=context)
        self._own_ready = False
        self._bag_ready = not wait_for_bag
        if wait_for_bag:
            self.create_subscription(Empty, BAG_READY, self._on_bag_ready, LATCHED_QOS)
        #: topic -> {stamp [ns]: serialized message}
        self.messages: dict[str, dict[int, bytes]] = {topic: {} for topic, _ in TOPIC_BITS}
        #: topic -> {stamp [ns]: row values}, of the messages handed over in the process
        self.values: dict[str, dict[int, tuple[float, ...] | None]] = {
            t: {} for t, _ in TOPIC_BITS}
        self.masks: dict[int, int] = {}
        self.first_wall: float | None = None
        self.last_wall: float | None = None
        for topic, bit in TOPIC_BITS:
            # Deep: its Python thread may fall far behind a lockstep graph, and what overflows a
            # keep-last reader history is lost without a trace.
            self.create_subscription(
                MONITORED_TYPES[topic], topic, self._receiver(topic, bit), RECORDING_QOS,
                raw=True)
        self._ready_sent = False
        self._ready_pub = self.create_publisher(Empty, topics.RECORDER_READY, LATCHED_QOS)

    def _receiver(self, topic: str, bit: int) -> Callable[[bytes], None]:
        """The callback of ``topic``'s raw subscription: file the message, mark its sample."""
        messages, values, masks = self.messages[topic], self.values[topic], self.masks
        ground_truth = bit == _GT

        def receive(data: bytes) -> None:
            ns = cdr_stamp_ns(data)
            if ns is None:  # not CDR (no rmw delivers that): the sample is reported missing
                return
            messages[ns] = data
            mark(ns)

        def receive_message(msg: Any) -> None:
            # Handed over in the process (twsbr_common.intraprocess): its row values copied
            # now, as the publisher refills the object for its next sample. A tuple of floats,
            # which the garbage collector stops tracking, as it never tracks the bytes of the
            # serialized path: a run's thousands of lists made every full collection slower.
            ns = stamp_ns(msg.header.stamp)
            row = row_values(topic, msg)
            values[ns] = None if row is None else tuple(row)
            mark(ns)

        def mark(ns: int) -> None:
            mask = masks.get(ns, 0) | bit
            masks[ns] = mask
            if ground_truth:
                now = time.monotonic()
                if self.first_wall is None:
                    self.first_wall = now
                self.last_wall = now
            if ns == 0 and mask == ALL_TOPICS and not self._own_ready:
                self._own_ready = True
                self._maybe_ready()

        receive.local_callback = receive_message  # type: ignore[attr-defined]
        return receive

    def _on_bag_ready(self, msg: Empty) -> None:
        self._bag_ready = True
        self._maybe_ready()

    def _maybe_ready(self) -> None:
        if self._own_ready and self._bag_ready and not self._ready_sent:
            self._ready_sent = True
            self._ready_pub.publish(Empty())

    # ------------------------------------------------------------------------------------
    def complete(self) -> bool:
        """Whether every recorded sample has all its topics (the last one included)."""
        masks = list(self.masks.values())
        return bool(masks) and all(m == ALL_TOPICS for m in masks)

    def stamps(self) -> dict[str, set[int]]:
        """Absolute topic name -> the sample stamps [ns] received on it."""
        masks = list(self.masks.items())
        return {'/' + topic: {ns for ns, m in masks if m & bit} for topic, bit in TOPIC_BITS}

    def series(self) -> dict[str, np.ndarray]:
        """Columns of the rows that have ground truth, in stamp order (decoded now)."""
        builder = SeriesBuilder()
        for topic, by_stamp in self.messages.items():
            msg_type = MONITORED_TYPES[topic]
            for data in list(by_stamp.values()):
                builder.add(topic, deserialize_message(data, msg_type))
        for topic, by_stamp in self.values.items():
            for ns, values in list(by_stamp.items()):
                builder.add_values(topic, ns, values)
        return builder.series()


#: Parameters the launcher sets itself (no flags): the simulator waits for the monitor and
#: exits at the end; ``scenario`` and ``mode`` are flags, given to every node that takes them.
LAUNCHER_SETS = ('wait_for_monitor', 'exit_at_end')


def flag_names() -> list[str]:
    """The tunables ``twsbr-launch`` takes as flags: every one its nodes declare, in the
    table's order, except :data:`LAUNCHER_SETS`."""
    used = {name for names in node_parameters(NODES).values() for name in names}
    first = ['scenario', 'mode']
    return first + [n for n in TUNABLES if n in used and n not in (*LAUNCHER_SETS, *first)]


def scenario_path(scenario: str) -> str:
    """A scenario file as an absolute path (the nodes may run elsewhere); a name unchanged."""
    if Path(scenario).suffix in ('.yaml', '.yml') or Path(scenario).exists():
        return str(Path(scenario).resolve())
    return scenario


def launch_values(args: argparse.Namespace) -> dict[str, Any]:
    """Every tunable the parsed launcher arguments set (``--plant`` expanded), plus the
    launcher's own: ``scenario`` (a file as an absolute path), ``mode``,
    ``wait_for_monitor`` and ``exit_at_end``.

    Works on any namespace (tests build their own): a missing attribute is unset.

    Raises:
        ConfigError: ``--plant`` together with --plant-model or --control-model.
    """
    values = flag_values(args, [n for n in TUNABLES if n not in ('scenario', 'mode')])
    plant = _model_plant(getattr(args, 'plant', None))
    if plant is not None:
        clash = [n for n in ('plant.model', 'control.model') if n in values]
        if clash:
            raise ConfigError(f'--plant sets plant.model and control.model: not with '
                              f'{flag(clash[0])}')
        values['plant.model'] = values['control.model'] = plant
    scenario = getattr(args, 'scenario', None) or tunable('scenario').default
    values['scenario'] = scenario_path(scenario)
    values['mode'] = getattr(args, 'mode', None) or tunable('mode').default
    values.update(wait_for_monitor=True, exit_at_end=True)
    return values


def node_commands(args: argparse.Namespace) -> dict[str, list[str]]:
    """Command line of each node process for the parsed launcher arguments."""
    return process_commands(NODES, launch_values(args))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG, description='Run the twsbr ROS 2 graph on a scenario and record it.'
    )
    add_plant_flag(parser, choices=('mujoco',))
    parser.add_argument('--composed', action='store_true',
                        help="run the four nodes in the launcher's process, one executor "
                             'with the monitor (and the --record recorder), instead of four '
                             'processes')
    parser.add_argument('--record', action='store_true',
                        help='also record a rosbag2 bag (MCAP) into OUT/bag with twsbr-record')
    parser.add_argument('--no-figures', action='store_true', help='skip DIR/figures/*.png')
    parser.add_argument('--timeout', type=float, default=0.0,
                        help='abort after this many wall seconds (0 = none)')
    parser.add_argument('--out', type=Path, help='output directory (required)')
    group = parser.add_argument_group(
        'parameters', "Each sets the ROS parameter of that name on every node that declares it "
        "(flag = the name with '.' and '_' as '-'; unset: the node's default or the "
        "scenario's value). See the README's parameter tables.",
    )
    add_flags(group, flag_names())
    return parser


class _Stop:
    """Signal latch: the first SIGINT / SIGTERM asks the main loop to stop."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum


def _model_plant(plant: str | None) -> str | None:
    """The model-plant preset (the MuJoCo plant keeps the scenario's internal model)."""
    return plant if plant in ('physical', 'paper') else None


def graph_commands(args: argparse.Namespace) -> dict[str, list[str]]:
    """Node processes of the chosen plant: the model simulator (four processes, or with
    ``--composed``: none, they run in the launcher), or MuJoCo + adapter."""
    if getattr(args, 'composed', False):
        return {}  # in the launcher's process: see main()
    if args.plant == 'mujoco':
        from twsbr_mujoco.graph import graph_commands as mujoco_commands  # optional package

        return mujoco_commands(launch_values(args))
    return node_commands(args)


def missing_samples(monitor: Monitor, period: int, end_ns: int | None) -> str | None:
    """A warning when the monitor lacks samples of the grid 0, period, ... (None: complete).

    The grid ends at the last stamp received, or at ``end_ns`` (the scenario's end, for a
    run that completed) if that is later.
    """
    masks = dict(monitor.masks)
    if not masks:
        return None
    last = max(max(masks), end_ns or 0)
    expected = last // period + 1
    rows = sum(1 for m in masks.values() if m & _GT)
    incomplete = sum(1 for m in masks.values() if m & _GT and m != ALL_TOPICS)
    if rows == expected and not incomplete:
        return None
    short = [f'{topic} {len(s)}' for topic, s in monitor.stamps().items() if len(s) < expected]
    return (f'metrics from {rows} of {expected} samples ({expected - rows} without ground '
            f'truth, {incomplete} more incomplete; received: {", ".join(short)})')


def bag_disagreement(bag: Path, monitor: Monitor) -> str | None:
    """One line naming the topics on which the bag lacks samples the monitor has (None: same)."""
    from twsbr_tools.loss import bag_stamps, compare_stamps

    expected = monitor.stamps()
    try:
        got = bag_stamps(bag, expected)
    except Exception as exc:
        return f'cannot read the bag {bag}: {" ".join(f"{type(exc).__name__}: {exc}".split())}'
    short = compare_stamps(expected, got)
    if not short:
        return None
    return (f'the bag {bag} lost messages the run\'s time series has: '
            + ', '.join(str(s) for s in short))


def _sim_status(procs: dict[str, subprocess.Popen[bytes]], composed: list[Node]) -> int | None:
    """The simulator's exit status (process, or composed node's ``done``), None while it runs."""
    if composed:
        done: Future = composed[0].done
        return int(done.result()) if done.done() else None
    return procs['sim'].poll()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-launch``; returns the exit status."""
    args = parse_command_line(build_parser(), argv, PROG)
    if isinstance(args, int):
        return args
    if args.out is None:
        return report_error('--out DIR is required', PROG)
    if args.composed and args.plant == 'mujoco':
        return report_error('--composed composes the model simulator: not with --plant mujoco',
                            PROG)
    if args.plant == 'mujoco' and importlib.util.find_spec('twsbr_mujoco') is None:
        return report_error('--plant mujoco needs the twsbr_mujoco package', PROG)
    if args.record and importlib.util.find_spec('twsbr_tools') is None:
        return report_error('--record needs the twsbr_tools package', PROG)
    try:
        check_environment()
        values = launch_values(args)
        scenario = load_scenario(values['scenario'],
                                 {n: v for n, v in values.items() if tunable(n).in_scenario})
        commands = graph_commands(args)  # every value is declared by some node
    except ConfigError as exc:
        return report_error(str(exc), PROG)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    if args.record and (out / 'bag').exists():
        shutil.rmtree(out / 'bag')  # a new run replaces the old bag, like the other outputs
    env = default_ros_env()

    stop = _Stop()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    monitor = Monitor(context, wait_for_bag=args.record)
    executor = make_executor(context)
    executor.add_node(monitor)
    composed: list[Node] = []
    bag: BagRecorder | None = None
    if args.composed:
        try:
            composed = compose(context, GRAPH, values)
        except CONFIG_ERRORS as exc:
            monitor.destroy_node()
            context.try_shutdown()
            for s, handler in previous.items():
                signal.signal(s, handler)
            return report_error(one_line(exc), PROG)
        intraprocess.connect([*composed, monitor], executor)
        for node in composed:
            executor.add_node(node)
        if args.record:
            bag = BagRecorder(context, out / 'bag', BAG_READY, values['mode'] == 'lockstep')
            executor.add_node(bag.node)
    stopped = Future()
    spinner = threading.Thread(
        target=spin_until, args=(executor, stopped, context), name='twsbr-monitor',
        daemon=True,
    )
    spinner.start()

    procs: dict[str, subprocess.Popen[bytes]] = {}
    status = 0
    wall_start = time.monotonic()
    recorder: dict[str, subprocess.Popen[bytes]] = {}
    try:
        if args.record and bag is None:
            recorder['record'] = subprocess.Popen(
                record_command(out, values['mode'] == 'lockstep'), env=env, start_new_session=True
            )
        for name, cmd in commands.items():
            program = cmd[: cmd.index('--ros-args')] if '--ros-args' in cmd else cmd
            print(f'{PROG}: {name}: {" ".join(program)}', file=sys.stderr)
            procs[name] = subprocess.Popen(cmd, env=env, start_new_session=True)
        while True:
            if stop.signum is not None:
                print(f'twsbr-launch: signal {stop.signum}; stopping', file=sys.stderr)
                status = 128 + stop.signum
                break
            sim_code = _sim_status(procs, composed)
            if sim_code is not None:
                if sim_code != 0:
                    print(f'twsbr-launch: sim exited with status {sim_code}', file=sys.stderr)
                    status = EXIT_NODE_FAILED
                break
            dead = exited_early({**procs, **recorder})
            if dead:
                print(f'twsbr-launch: node(s) exited early: {dead}', file=sys.stderr)
                status = EXIT_NODE_FAILED
                break
            if args.timeout and time.monotonic() - wall_start > args.timeout:
                print(f'twsbr-launch: timeout after {args.timeout:g} s', file=sys.stderr)
                status = EXIT_NODE_FAILED
                break
            time.sleep(0.02)
        if status == 0:
            deadline = time.monotonic() + DRAIN_TIMEOUT_S
            while not monitor.complete() and time.monotonic() < deadline:
                time.sleep(0.01)
    finally:
        hung = {name for name, code in stop_processes(procs).items() if code is None}
        # Last: it closes the bag after the nodes have stopped (each waits until its
        # subscribers acknowledged what it published), with time to catch up.
        hung |= {name for name, code in stop_processes(recorder, RECORDER_STOP_TIMEOUT_S).items()
                 if code is None}
        stopped.set_result(None)
        spinner.join(timeout=5.0)
        lost = bag.close() if bag is not None else None
        if lost is not None:
            print(f'twsbr-launch: {lost}', file=sys.stderr)
            status = status or EXIT_NODE_FAILED
        for node in composed:
            node.destroy_node()
        context.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    # Every process that failed is named, also after another failure ended the run.
    for name, p in {**procs, **recorder}.items():
        if name in hung:
            limit = RECORDER_STOP_TIMEOUT_S if name in recorder else SIGINT_TIMEOUT_S
            print(f'twsbr-launch: {name} did not exit within {limit:g} s of SIGINT (hung at '
                  f'exit; stopped with status {p.returncode})', file=sys.stderr)
            status = status or EXIT_NODE_FAILED
        elif p.returncode not in (0, None):
            print(f'twsbr-launch: {name} exited with status {p.returncode}', file=sys.stderr)
            status = status or EXIT_NODE_FAILED

    series = monitor.series()
    n = len(series['t'])
    wall = (monitor.last_wall - monitor.first_wall) if monitor.first_wall is not None else None
    write_timeseries_csv(out / 'timeseries.csv', series)
    if n == 0:
        print('twsbr-launch: no samples recorded', file=sys.stderr)
        return status or EXIT_NODE_FAILED
    if args.record and (out / 'bag').is_dir():
        problem = bag_disagreement(out / 'bag', monitor)
        if problem:
            print(f'twsbr-launch: error: {problem}', file=sys.stderr)
            status = status or EXIT_NODE_FAILED
    metrics = compute_metrics(series, wall_seconds=wall)
    # A completed run without a fall lasts the whole scenario (the simulator's last sample).
    completed = status == 0 and not metrics['fell']
    gaps = missing_samples(monitor, period_ns(scenario.control_rate),
                           ns_from_time(scenario.duration) if completed else None)
    if gaps:
        print(f'twsbr-launch: warning: {gaps}', file=sys.stderr)
    metrics['scenario'] = scenario_block(scenario)
    metrics['mode'] = values['mode']
    metrics['samples'] = n
    metrics['steps_per_second'] = n / wall if wall else None
    write_json_atomic(out / 'metrics.json', metrics)
    print(json.dumps(metrics, indent=2))
    print(f'twsbr-launch: {run_verdict(series, metrics).summary()}', file=sys.stderr)
    if not args.no_figures:
        try:
            write_figures(series, out / 'figures', title=scenario.name)
        except Exception as exc:  # figures are a bonus: never fail the run on them
            print(f'twsbr-launch: figures failed: {exc}', file=sys.stderr)
    return status


if __name__ == '__main__':
    raise SystemExit(main())
