"""Infrastructure checks: executor helper, ROS env defaults, cross-process pub/sub."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest

# Budget for two fresh processes to import rclpy, discover each other and deliver one
# message. Measured here: ~0.4 s typical, ~3.6 s worst seen (a late joiner can wait for
# the next ~2-3 s DDS participant announcement); 20 s leaves room for a loaded CI box.
PUBSUB_TIMEOUT_S = 20.0


_SUB = textwrap.dedent(
    """
    import sys, time
    import rclpy
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('infra_sub')
    got = []
    node.create_subscription(Float64, 'infra_probe', lambda m: got.append(m.data), 10)
    print('READY', flush=True)
    deadline = time.monotonic() + float(sys.argv[1])
    while not got and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(f'GOT {got[0]!r}' if got else 'TIMEOUT', flush=True)
    node.destroy_node()
    rclpy.shutdown()
    sys.exit(0 if got else 3)
    """
)


# Publishes until killed: messages sent before discovery matches are simply lost
# (volatile durability), so keep sending rather than guessing when the match happens.
_PUB = textwrap.dedent(
    """
    import sys, time
    import rclpy
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('infra_pub')
    pub = node.create_publisher(Float64, 'infra_probe', 10)
    deadline = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < deadline:
        pub.publish(Float64(data=42.5))
        time.sleep(0.05)
    node.destroy_node()
    rclpy.shutdown()
    """
)


@pytest.mark.ros
def test_cross_process_pubsub(ros_env: dict[str, str]) -> None:
    assert ros_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 1 <= int(ros_env['ROS_DOMAIN_ID']) <= 100
    t0 = time.monotonic()
    budget = str(PUBSUB_TIMEOUT_S)
    sub = subprocess.Popen(
        [sys.executable, '-c', _SUB, budget], env=ros_env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    pub = subprocess.Popen(
        [sys.executable, '-c', _PUB, budget], env=ros_env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        out, err = sub.communicate(timeout=PUBSUB_TIMEOUT_S + 5)
    finally:
        for proc in (sub, pub):
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        pub_out, pub_err = pub.communicate()
    elapsed = time.monotonic() - t0
    assert sub.returncode == 0, f'subscriber rc={sub.returncode}\n{out}\n{err}\npub: {pub_err}'
    assert 'GOT 42.5' in out, out
    assert elapsed < PUBSUB_TIMEOUT_S
