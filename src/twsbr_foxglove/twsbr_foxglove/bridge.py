"""``twsbr-foxglove``: the running graph in Foxglove (WebSocket) and RViz (MarkerArray).

::

    twsbr-foxglove                         # ws://127.0.0.1:8765, beside a running graph
    twsbr-foxglove --host 0.0.0.0 --port 8765 --scene-rate 30
    ros2 run twsbr_foxglove foxglove_bridge --ros-args -r __ns:=/robot1

Subscribes to the graph's topics (``ground_truth/state``, ``ground_truth/slope``,
``estimated_state``, ``estimated_slope``, ``reference``, ``control_effort``; relative, so
namespaces and remapping work) and serves, through foxglove-sdk's WebSocket server:

* the plottable channels of :mod:`.channels` (pitch, pitch estimate, x, x_r, slope, slope
  estimate, torques): one message per ROS message, i.e. at the control rate, with the sample
  stamp as log time;
* ``/scene`` (``foxglove.SceneUpdate``, :mod:`.scene`) and ``/tf`` (world -> base_footprint)
  at ``--scene-rate`` Hz of sample time (0: every sample), each drawn from the inputs of one
  sample (paired by stamp, :class:`~.scene.LiveScene`);

and publishes the same scene as ``visualization_msgs/MarkerArray`` on ``robot_markers`` for
RViz and bags. On a robot without ground truth, remap ``ground_truth/state:=measured_positions``
(the same JointState layout) to draw the measured pose.

QoS: the graph's data QoS (reliable, volatile, keep-last 1000). Keep-last on both sides means
a slow or stopped viewer never blocks a publisher: the writer overwrites its oldest sample
instead of waiting for the viewer's acknowledgement, and the viewer's own queue drops its
oldest. On another machine than the robot, ``--best-effort`` (``twsbr_common.qos.MONITOR_QOS``):
a reliable viewer that falls behind is repaired by the robot's writers, in the robot's
processes; a best-effort one never is (README, "Deploying on a robot"). Foxglove clients that
fall behind lose their oldest messages in the server's per-client queue; logging never waits
for them.

Bad messages are rejected, counted and warned about (throttled), as in the other nodes; the
counts go to ``/diagnostics``. Errors at start (port in use, bad host) are one line on stderr
and exit status 2; SIGINT / SIGTERM stop it cleanly (exit 0) with a one-line summary of what
was sent.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import foxglove
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from twsbr_common import topics
from twsbr_common.health import NodeHealth
from twsbr_common.params import declare_parameters
from twsbr_common.qos import DATA_QOS, MONITOR_QOS
from twsbr_common.runtime import run_node, stamp_ns
from twsbr_core.params import RobotParameters
from twsbr_core.safety import EFFORT_LIMIT, POSITION_LIMITS, SLOPE_LIMIT, RejectedInput, VectorCheck

from . import channels
from .foxglove_out import FoxgloveOutput, ServerError, start_server
from .markers import marker_array
from .scene import Geometry, LiveScene, Scene

PROG = 'twsbr-foxglove'
DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
DEFAULT_SCENE_RATE_HZ = 50.0
EXIT_USAGE = 2
#: robot_markers: RViz's default (reliable); 2 s at the default scene rate for a recorder.
MARKER_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
)


#: The tunables this node uses (twsbr_core.tunables): its ROS parameters.
PARAMETERS = ('diagnostics_period',)


class FoxgloveBridge(Node):
    """Graph topics -> :class:`~.foxglove_out.FoxgloveOutput` and ``robot_markers``."""

    def __init__(self, output: FoxgloveOutput, scene: LiveScene, best_effort: bool = False
                 ) -> None:
        super().__init__('twsbr_foxglove')
        declare_parameters(self, PARAMETERS)
        self.output = output
        self.live = scene
        self.health = NodeHealth(self)
        coords = topics.COORDINATES
        self._state_check = self.health.input(
            topics.GROUND_TRUTH_STATE, VectorCheck(coords, 3, POSITION_LIMITS))
        self._slope_check = self.health.input(
            topics.GROUND_TRUTH_SLOPE, VectorCheck(topics.SLOPE, 1, (SLOPE_LIMIT,)))
        self._estimate_check = self.health.input(
            topics.ESTIMATED_STATE, VectorCheck(coords, 3, POSITION_LIMITS))
        self._slope_estimate_check = self.health.input(
            topics.ESTIMATED_SLOPE, VectorCheck(topics.SLOPE, 1, (SLOPE_LIMIT,)))
        self._reference_check = self.health.input(
            topics.REFERENCE, VectorCheck(coords, 3, POSITION_LIMITS))
        # control_effort names are [psi, delta, <wheel_joints>]: the wheel names are the
        # controller's parameter, so only the count and the values are checked.
        self._effort_check = self.health.input(
            topics.CONTROL_EFFORT, VectorCheck((), 4, (EFFORT_LIMIT,) * 4))
        sub = self.create_subscription
        qos = MONITOR_QOS if best_effort else DATA_QOS
        sub(JointState, topics.GROUND_TRUTH_STATE, self._on_state, qos)
        sub(JointState, topics.GROUND_TRUTH_SLOPE, self._on_slope, qos)
        sub(JointState, topics.ESTIMATED_STATE, self._on_estimate, qos)
        sub(JointState, topics.ESTIMATED_SLOPE, self._on_slope_estimate, qos)
        sub(JointTrajectory, topics.REFERENCE, self._on_reference, qos)
        sub(JointState, topics.CONTROL_EFFORT, self._on_effort, qos)
        self._markers = self.create_publisher(MarkerArray, channels.ROBOT_MARKERS, MARKER_QOS)
        self.markers_published = 0

    def _check(
        self, topic: str, check: VectorCheck, values: Sequence[float], names: Sequence[str] | None
    ) -> tuple[float, ...] | None:
        """The checked values, or None after counting and warning about the rejection."""
        try:
            return check.check(values, names)
        except RejectedInput as exc:
            self.health.rejected(topic, exc)
            return None

    def _on_state(self, msg: JointState) -> None:
        values = self._check(topics.GROUND_TRUTH_STATE, self._state_check, msg.position, msg.name)
        if values is None:
            return
        ns = stamp_ns(msg.header.stamp)
        x, psi, delta = values
        self.output.signal(channels.PITCH, ns, psi)
        self.output.signal(channels.X, ns, x)
        self._draw(self.live.on_state(ns, x, psi, delta))

    def _draw(self, scenes: list[Scene]) -> None:
        """Send the scenes that became complete to Foxglove and robot_markers."""
        for scene in scenes:
            self.output.scene(scene)
            if self._markers.get_subscription_count() > 0:
                self._markers.publish(marker_array(scene))
                self.markers_published += 1

    def _on_slope(self, msg: JointState) -> None:
        values = self._check(topics.GROUND_TRUTH_SLOPE, self._slope_check, msg.position, msg.name)
        if values is not None:
            ns = stamp_ns(msg.header.stamp)
            self.output.signal(channels.SLOPE, ns, values[0])
            self._draw(self.live.on_slope(ns, values[0]))

    def _on_estimate(self, msg: JointState) -> None:
        values = self._check(topics.ESTIMATED_STATE, self._estimate_check, msg.position, msg.name)
        if values is not None:
            ns = stamp_ns(msg.header.stamp)
            self.output.signal(channels.PITCH_ESTIMATE, ns, values[1])
            self._draw(self.live.on_estimate(ns, values[0], values[1]))

    def _on_slope_estimate(self, msg: JointState) -> None:
        values = self._check(
            topics.ESTIMATED_SLOPE, self._slope_estimate_check, msg.position, msg.name)
        if values is not None:
            ns = stamp_ns(msg.header.stamp)
            self.output.signal(channels.SLOPE_ESTIMATE, ns, values[0])
            self._draw(self.live.on_slope_estimate(ns, values[0]))

    def _on_reference(self, msg: JointTrajectory) -> None:
        check = self._reference_check
        if len(msg.points) != 1:
            exc = check.reject('length', f'expected 1 trajectory point, got {len(msg.points)}')
            self.health.rejected(topics.REFERENCE, exc)
            return
        values = self._check(topics.REFERENCE, check, msg.points[0].positions, msg.joint_names)
        if values is not None:
            ns = stamp_ns(msg.header.stamp)
            self.output.signal(channels.X_REFERENCE, ns, values[0])
            self._draw(self.live.on_reference(ns, values[0]))

    def _on_effort(self, msg: JointState) -> None:
        values = self._check(topics.CONTROL_EFFORT, self._effort_check, msg.effort, None)
        if values is not None:
            c_psi, c_delta, c_left, c_right = values
            self.output.signal(
                channels.TORQUES, stamp_ns(msg.header.stamp), c_left, c_right, c_psi, c_delta)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Bridge the twsbr graph to Foxglove (WebSocket server: the robot in 3D '
        'and the main signals) and publish the same scene as visualization_msgs/MarkerArray '
        'on robot_markers for RViz.',
        epilog='Open Foxglove, "Open connection" -> Foxglove WebSocket -> ws://HOST:PORT, and '
        'import share/twsbr_foxglove/layout.json. Stop with Ctrl-C or SIGTERM.',
    )
    parser.add_argument('--host', default=DEFAULT_HOST,
                        help='address to listen on (default: %(default)s, this machine only; '
                        '0.0.0.0 opens it to the network)')
    parser.add_argument('--port', type=int, default=DEFAULT_PORT,
                        help='TCP port (default: %(default)s; 0 = any free port)')
    parser.add_argument('--scene-rate', type=float, default=DEFAULT_SCENE_RATE_HZ, metavar='HZ',
                        help='3D scene updates per second of sample time (default: '
                        '%(default)s; 0 = every sample)')
    parser.add_argument('--best-effort', action='store_true',
                        help='subscribe best effort (from another machine than the robot: '
                        'never makes the robot repair what this viewer missed)')
    return parser


def layout_path() -> str:
    """Installed ``share/twsbr_foxglove/layout.json`` (or the source copy)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return str(Path(get_package_share_directory('twsbr_foxglove')) / 'layout.json')
    except Exception:  # no ament index on AMENT_PREFIX_PATH (e.g. .venv/bin/... run directly)
        pass
    installed = Path(sys.prefix) / 'share' / 'twsbr_foxglove' / 'layout.json'
    return str(installed if installed.is_file() else Path(__file__).resolve().parents[1] /
               'layout.json')


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-foxglove`` (and ``foxglove_bridge``); returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(remove_ros_args([PROG, *argv])[1:])

    def usage(text: str) -> int:
        print(f'{PROG}: error: {text}', file=sys.stderr)
        return EXIT_USAGE

    if not 0 <= args.port <= 65535:
        return usage(f'--port must be 0..65535, got {args.port}')
    if not (math.isfinite(args.scene_rate) and args.scene_rate >= 0):
        return usage(f'--scene-rate must be >= 0 Hz, got {args.scene_rate}')
    period_ns = round(1e9 / args.scene_rate) if args.scene_rate > 0 else 0

    foxglove.set_log_level('WARN')
    context = foxglove.Context()
    output = FoxgloveOutput(context)
    try:
        server = start_server(args.host, args.port, context)
    except ServerError as exc:
        return usage(str(exc))
    nodes: list[FoxgloveBridge] = []

    def factory() -> FoxgloveBridge:
        node = FoxgloveBridge(output, LiveScene(Geometry.from_params(RobotParameters()),
                                                period_ns), args.best_effort)
        nodes.append(node)
        # Printed once the node is up and SIGINT/SIGTERM are handled (tests wait for it).
        print(f'{PROG}: serving ws://{args.host}:{server.port} (Foxglove WebSocket); '
              f'markers on {node.resolve_topic_name(channels.ROBOT_MARKERS)}; '
              f'layout {layout_path()}', file=sys.stderr, flush=True)
        return node

    try:
        status = run_node(factory, PROG, [PROG, *argv])
    finally:
        server.stop()
    if nodes:
        sent = ', '.join(f'{topic} {n}' for topic, n in output.logged.items())
        print(f'{PROG}: stopped; messages sent: {sent}; '
              f'{channels.ROBOT_MARKERS} {nodes[0].markers_published}', file=sys.stderr)
    return status


if __name__ == '__main__':
    raise SystemExit(main())
