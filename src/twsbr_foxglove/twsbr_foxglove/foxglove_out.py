"""Foxglove side of the bridge: the channels, the WebSocket server, scene -> SceneUpdate.

Nothing is encoded for a channel no client subscribes to (``has_sinks``), so an idle viewer
costs the bridge only the ROS callbacks. The server sends from its own threads and keeps at
most ``message_backlog_size`` messages per client, dropping the oldest for a slow client:
logging never blocks the bridge's callbacks.
"""

from __future__ import annotations

import ipaddress
import re

import foxglove
from foxglove import Channel, Context
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from twsbr_core.timebase import split_ns

from . import channels
from .scene import FOLLOW_FRAME, Entity, Quat, Rgba, Scene, Vec3

#: Messages kept per client before the oldest are dropped: about 7 s of the signals at
#: 200 Hz in real time (the SDK's default, 1024, is under a second), a few MB per client.
BACKLOG = 10_000
_HOSTNAME = re.compile(r'^(?=.{1,253}$)([A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?\.?)+$')


class ServerError(Exception):
    """The WebSocket server cannot start (the message is one line for the user)."""


def check_host(host: str) -> str:
    """``host`` if it is an IP address or a well-formed host name, else :class:`ServerError`
    (checked before any name lookup)."""
    try:
        ipaddress.ip_address(host)
        return host
    except ValueError:
        pass
    if not _HOSTNAME.match(host) or re.fullmatch(r'[\d.]+', host):
        raise ServerError(f'bad host {host!r}: not an IP address or host name')
    return host


def start_server(host: str, port: int, context: Context) -> foxglove.WebSocketServer:
    """Start the Foxglove WebSocket server on ``host``:``port`` (0: any free port)."""
    check_host(host)
    try:
        return foxglove.start_server(
            name='twsbr', host=host, port=port, context=context, message_backlog_size=BACKLOG
        )
    except RuntimeError as exc:
        # "FoxgloveError: Failed to bind port: Address already in use (os error 98)"
        reason = str(exc).rsplit(': ', 1)[-1]
        reason = re.sub(r'\s*\(os error \d+\)$', '', reason)
        raise ServerError(f'cannot listen on {host}:{port}: {reason[:1].lower()}{reason[1:]}'
                          ) from None


def _timestamp(stamp_ns: int) -> Timestamp:
    sec, nsec = split_ns(stamp_ns)
    return Timestamp(sec=sec, nsec=nsec)


def _pose(position: Vec3, orientation: Quat) -> Pose:
    return Pose(
        position=Vector3(x=position[0], y=position[1], z=position[2]),
        orientation=Quaternion(x=orientation[0], y=orientation[1], z=orientation[2],
                               w=orientation[3]),
    )


def _color(c: Rgba) -> Color:
    return Color(r=c[0], g=c[1], b=c[2], a=c[3])


_IDENTITY = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def scene_entity(entity: Entity, scene: Scene) -> SceneEntity:
    """One :class:`~.scene.Entity` as a ``foxglove.SceneEntity`` (replaced by id)."""
    return SceneEntity(
        timestamp=_timestamp(scene.stamp_ns),
        frame_id=scene.frame_id,
        id=entity.id,
        frame_locked=False,
        cubes=[CubePrimitive(pose=_pose(b.position, b.orientation),
                             size=Vector3(x=b.size[0], y=b.size[1], z=b.size[2]),
                             color=_color(b.color)) for b in entity.boxes],
        cylinders=[CylinderPrimitive(pose=_pose(c.position, c.orientation),
                                     size=Vector3(x=c.diameter, y=c.diameter, z=c.height),
                                     bottom_scale=1.0, top_scale=1.0, color=_color(c.color))
                   for c in entity.cylinders],
        lines=[LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=_pose(*_IDENTITY),
                             thickness=ln.width, scale_invariant=False,
                             points=[Point3(x=p[0], y=p[1], z=p[2]) for p in ln.points],
                             color=_color(ln.color)) for ln in entity.lines],
        texts=[TextPrimitive(pose=_pose(t.position, _IDENTITY[1]), billboard=True,
                             font_size=t.height, scale_invariant=False, color=_color(t.color),
                             text=t.text) for t in entity.texts],
    )


def scene_update(scene: Scene) -> SceneUpdate:
    """The whole scene as one ``foxglove.SceneUpdate``."""
    return SceneUpdate(entities=[scene_entity(e, scene) for e in scene.entities])


def follow_transform(scene: Scene) -> FrameTransforms:
    """world -> base_footprint at the scene's stamp (what the 3D camera follows)."""
    (position, orientation) = scene.follow
    return FrameTransforms(transforms=[FrameTransform(
        timestamp=_timestamp(scene.stamp_ns), parent_frame_id=scene.frame_id,
        child_frame_id=FOLLOW_FRAME,
        translation=Vector3(x=position[0], y=position[1], z=position[2]),
        rotation=Quaternion(x=orientation[0], y=orientation[1], z=orientation[2],
                            w=orientation[3]),
    )])


class FoxgloveOutput:
    """The bridge's channels in one Foxglove context; counts what was logged per topic."""

    def __init__(self, context: Context) -> None:
        self.context = context
        self._scene = SceneUpdateChannel(channels.SCENE, context=context)
        self._transforms = FrameTransformsChannel(channels.TRANSFORMS, context=context)
        self._signals = {
            s.topic: Channel(s.topic, schema=s.schema, context=context, metadata=s.metadata)
            for s in channels.SIGNALS
        }
        # The JSON text of each signal message, formatted directly (a third of the bridge's
        # per-sample time went to json.dumps): the values are finite floats (the bridge's
        # input checks reject NaN/Inf), whose repr is valid JSON and round-trips exactly.
        self._templates = {
            s.topic: '{"timestamp":{"sec":%d,"nsec":%d},'
            + ','.join(f'"{f}":%r' for f in s.fields) + '}'
            for s in channels.SIGNALS
        }
        self.logged: dict[str, int] = dict.fromkeys(
            [channels.SCENE, channels.TRANSFORMS, *self._signals], 0
        )

    def signal(self, signal: channels.Signal, stamp_ns: int, *values: float) -> None:
        """Log one message of ``signal`` (finite values in the order of its fields)."""
        channel = self._signals[signal.topic]
        if not channel.has_sinks():
            return
        channel.log(self._templates[signal.topic] % (*split_ns(stamp_ns), *values),
                    log_time=stamp_ns)
        self.logged[signal.topic] += 1

    def scene(self, scene: Scene) -> None:
        """Log the scene and the follow transform, each only if a client subscribed."""
        if self._scene.has_sinks():
            self._scene.log(scene_update(scene), log_time=scene.stamp_ns)
            self.logged[channels.SCENE] += 1
        if self._transforms.has_sinks():
            self._transforms.log(follow_transform(scene), log_time=scene.stamp_ns)
            self.logged[channels.TRANSFORMS] += 1
