"""Shared pytest fixtures: every ROS process in the tests stays on loopback in its own domain."""

from __future__ import annotations

import fcntl
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context

# DDS domain IDs handed out to tests. 1..100 keeps well clear of the default domain 0
# and of the UDP port range limit (Fast DDS allows up to 232).
DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 100
_LOCK_DIR = Path(tempfile.gettempdir()) / 'twsbr-ros-domain-locks'
#: Where the twsbr_testing helper package lives (pytest puts it on sys.path: pyproject.toml).
SUPPORT_DIR = Path(__file__).resolve().parent / 'support'
_held: dict[int, int] = {}  # domain id -> fd of its lock file (held by this process)
_session_log_dir: tempfile.TemporaryDirectory[str] | None = None


def reserve_domain_id() -> int:
    """Reserve a DDS domain ID no other live process on this machine holds.

    Starts at an offset derived from the pid and takes the first ID whose lock file under
    the temp dir can be locked (``flock``); the lock lasts until :func:`release_domain_id`
    or the process exits, so concurrent pytest runs and tests never share a domain.
    """
    _LOCK_DIR.mkdir(exist_ok=True)
    span = DOMAIN_ID_MAX - DOMAIN_ID_MIN + 1
    start = (os.getpid() + len(_held) * 7) % span
    for i in range(span):
        domain_id = DOMAIN_ID_MIN + (start + i) % span
        if domain_id in _held:
            continue
        fd = os.open(_LOCK_DIR / f'{domain_id}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held[domain_id] = fd
        return domain_id
    raise RuntimeError(f'all ROS domain IDs {DOMAIN_ID_MIN}..{DOMAIN_ID_MAX} are in use')


def release_domain_id(domain_id: int) -> None:
    """Give back a domain ID taken with :func:`reserve_domain_id`."""
    fd = _held.pop(domain_id, None)
    if fd is not None:
        os.close(fd)  # closing drops the flock


def pytest_configure(config: pytest.Config) -> None:
    """Make in-process rclpy use loopback discovery, a private domain and a writable log dir."""
    global _session_log_dir
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if not os.environ.get('ROS_DOMAIN_ID'):
        os.environ['ROS_DOMAIN_ID'] = str(reserve_domain_id())
    if not os.environ.get('ROS_LOG_DIR'):
        _session_log_dir = tempfile.TemporaryDirectory(prefix='twsbr-test-roslog-')
        os.environ['ROS_LOG_DIR'] = _session_log_dir.name


def pytest_unconfigure(config: pytest.Config) -> None:
    if _session_log_dir is not None:
        _session_log_dir.cleanup()


@pytest.fixture
def ros_env(tmp_path: Path) -> Iterator[dict[str, str]]:
    """Environment for ROS subprocesses: LOCALHOST discovery, a domain ID unique to this
    test (reserved across processes on this machine), and ROS_LOG_DIR under ``tmp_path``."""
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
