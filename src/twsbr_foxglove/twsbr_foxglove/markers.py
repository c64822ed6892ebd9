"""The scene as a ``visualization_msgs/MarkerArray`` for RViz and bags.

Each array is the whole scene: a ``DELETEALL`` marker first, then one marker per primitive,
namespace = entity id, ids counting from 0 within the entity (boxes, cylinders, lines, texts),
so a marker that an entity no longer has (the trail after a restart) does not linger.
"""

from __future__ import annotations

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from twsbr_core.timebase import split_ns

from .scene import Quat, Rgba, Scene, Vec3


def _marker(scene: Scene, ns: int | str, index: int, kind: int) -> Marker:
    m = Marker()
    m.header.frame_id = scene.frame_id
    m.header.stamp.sec, m.header.stamp.nanosec = split_ns(scene.stamp_ns)
    m.ns = str(ns)
    m.id = index
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    return m


def _place(m: Marker, position: Vec3, orientation: Quat) -> None:
    m.pose.position.x, m.pose.position.y, m.pose.position.z = position
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = orientation


def _color(c: Rgba) -> ColorRGBA:
    return ColorRGBA(r=c[0], g=c[1], b=c[2], a=c[3])


def marker_array(scene: Scene) -> MarkerArray:
    """The scene as markers in ``scene.frame_id`` stamped with the sample stamp."""
    clear = _marker(scene, '', 0, Marker.CUBE)
    clear.action = Marker.DELETEALL
    markers = [clear]
    for entity in scene.entities:
        index = 0
        for b in entity.boxes:
            m = _marker(scene, entity.id, index, Marker.CUBE)
            _place(m, b.position, b.orientation)
            m.scale.x, m.scale.y, m.scale.z = b.size
            m.color = _color(b.color)
            markers.append(m)
            index += 1
        for c in entity.cylinders:
            m = _marker(scene, entity.id, index, Marker.CYLINDER)
            _place(m, c.position, c.orientation)
            m.scale.x = m.scale.y = c.diameter
            m.scale.z = c.height
            m.color = _color(c.color)
            markers.append(m)
            index += 1
        for ln in entity.lines:
            m = _marker(scene, entity.id, index, Marker.LINE_STRIP)
            m.scale.x = ln.width
            m.points = [Point(x=p[0], y=p[1], z=p[2]) for p in ln.points]
            m.color = _color(ln.color)
            markers.append(m)
            index += 1
        for t in entity.texts:
            m = _marker(scene, entity.id, index, Marker.TEXT_VIEW_FACING)
            _place(m, t.position, (0.0, 0.0, 0.0, 1.0))
            m.scale.z = t.height
            m.text = t.text
            m.color = _color(t.color)
            markers.append(m)
            index += 1
    return MarkerArray(markers=markers)
