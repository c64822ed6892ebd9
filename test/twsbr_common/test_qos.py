"""twsbr_common.qos: the Fast DDS profile of the node processes loads, and a profiles file the
user chose is kept."""

from __future__ import annotations

import subprocess
import sys

from twsbr_common.qos import FASTDDS_PROFILES_ENV, FASTDDS_PROFILES_FILE, use_fastdds_profiles

#: A process that creates a participant with the node processes' profile and publishes once.
PARTICIPANT = r"""
import os, rclpy
from rclpy.node import Node
from std_msgs.msg import Empty
from twsbr_common.qos import DATA_QOS, use_fastdds_profiles
use_fastdds_profiles(os.environ)
rclpy.init()
node = Node('profile_check')
node.create_publisher(Empty, 'profile_check', DATA_QOS).publish(Empty())
node.destroy_node()
rclpy.shutdown()
print('ok')
"""


def test_fast_dds_loads_the_profile_without_complaint(ros_env: dict[str, str]) -> None:
    env = {k: v for k, v in ros_env.items() if k not in FASTDDS_PROFILES_ENV}
    out = subprocess.run([sys.executable, '-c', PARTICIPANT], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == 'ok', out.stderr
    # Fast DDS reports a profile it cannot parse or apply on stderr ("[XMLPARSER Error]").
    assert 'Error' not in out.stderr and 'XML' not in out.stderr, out.stderr


def test_a_profiles_file_the_user_chose_is_kept() -> None:
    environ = {'FASTRTPS_DEFAULT_PROFILES_FILE': '/robot/fastdds.xml'}
    use_fastdds_profiles(environ)
    assert environ == {'FASTRTPS_DEFAULT_PROFILES_FILE': '/robot/fastdds.xml'}
    unset: dict[str, str] = {}
    use_fastdds_profiles(unset)
    assert set(unset) == set(FASTDDS_PROFILES_ENV)
    assert all(v == str(FASTDDS_PROFILES_FILE) for v in unset.values())
