"""Shared rclpy helpers: executor selection and a loopback-safe ROS environment."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping

from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor

from twsbr_core.params import ConfigError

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


#: Environment variable that switches :mod:`twsbr_common.intraprocess` (composed nodes hand
#: messages over; nothing is sent on a topic nobody listens to): ``on`` (default) or ``off``
#: (every message through the middleware, e.g. to compare the two: ``bench/graph.py``).
INTRAPROCESS_ENV = 'TWSBR_INTRAPROCESS'
INTRAPROCESS_VALUES = ('on', 'off')


def intraprocess_enabled(environ: Mapping[str, str] | None = None) -> bool:
    """Whether ``TWSBR_INTRAPROCESS`` (default ``on``) lets :mod:`twsbr_common.intraprocess`
    link the publishers.

    :raises ValueError: a value not in :data:`INTRAPROCESS_VALUES`.
    """
    env = os.environ if environ is None else environ
    value = env.get(INTRAPROCESS_ENV, '').strip().lower() or 'on'
    if value not in INTRAPROCESS_VALUES:
        raise ValueError(f'{INTRAPROCESS_ENV} must be one of {INTRAPROCESS_VALUES}, '
                         f'got {env[INTRAPROCESS_ENV]!r}')
    return value == 'on'


#: Values of ``ROS_AUTOMATIC_DISCOVERY_RANGE`` rcl understands.
DISCOVERY_RANGES = ('OFF', 'LOCALHOST', 'SUBNET', 'SYSTEM_DEFAULT')
#: Largest ``ROS_DOMAIN_ID`` whose Fast DDS ports exist (above it rmw aborts the process).
MAX_DOMAIN_ID = 232


def check_environment(environ: Mapping[str, str] | None = None) -> None:
    """Refuse environment values that would otherwise end in a traceback or an abort.

    Checks ``TWSBR_EXECUTOR`` (:data:`EXECUTORS`), ``TWSBR_INTRAPROCESS``
    (:data:`INTRAPROCESS_VALUES`), ``ROS_DOMAIN_ID`` (an integer in
    [0, :data:`MAX_DOMAIN_ID`]) and ``ROS_AUTOMATIC_DISCOVERY_RANGE``
    (:data:`DISCOVERY_RANGES`, which rcl would otherwise replace by LOCALHOST with a warning);
    unset or empty is fine for each.

    Raises:
        ConfigError: naming the variable, its value and what is allowed.
    """
    env = os.environ if environ is None else environ
    kind = env.get(EXECUTOR_ENV, '').strip().lower()
    if kind and kind not in EXECUTORS:
        raise ConfigError(f'{EXECUTOR_ENV} must be one of {EXECUTORS}, got {env[EXECUTOR_ENV]!r}')
    try:
        intraprocess_enabled(env)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    domain = env.get('ROS_DOMAIN_ID', '').strip()
    if domain and not (domain.isdigit() and int(domain) <= MAX_DOMAIN_ID):
        raise ConfigError(f'ROS_DOMAIN_ID must be an integer in [0, {MAX_DOMAIN_ID}], '
                          f'got {env["ROS_DOMAIN_ID"]!r}')
    discovery = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip()
    if discovery and discovery.upper() not in DISCOVERY_RANGES:
        raise ConfigError(
            f'ROS_AUTOMATIC_DISCOVERY_RANGE must be one of {DISCOVERY_RANGES}, got {discovery!r}'
        )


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
