"""Interop: a plain DDS participant (Cyclone DDS, no ROS) reads the simulator's measurements.

The sim node (rmw_fastrtps, LOCALHOST discovery) publishes ``measured_positions`` in realtime
mode; an independent Cyclone DDS participant, configured for unicast-only discovery on
127.0.0.1 in the same domain, subscribes to the mangled DDS topic ``rt/measured_positions``
with the ROS 2 DDS type name ``sensor_msgs::msg::dds_::JointState_`` and decodes it.
"""

import math
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

cyclonedds = pytest.importorskip('cyclonedds')
from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import float64, int32, sequence, uint32  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

RECEIVE_TIMEOUT_S = 30.0


CYCLONE_CONFIG = (
    '<CycloneDDS><Domain id="any"><General><Interfaces>'
    '<NetworkInterface address="127.0.0.1"/></Interfaces>'
    '<AllowMulticast>false</AllowMulticast></General>'
    '<Discovery><Peers><Peer address="127.0.0.1"/></Peers>'
    '<ParticipantIndex>auto</ParticipantIndex></Discovery></Domain></CycloneDDS>'
)


@dataclass
class Time(IdlStruct, typename='builtin_interfaces::msg::dds_::Time_'):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename='std_msgs::msg::dds_::Header_'):
    stamp: Time
    frame_id: str


@dataclass
class JointState(IdlStruct, typename='sensor_msgs::msg::dds_::JointState_'):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@pytest.mark.ros
def test_cyclone_reads_measured_positions(ros_env: dict[str, str], tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    domain_id = int(ros_env['ROS_DOMAIN_ID'])
    # Upright at rest, no disturbance: the uncontrolled plant stays put (no fall, no exit).
    scenario = tmp_path / 'upright.yaml'
    scenario.write_text('name: upright\nduration: 120.0\ninitial_state: [0, 0, 0, 0, 0, 0]\n')
    monkeypatch.setenv('CYCLONEDDS_URI', CYCLONE_CONFIG)
    sim = subprocess.Popen(
        [sys.executable, '-m', 'twsbr_sim.sim_node', '--ros-args',
         '-p', f'scenario:={scenario}', '-p', 'mode:=realtime', '-p', 'wait_for_graph:=false'],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        participant = DomainParticipant(domain_id)
        topic = Topic(participant, 'rt/measured_positions', JointState)
        reader = DataReader(participant, topic, qos=Qos(Policy.Reliability.Reliable(0)))
        samples: list[JointState] = []
        deadline = time.monotonic() + RECEIVE_TIMEOUT_S
        while not samples and time.monotonic() < deadline and sim.poll() is None:
            samples = [s for s in reader.take(N=10) if isinstance(s, JointState)]
            if not samples:
                time.sleep(0.05)
        assert samples, 'no measured_positions sample reached the Cyclone DDS participant'
        msg = samples[-1]
        assert list(msg.name) == ['x', 'psi', 'delta']
        assert len(msg.position) == 3 and all(math.isfinite(v) for v in msg.position)
    finally:
        sim.terminate()
        try:
            sim.wait(10)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.wait()
