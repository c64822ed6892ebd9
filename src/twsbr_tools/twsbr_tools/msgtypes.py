"""Message types for the tools: classes, type hashes (RIHS01), definitions, QoS conversions.

Everything rosbag2 (Jazzy) stores about a topic besides its messages:

* the type name, ``pkg/msg/Type``;
* the type description hash ``RIHS01_<sha256>``, taken from what the publishers advertise
  in the graph (:func:`publisher_type_hash`), else from the ``share/<pkg>/msg/<Type>.json``
  that rosidl generated for the installed interface package (:func:`installed_type_hash`),
  else computed by rosbags' type system; all three agree for an unmodified interface;
* the message definition (``ros2msg`` text with its dependencies, as MCAP schemas carry it),
  from rosbags' Jazzy typestore, or built from the installed ``.msg`` files for types that
  store does not know;
* the publishers' offered QoS profiles, in Jazzy's metadata form (:func:`jazzy_qos`).
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import sys
import threading
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from twsbr_common.qos import MONITOR_QOS, RECORDING_DEPTH

#: Depth of the subscriptions of the recorder and of echo (see the definition).
SUBSCRIPTION_DEPTH = RECORDING_DEPTH


class TypeNameError(ValueError):
    """A message type name that cannot be resolved to an installed rclpy message class."""


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``'sensor_msgs/msg/JointState'`` (or ``'sensor_msgs/JointState'``) -> parts.

    Raises:
        TypeNameError: not of the form ``pkg/msg/Type`` or ``pkg/Type``.
    """
    parts = type_name.strip().split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != 'msg':
        raise TypeNameError(f"message type must look like 'pkg/msg/Type', got {type_name!r}")
    return parts[0], parts[1], parts[2]


def normalize_type_name(type_name: str) -> str:
    """``'sensor_msgs/JointState'`` -> ``'sensor_msgs/msg/JointState'``."""
    return '/'.join(split_type_name(type_name))


@functools.cache
def import_message_class(type_name: str) -> Any:
    """The rclpy message class of ``type_name`` (``pkg/msg/Type``).

    Raises:
        TypeNameError: malformed name, package not installed, or no such message.
    """
    pkg, sub, name = split_type_name(type_name)
    try:
        module = importlib.import_module(f'{pkg}.{sub}')
    except ImportError as exc:
        raise TypeNameError(f'message package {pkg!r} is not installed ({exc})') from None
    cls = getattr(module, name, None)
    if cls is None or not hasattr(cls, 'get_fields_and_field_types'):
        raise TypeNameError(f'no message {name!r} in package {pkg!r}')
    return cls


def type_name_of(cls: Any) -> str:
    """``pkg/msg/Type`` of an rclpy message class."""
    pkg, sub = cls.__module__.split('.')[:2]
    return f'{pkg}/{sub}/{cls.__name__}'


# --------------------------------------------------------------------------------------
# Installed interface files.
def _share_prefixes() -> list[Path]:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)  # pip installs the ros-* wheels' share/ into the venv
    seen: list[Path] = []
    for p in prefixes:
        path = Path(p)
        if path not in seen:
            seen.append(path)
    return seen


def installed_interface_file(type_name: str, suffix: str) -> Path | None:
    """``<prefix>/share/<pkg>/msg/<Type><suffix>`` of the first prefix that has it."""
    pkg, sub, name = split_type_name(type_name)
    for prefix in _share_prefixes():
        path = prefix / 'share' / pkg / sub / f'{name}{suffix}'
        if path.is_file():
            return path
    return None


@functools.cache
def installed_type_hash(type_name: str) -> str | None:
    """The RIHS01 hash rosidl generated for the installed type (``share/.../Type.json``)."""
    path = installed_interface_file(type_name, '.json')
    if path is None:
        return None
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    wanted = normalize_type_name(type_name)
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == wanted and str(entry.get('hash_string', '')).startswith(
            'RIHS01_'
        ):
            return str(entry['hash_string'])
    return None


def publisher_type_hash(infos: Iterable[Any]) -> str | None:
    """The RIHS01 hash the publishers of a topic advertise, if they agree on a valid one.

    ``infos`` are :class:`rclpy.topic_endpoint_info.TopicEndpointInfo` objects
    (``node.get_publishers_info_by_topic``).
    """
    hashes = {str(info.topic_type_hash) for info in infos}
    hashes.discard('INVALID')
    return hashes.pop() if len(hashes) == 1 else None


#: The node name rmw reports for an endpoint whose participant's node list it has not received
#: yet (node names travel separately from the endpoints, on ``ros_discovery_info``).
UNKNOWN_NODE_NAME = '_NODE_NAME_UNKNOWN_'
#: How long [s] a publisher of another type waits for its node's name before it is named
#: without one (a plain DDS writer has none).
NODE_NAME_WAIT_S = 2.0


class OtherTypePublishers:
    """Publishers of a type other than the one a tool takes from a topic: each type is
    collected in :attr:`types` when first seen and named once, with its node, by
    :meth:`to_name`."""

    def __init__(self) -> None:
        #: Every other type seen on the topic.
        self.types: set[str] = set()
        self._first_seen: dict[str, float] = {}
        self._named: set[str] = set()

    def to_name(self, infos: Iterable[Any], taken: str, now: float) -> list[tuple[str, str]]:
        """``(type, node)`` for each other type to name now: once its publisher's node name is
        known, or without it (``'unknown'``) :data:`NODE_NAME_WAIT_S` after it was first seen.

        ``infos``: ``node.get_publishers_info_by_topic``; ``taken``: the type the tool takes;
        ``now``: a monotonic time [s].
        """
        nodes: dict[str, str | None] = {}
        for info in infos:
            if info.topic_type == taken or info.topic_type in self._named:
                continue
            self.types.add(info.topic_type)
            self._first_seen.setdefault(info.topic_type, now)
            if info.node_name != UNKNOWN_NODE_NAME:
                nodes[info.topic_type] = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
            else:
                nodes.setdefault(info.topic_type, None)
        out = []
        for type_name, node in sorted(nodes.items()):
            if node is None and now - self._first_seen[type_name] < NODE_NAME_WAIT_S:
                continue
            self._named.add(type_name)
            out.append((type_name, node or 'unknown'))
        return out


