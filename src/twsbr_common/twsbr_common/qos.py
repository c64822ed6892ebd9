"""QoS profiles of the twsbr topics.

Kept apart from :mod:`twsbr_common.runtime` so that tools (the recorder) import them without
the algorithms (twsbr_core, scipy, numba): a recorder must be up and handling signals fast.

Data path vs monitoring (README, "Deploying on a robot"; measured on the two-host bed of
``test/graph/test_network.py``):

* between the robot's nodes, :data:`DATA_QOS`: reliable, keep-last 1000. Keep-last means a
  writer never waits for a reader (it overwrites its oldest sample), so nothing can block a
  publish; reliable means lockstep loses nothing;
* a subscriber on another machine (recorder, echo, live view), :data:`MONITOR_QOS`: best
  effort. A reliable reader that falls behind (a slow or stopped process, a busy laptop, a
  link that drops) is repaired by the robot's writers, up to their 1000 samples per topic, in
  the robot's processes: on the bed that multiplied the loop's p99 several times over, with
  deadline misses (the README's table). A best-effort reader is never repaired, so the
  robot does nothing for it beyond the one send per sample; what it misses it counts
  (``twsbr-record`` reports it).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Lockstep data path: nothing dropped.
DATA_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
)

#: Simulated clock.
CLOCK_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
)

#: One-shot status messages (recorder_ready): late joiners get the last one.
LATCHED_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
)

#: Subscribers on another machine than the robot (the tools' ``--best-effort``): never
#: repaired, so never a cost to the robot's writers; the depth is the subscriber's own queue.
MONITOR_QOS = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
)
