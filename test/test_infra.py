"""Infrastructure checks: executor helper, ROS env defaults, cross-process pub/sub."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from twsbr_bringup.executors import default_ros_env, make_executor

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


def test_make_executor_returns_executor() -> None:
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        executor = make_executor(context=context)
        try:
            from rclpy.experimental import EventsExecutor  # noqa: F401
        except ImportError:
            assert isinstance(executor, SingleThreadedExecutor)
        else:
            # EventsExecutor is a pybind11 object, not an rclpy.executors.Executor subclass.
            assert type(executor).__name__ == 'EventsExecutor'
        for method in ('add_node', 'remove_node', 'spin', 'spin_once', 'shutdown'):
            assert callable(getattr(executor, method)), method
        node = rclpy.create_node('infra_executor_probe', context=context)
        try:
            executor.add_node(node)
            executor.spin_once(timeout_sec=0.01)
            executor.remove_node(node)
        finally:
            node.destroy_node()
        executor.shutdown()
    finally:
        rclpy.shutdown(context=context)


def test_default_ros_env_defaults_to_localhost(tmp_path) -> None:
    src = {'HOME': str(tmp_path), 'PATH': '/usr/bin'}
    env = default_ros_env(src)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['PATH'] == '/usr/bin'
    assert 'ROS_LOG_DIR' not in env  # writable HOME: rcl logs under $HOME/.ros/log
    assert src == {'HOME': str(tmp_path), 'PATH': '/usr/bin'}  # input untouched


def test_default_ros_env_keeps_user_subnet(tmp_path) -> None:
    env = default_ros_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'HOME': str(tmp_path)})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'


def test_default_ros_env_log_dir_without_writable_home(tmp_path) -> None:
    env = default_ros_env({'HOME': str(tmp_path / 'missing')})
    assert os.path.isdir(env['ROS_LOG_DIR'])
    assert os.access(env['ROS_LOG_DIR'], os.W_OK)
    os.rmdir(env['ROS_LOG_DIR'])
    kept = default_ros_env({'HOME': str(tmp_path / 'missing'), 'ROS_LOG_DIR': '/x/y'})
    assert kept['ROS_LOG_DIR'] == '/x/y'


def test_default_ros_env_reads_os_environ(monkeypatch) -> None:
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    monkeypatch.setenv('TWSBR_INFRA_MARK', '1')
    env = default_ros_env()
    assert env['TWSBR_INFRA_MARK'] == '1'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in os.environ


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
