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

from collections.abc import MutableMapping
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Lockstep data path: nothing dropped.
DATA_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
)

#: Simulated clock: as deep as the data path. A sample a reader missed can only be resent
#: while it is still in the writer's keep-last history; at depth 10 that is 25 ms of a
#: lockstep run (400 steps/s), and a briefly descheduled recorder lost /clock samples.
CLOCK_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
)

#: Recorders (the launcher's monitor, twsbr-record): keep-last 20000, 20 s of a 1 kHz topic.
#: A DDS reader acknowledges a sample when it enters this history, not when Python takes it,
#: so a deep history lets a recorder starved of CPU fall behind a lockstep graph (which runs
#: as fast as it can) without losing samples; memory is only used while it lags.
RECORDING_DEPTH = 20000
RECORDING_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=RECORDING_DEPTH,
)

#: One-shot status messages (recorder_ready): late joiners get the last one.
LATCHED_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
)


#: Fast DDS XML profile of the twsbr processes: reliable writers heartbeat every 100 ms (see
#: the file). Fast DDS 2.x reads it from ``FASTRTPS_DEFAULT_PROFILES_FILE`` (3.x:
#: ``FASTDDS_DEFAULT_PROFILES_FILE``) when the process creates its first participant.
FASTDDS_PROFILES_FILE = Path(__file__).with_name('fastdds_profiles.xml')
FASTDDS_PROFILES_ENV = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def use_fastdds_profiles(environ: MutableMapping[str, str]) -> None:
    """Point Fast DDS at :data:`FASTDDS_PROFILES_FILE` unless a profiles file is chosen."""
    if not any(environ.get(name) for name in FASTDDS_PROFILES_ENV):
        for name in FASTDDS_PROFILES_ENV:
            environ[name] = str(FASTDDS_PROFILES_FILE)

#: Subscribers on another machine than the robot (the tools' ``--best-effort``): never
#: repaired, so never a cost to the robot's writers; the depth is the subscriber's own queue.
MONITOR_QOS = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
)
