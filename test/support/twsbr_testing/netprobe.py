"""Robot-side probe of the network bed: the loop's latency, the robot's pitch, its diagnostics.

Run inside the robot's namespace next to the four nodes::

    python -m twsbr_testing.netprobe --out probe.json

It records each ``measured_positions`` and each ``control_effort`` by header stamp, with the
DDS source timestamp of each: the publisher's reading of the system clock (``CLOCK_REALTIME``,
which every process of the machine shares) when it published. Latency of sample k =
publication of control_effort k - publication of measured_positions k: the measurement ->
torque path through observer, reference and controller, whenever the probe itself gets to
run. It also keeps
psi of ``ground_truth/state`` and every ``/diagnostics`` status (with its receipt time). It holds
subscriptions on the simulator's start-up barrier topics until the first measurement (so the
simulator, with ``wait_for_monitor``, starts only once the probe is matched and said
``recorder_ready``, on the loop's first command), prints
``first-sample <system clock ns>`` when the first measurement arrives, and writes everything as
JSON to ``--out`` on SIGINT / SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty
from trajectory_msgs.msg import JointTrajectory

from twsbr_common import topics
from twsbr_common.executors import make_executor
from twsbr_common.health import DIAGNOSTICS, DIAGNOSTICS_QOS, values_of
from twsbr_common.runtime import DATA_QOS, LATCHED_QOS, spin_until, stamp_ns


class NetProbe(Node):
    """Receipt times of measurements and commands by stamp; pitch; diagnostics."""

    def __init__(self) -> None:
        super().__init__('twsbr_net_probe')
        self.meas: dict[int, int] = {}  # stamp -> publication [ns, system clock]
        self.effort: dict[int, int] = {}
        self.psi: list[tuple[int, float]] = []  # (stamp ns, psi [rad])
        #: (receipt [ns, system clock], node, values) of every /diagnostics status.
        self.diagnostics: list[tuple[int, str, dict[str, str]]] = []
        self.first: int | None = None
        self._barrier = [
            self.create_subscription(msg_type, topic, lambda msg: None, DATA_QOS)
            for msg_type, topic in ((JointState, topics.ESTIMATED_STATE),
                                    (JointState, topics.ESTIMATED_SLOPE),
                                    (JointTrajectory, topics.REFERENCE))
        ]
        self.create_subscription(JointState, topics.MEASURED_POSITIONS, self._on_meas, DATA_QOS)
        self.create_subscription(JointState, topics.CONTROL_EFFORT, self._on_effort, DATA_QOS)
        self.create_subscription(JointState, topics.GROUND_TRUTH_STATE, self._on_truth, DATA_QOS)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diag, DIAGNOSTICS_QOS)
        # The simulator (``wait_for_monitor``) starts its real-time run only once a monitor
        # said recorder_ready: the probe says it on the first command, when the loop is closed.
        self._ready_pub = self.create_publisher(Empty, topics.RECORDER_READY, LATCHED_QOS)
        self._ready_sent = False

    def _on_meas(self, msg: JointState, info: dict[str, int]) -> None:
        self.meas.setdefault(stamp_ns(msg.header.stamp), info['source_timestamp'])
        if self.first is None:
            self.first = info['source_timestamp']
            print(f'first-sample {self.first}', flush=True)
            while self._barrier:
                self.destroy_subscription(self._barrier.pop())

    def _on_effort(self, msg: JointState, info: dict[str, int]) -> None:
        self.effort.setdefault(stamp_ns(msg.header.stamp), info['source_timestamp'])
        if not self._ready_sent:  # latched (transient local): once is enough
            self._ready_pub.publish(Empty())
            self._ready_sent = True

    def _on_truth(self, msg: JointState) -> None:
        self.psi.append((stamp_ns(msg.header.stamp), float(msg.position[1])))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        now = time.time_ns()
        for status in msg.status:
            self.diagnostics.append((now, status.name.rsplit('/', 1)[-1], values_of(status)))

    def result(self) -> dict[str, object]:
        return {
            # [stamp, publication of the measurement, publication of the command or None]
            'samples': sorted([k, t, self.effort.get(k)] for k, t in self.meas.items()),
            'psi': self.psi,
            'diagnostics': self.diagnostics,
        }


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('--out', type=Path, required=True)
    args = parser.parse_args()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda signum, frame: stop.set())
    node = NetProbe()
    # The classic executor: the EventsExecutor of the rclpy 7.1 wheels cannot pass the
    # message info (source timestamps) to a callback.
    executor = make_executor(kind='single')
    executor.add_node(node)
    spin_until(executor, Future(), node.context, stop.is_set)
    executor.shutdown(timeout_sec=1.0)
    args.out.write_text(json.dumps(node.result()))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
