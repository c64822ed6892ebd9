"""Shared rclpy helpers: executor selection and a loopback-safe ROS environment."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping

from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor

#: Discovery range used when the caller has not chosen one: keep DDS on loopback.
DEFAULT_DISCOVERY_RANGE = 'LOCALHOST'


#: Environment variable that selects the executor of :func:`make_executor`.
EXECUTOR_ENV = 'TWSBR_EXECUTOR'
#: Values of ``TWSBR_EXECUTOR``: ``events`` (default) or ``single``.
EXECUTORS = ('events', 'single')


def make_executor(context: Context | None = None, kind: str | None = None) -> Executor:
    """Return the executor the twsbr nodes (and the launcher's monitor) spin in.

    ``kind`` (default: the ``TWSBR_EXECUTOR`` environment variable, else ``events``):

    * ``events``: ``rclpy.experimental.EventsExecutor`` (Jazzy and later), which dispatches
      callbacks with far less Python overhead; an rclpy build without it falls back to the
      classic single-threaded executor, which has the same interface;
    * ``single``: ``rclpy.executors.SingleThreadedExecutor`` (e.g. to compare the two:
      ``TWSBR_EXECUTOR=single twsbr-launch ...``, or ``bench/graph.py``).

    :param context: rclpy context to run in; ``None`` means the default global context.
    :raises ValueError: ``kind`` (or ``TWSBR_EXECUTOR``) is not one of :data:`EXECUTORS`.
    """
    if kind is None:
        kind = os.environ.get(EXECUTOR_ENV, '').strip().lower() or 'events'
    if kind not in EXECUTORS:
        raise ValueError(f'{EXECUTOR_ENV} must be one of {EXECUTORS}, got {kind!r}')
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def _is_writable_dir(path: str | None) -> bool:
    return bool(path) and os.path.isdir(path) and os.access(path, os.W_OK | os.X_OK)


def default_ros_env(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """Return a copy of ``environ`` (default ``os.environ``) with safe ROS defaults filled in.

    * ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST`` when unset or empty;
      a value the user set (e.g. ``SUBNET``) is kept.
    * ``ROS_LOG_DIR`` is set to a fresh temporary directory when neither ``ROS_LOG_DIR``
      is set nor ``HOME`` is a writable directory (rcl writes its logs under
      ``$HOME/.ros/log`` otherwise and fails to start when it cannot).

    The input mapping is never modified.
    """
    env = dict(os.environ if environ is None else environ)
    if not env.get('ROS_AUTOMATIC_DISCOVERY_RANGE'):
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DEFAULT_DISCOVERY_RANGE
    if not env.get('ROS_LOG_DIR') and not _is_writable_dir(env.get('HOME')):
        env['ROS_LOG_DIR'] = tempfile.mkdtemp(prefix='twsbr-roslog-')
    return env
