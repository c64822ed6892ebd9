"""Shared pytest fixtures: every ROS process in the tests stays on loopback in its own domain."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context

from twsbr_testing.domains import release_domain_id, reserve_domain_id
from twsbr_testing.shm import clean_dead_shared_memory

#: Where the twsbr_testing helper package lives (pytest puts it on sys.path: pyproject.toml).
SUPPORT_DIR = Path(__file__).resolve().parent / 'support'
_session_log_dir: tempfile.TemporaryDirectory[str] | None = None


def pytest_configure(config: pytest.Config) -> None:
    """Make in-process rclpy use loopback discovery, a private domain and a writable log dir."""
    global _session_log_dir
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if not os.environ.get('ROS_DOMAIN_ID'):
        os.environ['ROS_DOMAIN_ID'] = str(reserve_domain_id())
    if not os.environ.get('ROS_LOG_DIR'):
        _session_log_dir = tempfile.TemporaryDirectory(prefix='twsbr-test-roslog-')
        os.environ['ROS_LOG_DIR'] = _session_log_dir.name
    clean_dead_shared_memory()  # what earlier runs' dead processes left (twsbr_testing.shm)


def pytest_unconfigure(config: pytest.Config) -> None:
    if _session_log_dir is not None:
        _session_log_dir.cleanup()


@pytest.fixture
def ros_env(tmp_path: Path) -> Iterator[dict[str, str]]:
    """Environment for ROS subprocesses: LOCALHOST discovery, a domain ID unique to this
    test (reserved across processes on this machine), and ROS_LOG_DIR under ``tmp_path``.
    Afterwards, the shared-memory files of the test's dead processes are removed, so that no
    later test reopens one of their ports (:mod:`twsbr_testing.shm`)."""
    domain_id = reserve_domain_id()
    log_dir = tmp_path / 'ros_log'
    log_dir.mkdir()
    env = dict(os.environ)
    env.update(
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_DOMAIN_ID=str(domain_id),
        ROS_LOG_DIR=str(log_dir),
        PYTHONUNBUFFERED='1',
        # Subprocesses import the shared helpers too (python -m twsbr_testing.fault_harness).
        PYTHONPATH=os.pathsep.join(filter(None, (str(SUPPORT_DIR), env.get('PYTHONPATH')))),
    )
    try:
        yield env
    finally:
        clean_dead_shared_memory()
        release_domain_id(domain_id)


@pytest.fixture
def context(ros_env: dict[str, str]) -> Iterator[Context]:
    """An rclpy context of its own in the test's own domain (``ros_env``), shut down after."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
