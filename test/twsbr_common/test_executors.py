"""Infrastructure checks: executor helper, ROS env defaults, cross-process pub/sub.

Executor selection (TWSBR_EXECUTOR) and the stamp-driven node clock (no /clock callbacks).
"""

from __future__ import annotations

import os

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from twsbr_common.executors import (
    EXECUTOR_ENV,
    check_environment,
    default_ros_env,
    make_executor,
)
from twsbr_core.params import ConfigError

pytestmark = pytest.mark.ros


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


def test_executor_from_environment(context: Context, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(EXECUTOR_ENV, 'single')
    assert isinstance(make_executor(context), SingleThreadedExecutor)
    monkeypatch.setenv(EXECUTOR_ENV, 'events')
    assert type(make_executor(context)).__name__ in ('EventsExecutor', 'SingleThreadedExecutor')
    assert isinstance(make_executor(context, 'single'), SingleThreadedExecutor)
    monkeypatch.setenv(EXECUTOR_ENV, 'multi')
    with pytest.raises(ValueError, match=EXECUTOR_ENV):
        make_executor(context)


@pytest.mark.parametrize(
    ("env", "message"),
    [
        ({"TWSBR_EXECUTOR": "multi"},
         "TWSBR_EXECUTOR must be one of ('events', 'single'), got 'multi'"),
        ({"TWSBR_INTRAPROCESS": "maybe"},
         "TWSBR_INTRAPROCESS must be one of ('on', 'off'), got 'maybe'"),
        ({"ROS_DOMAIN_ID": "500"}, "ROS_DOMAIN_ID must be an integer in [0, 232], got '500'"),
        ({"ROS_DOMAIN_ID": "abc"}, "ROS_DOMAIN_ID must be an integer in [0, 232], got 'abc'"),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "bogus"},
         "ROS_AUTOMATIC_DISCOVERY_RANGE must be one of"),
    ],
)
def test_bad_environment_values_are_refused(env: dict[str, str], message: str) -> None:
    with pytest.raises(ConfigError) as info:
        check_environment(env)
    assert message in str(info.value)


def test_good_environment_values_pass() -> None:
    check_environment({})
    check_environment({"TWSBR_EXECUTOR": "single", "TWSBR_INTRAPROCESS": "Off",
                       "ROS_DOMAIN_ID": "232",
                       "ROS_AUTOMATIC_DISCOVERY_RANGE": "subnet"})