# --------------------------------------------------------------------------------------
# rosbags typestore: message definitions and computed hashes.
_TYPESTORE: Any = None
_TYPESTORE_LOCK = threading.Lock()


def typestore() -> Any:
    """rosbags' ROS 2 Jazzy typestore (loaded once; types from installed files added)."""
    global _TYPESTORE
    with _TYPESTORE_LOCK:
        if _TYPESTORE is None:
            from rosbags.typesys import Stores, get_typestore

            _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
        return _TYPESTORE


def _nested_type_names(cls: Any) -> list[str]:
    """Type names of the message fields of ``cls`` (direct dependencies)."""
    names = []
    for slot in getattr(cls, 'SLOT_TYPES', ()):
        while hasattr(slot, 'value_type'):  # sequences and arrays
            slot = slot.value_type
        namespaces = getattr(slot, 'namespaces', None)
        if namespaces:
            names.append('/'.join([*namespaces, slot.name]))
    return names


def _register_installed(type_name: str, store: Any, seen: set[str]) -> None:
    """Register ``type_name`` and its dependencies from the installed ``.msg`` files."""
    from rosbags.typesys import get_types_from_msg

    if type_name in store.fielddefs or type_name in seen:
        return
    seen.add(type_name)
    for dep in _nested_type_names(import_message_class(type_name)):
        _register_installed(dep, store, seen)
    path = installed_interface_file(type_name, '.msg')
    if path is None:
        raise TypeNameError(f'no installed .msg file for {type_name}')
    store.register(get_types_from_msg(path.read_text(encoding='utf-8'), type_name))


def message_definition(type_name: str) -> tuple[str, str]:
    """``(msgdef, rihs01)`` of ``type_name`` from rosbags' typestore.

    ``msgdef`` is the ``ros2msg`` text (the type, then each dependency after a line of
    ``=`` and ``MSG: pkg/Type``) that MCAP schemas and ``ros2 bag`` use. Types the Jazzy
    store lacks are registered from their installed ``.msg`` files first.

    Raises:
        TypeNameError: the type is neither in the store nor installed.
    """
    type_name = normalize_type_name(type_name)
    store = typestore()
    with _TYPESTORE_LOCK:
        if type_name not in store.fielddefs:
            try:
                _register_installed(type_name, store, set())
            except TypeNameError:
                raise
            except Exception as exc:  # a .msg rosbags cannot parse
                raise TypeNameError(f'cannot load the definition of {type_name}: {exc}') from None
        msgdef, _md5 = store.generate_msgdef(type_name, ros_version=2)
        return msgdef, store.hash_rihs01(type_name)


# --------------------------------------------------------------------------------------
# QoS.
def _qos_time(duration: Any) -> dict[str, int]:
    sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def jazzy_qos(profile: QoSProfile) -> dict[str, Any]:
    """An rclpy :class:`QoSProfile` as Jazzy's rosbag2 stores it (metadata version 9).

    Policies by their rmw names (``keep_last``, ``reliable``, ``transient_local``,
    ``automatic``, ``unknown``, ...: the lower-case rclpy enum names), durations as
    ``{sec, nsec}`` (infinite = ``{9223372036, 854775807}``), in rosbag2's key order.
    """
    return {
        'history': profile.history.name.lower(),
        'depth': int(profile.depth),
        'reliability': profile.reliability.name.lower(),
        'durability': profile.durability.name.lower(),
        'deadline': _qos_time(profile.deadline),
        'lifespan': _qos_time(profile.lifespan),
        'liveliness': profile.liveliness.name.lower(),
        'liveliness_lease_duration': _qos_time(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def subscription_qos(
    publisher_profiles: Sequence[QoSProfile], best_effort: bool = False
) -> QoSProfile:
    """Keep-last :data:`SUBSCRIPTION_DEPTH` QoS compatible with the given publishers.

    Reliable unless ``best_effort`` or a publisher is best effort (a reliable reader does not
    match a best-effort writer); transient local when every publisher is (to get latched
    messages), else volatile. No publishers known: reliable, volatile, which matches
    the twsbr graph (:data:`twsbr_common.runtime.DATA_QOS`, ``CLOCK_QOS``).

    ``best_effort`` is for tools on another machine than the robot (``--best-effort``,
    :data:`twsbr_common.qos.MONITOR_QOS`): a best-effort reader is never sent a repair, so
    however slow, stopped or cut off it is, the robot's writers never do any work for it
    beyond the one send per sample (README, "Deploying on a robot").
    """
    reliability = MONITOR_QOS.reliability if best_effort else ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy.VOLATILE
    if publisher_profiles:
        if any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in publisher_profiles):
            reliability = ReliabilityPolicy.BEST_EFFORT
        if all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publisher_profiles):
            durability = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=SUBSCRIPTION_DEPTH,
        reliability=reliability,
        durability=durability,
    )
