"""The scene geometry (:mod:`twsbr_foxglove.scene`), its two encodings and the layout."""

from __future__ import annotations

import json
import math

import pytest
from foxglove.messages import FrameTransforms, SceneUpdate
from hypothesis import given
from hypothesis import strategies as st
from visualization_msgs.msg import Marker

from twsbr_core.params import RobotParameters
from twsbr_foxglove import channels, layout
from twsbr_foxglove.foxglove_out import check_host, follow_transform, scene_update
from twsbr_foxglove.markers import marker_array
from twsbr_foxglove.scene import (
    ENTITY_IDS,
    MAX_WAIT_NS,
    Geometry,
    LiveScene,
    PathIntegrator,
    pitch_of,
    rotate,
    slope_frame,
)
from twsbr_testing.foxglove_ws_client import protobuf_class_from

G = Geometry.from_params(RobotParameters())
MS = 1_000_000


def scene_at(x: float, psi: float, delta: float = 0.0, alpha: float = 0.0, **estimates: float):
    """The scene of one sample at t = 0 with the given inputs (the others never arrive)."""
    live = LiveScene(G, 0)
    scenes = live.on_state(0, x, psi, delta) + live.on_slope(0, alpha)
    if 'psi_hat' in estimates:
        scenes += live.on_estimate(0, estimates.get('x_hat', x), estimates['psi_hat'])
    if 'alpha_hat' in estimates:
        scenes += live.on_slope_estimate(0, estimates['alpha_hat'])
    if 'x_ref' in estimates:
        scenes += live.on_reference(0, estimates['x_ref'])
    if not scenes:  # an input is missing: drawn as it stands once it waited long enough
        scenes = live.on_state(MAX_WAIT_NS + 1, x, psi, delta)
    (scene,) = scenes
    assert scene.stamp_ns == 0
    return scene


def dot(a, b) -> float:
    return sum(p * q for p, q in zip(a, b))


def sub(a, b):
    return tuple(p - q for p, q in zip(a, b))


def test_geometry_is_table_1() -> None:
    assert (G.R, G.L, G.D) == (0.106, 0.4, 0.438)


def test_upright_on_level_ground() -> None:
    scene = scene_at(x=1.5, psi=0.0)
    assert [e.id for e in scene.entities] == list(ENTITY_IDS)
    body = scene.entity('robot').boxes[0]
    assert body.position == pytest.approx((1.5, 0.0, G.R + G.L))  # centre of mass at L
    assert body.size[2] == pytest.approx(2 * G.L)
    wheels = scene.entity('robot').cylinders
    assert sorted(w.position[1] for w in wheels) == pytest.approx([-G.D / 2, G.D / 2])
    assert all(w.position[2] == pytest.approx(G.R) and w.diameter == 2 * G.R for w in wheels)
    # The wheel's axis (local z) is the axle (world y).
    assert all(abs(rotate(w.orientation, (0, 0, 1))[1]) == pytest.approx(1.0) for w in wheels)
    assert scene.follow[0] == pytest.approx((1.5, 0.0, 0.0))


@given(psi=st.floats(-1.2, 1.2), alpha=st.floats(-0.4, 0.4), delta=st.floats(-3.0, 3.0))
def test_pitch_is_from_gravity_vertical_and_wheels_touch_the_slope(
    psi: float, alpha: float, delta: float
) -> None:
    scene = scene_at(x=0.0, psi=psi, delta=delta, alpha=alpha)
    body = scene.entity('robot').boxes[0]
    assert pitch_of(body.orientation) == pytest.approx(psi, abs=1e-12)
    axis = rotate(body.orientation, (0.0, 0.0, 1.0))
    assert axis[2] == pytest.approx(math.cos(psi), abs=1e-12)  # leaning forward: psi > 0
    assert dot(axis, (math.cos(delta), math.sin(delta), 0.0)) == pytest.approx(math.sin(psi))
    contact = scene.follow[0]
    normal = rotate(slope_frame(alpha, delta), (0.0, 0.0, 1.0))
    for wheel in scene.entity('robot').cylinders:  # axle R above the plane at the contact
        assert dot(sub(wheel.position, contact), normal) == pytest.approx(G.R, abs=1e-12)
    terrain = scene.entity('terrain').boxes[0]
    top = tuple(c + 0.005 * n for c, n in zip(terrain.position, normal))
    assert dot(sub(contact, top), normal) == pytest.approx(0.0, abs=1e-12)
    uphill = rotate(terrain.orientation, (1.0, 0.0, 0.0))
    assert uphill[2] == pytest.approx(math.sin(alpha), abs=1e-12)


def test_path_climbs_the_slope_and_turns_with_yaw() -> None:
    path = PathIntegrator()
    path.update(0, 0.0, 0.0, 0.0)
    path.update(5 * MS, 1.0, 0.0, 0.1)  # 1 m up a 0.1 rad slope
    assert path.contact == pytest.approx((math.cos(0.1), 0.0, math.sin(0.1)))
    path.update(10 * MS, 2.0, math.pi / 2, 0.0)  # then 1 m to the left on level ground
    assert path.contact == pytest.approx((math.cos(0.1), 1.0, math.sin(0.1)))
    assert len(path.trail) == 1  # one trail point per 100 ms of sample time


def test_estimate_reference_and_label() -> None:
    scene = scene_at(x=1.0, psi=0.1, alpha=0.05, psi_hat=0.12, x_hat=1.02, alpha_hat=0.04,
                     x_ref=1.5)
    ghost = scene.entity('estimate').boxes[0]
    assert pitch_of(ghost.orientation) == pytest.approx(0.12)
    assert ghost.color[3] < 1.0
    slope_line = scene.entity('estimate').lines[0].points
    direction = sub(slope_line[1], slope_line[0])
    assert math.atan2(direction[2], direction[0]) == pytest.approx(0.04)
    pole = scene.entity('reference').cylinders[0]
    along = rotate(slope_frame(0.05, 0.0), (1.0, 0.0, 0.0))
    assert dot(sub(pole.position, scene.follow[0]), along) == pytest.approx(0.5)
    text = scene.entity('label').texts[0].text
    assert 'psi +0.1000 rad (est. +0.1200)' in text and 'x_r +1.500' in text


def test_missing_inputs_draw_no_ghost_or_reference() -> None:
    scene = scene_at(x=0.0, psi=0.0)
    assert scene.entity('estimate').boxes == () and scene.entity('reference').cylinders == ()
    assert 'est. -' in scene.entity('label').texts[0].text


def feed(live: LiveScene, k: int, psi_hat: float | None = None) -> list:
    """Sample k (5 ms period) in the graph's order: truth, then estimate and reference."""
    ns = k * 5 * MS
    return (live.on_state(ns, 0.01 * k, 0.001 * k, 0.0) + live.on_slope(ns, 0.0)
            + live.on_estimate(ns, 0.01 * k, 0.001 * k if psi_hat is None else psi_hat)
            + live.on_slope_estimate(ns, 0.0) + live.on_reference(ns, 0.0))


def test_scene_schedule_and_restart() -> None:
    live = LiveScene(G, 20 * MS)
    drawn = [s.stamp_ns for k in range(12) for s in feed(live, k)]
    assert drawn == [0, 20 * MS, 40 * MS]
    feed(live, 0)  # a restarted simulator: stamps begin again
    assert live.restarts == 1 and len(live.path.trail) == 1
    with pytest.raises(ValueError):
        LiveScene(G, -1)


def test_a_scene_pairs_the_inputs_of_its_sample() -> None:
    """The estimate of sample k arriving after the truth of k + 1 still goes with sample k."""
    live = LiveScene(G, 0)
    assert live.on_state(0, 0.0, 0.3, 0.0) + live.on_slope(0, 0.0) == []
    assert live.on_state(5 * MS, 0.0, 0.2, 0.0) == []  # k = 0 still waits for its estimate
    assert live.on_slope(5 * MS, 0.0) == []
    scenes = (live.on_estimate(0, 0.0, 0.25) + live.on_slope_estimate(0, 0.0)
              + live.on_reference(0, 0.0))
    (scene,) = scenes
    assert scene.stamp_ns == 0
    assert pitch_of(scene.entity('robot').boxes[0].orientation) == pytest.approx(0.3)
    assert pitch_of(scene.entity('estimate').boxes[0].orientation) == pytest.approx(0.25)


def test_without_an_observer_the_robot_is_still_drawn() -> None:
    live = LiveScene(G, 0)
    drawn = [(k, s) for k in range(102) for s in live.on_state(k * 5 * MS, 0.0, 0.1, 0.0)]
    # Scene k waits for its estimate for MAX_WAIT_NS of sample time, then is drawn without.
    assert [(k, s.stamp_ns) for k, s in drawn] == [(101, 0)]
    assert drawn[0][1].entity('estimate').boxes == ()


def test_scene_update_and_markers_carry_the_same_primitives() -> None:
    scene = scene_at(x=1.0, psi=0.1, alpha=0.05, psi_hat=0.12, alpha_hat=0.04, x_ref=1.5)
    schema = SceneUpdate.get_schema()
    update = protobuf_class_from(schema.name, schema.data).FromString(scene_update(scene).encode())
    assert [e.id for e in update.entities] == list(ENTITY_IDS)
    for entity, decoded in zip(scene.entities, update.entities, strict=True):
        assert [tuple(getattr(c.pose.position, k) for k in 'xyz') for c in decoded.cubes] == [
            b.position for b in entity.boxes]
        assert [c.size.z for c in decoded.cylinders] == [c.height for c in entity.cylinders]
        assert [len(ln.points) for ln in decoded.lines] == [len(ln.points) for ln in entity.lines]
        assert [t.text for t in decoded.texts] == [t.text for t in entity.texts]
    markers = marker_array(scene).markers
    assert markers[0].action == Marker.DELETEALL
    for entity in scene.entities:
        mine = [m for m in markers[1:] if m.ns == entity.id]
        kinds = ([Marker.CUBE] * len(entity.boxes) + [Marker.CYLINDER] * len(entity.cylinders)
                 + [Marker.LINE_STRIP] * len(entity.lines)
                 + [Marker.TEXT_VIEW_FACING] * len(entity.texts))
        assert [m.type for m in mine] == kinds
        assert [m.id for m in mine] == list(range(len(kinds)))
    body = next(m for m in markers if m.ns == 'robot' and m.id == 0)
    box = scene.entity('robot').boxes[0]
    assert (body.pose.position.x, body.pose.position.y, body.pose.position.z) == box.position
    assert (body.scale.x, body.scale.y, body.scale.z) == box.size
    schema = FrameTransforms.get_schema()
    transforms = protobuf_class_from(schema.name, schema.data).FromString(
        follow_transform(scene).encode()).transforms
    assert [(t.parent_frame_id, t.child_frame_id) for t in transforms] == [
        ('world', 'base_footprint')]
    t = transforms[0].translation
    assert (t.x, t.y, t.z) == scene.follow[0]


@pytest.mark.parametrize('host', ['127.0.0.1', '::1', 'localhost', '0.0.0.0', 'robot-1.lan'])
def test_good_hosts(host: str) -> None:
    assert check_host(host) == host


def test_shipped_layout_is_the_generated_one_and_uses_the_channels() -> None:
    shipped = json.loads(layout.SOURCE_PATH.read_text())
    assert shipped == layout.build_layout()
    config = shipped['configById']

    def panels(node):
        return [node] if isinstance(node, str) else panels(node['first']) + panels(node['second'])

    assert sorted(panels(shipped['layout'])) == sorted(config)
    assert config[layout.THREE_D]['topics'] == {channels.SCENE: {'visible': True}}
    fields = {s.topic: s.fields for s in channels.SIGNALS}
    plotted = set()
    for pid in layout.PLOTS:
        for path in config[pid]['paths']:
            topic, field = path['value'].rsplit('.', 1)
            assert field in fields[topic], path['value']
            plotted.add(topic)
    assert plotted == set(fields)  # every signal channel is plotted


def test_render_draws_the_bridge_scenes(tmp_path) -> None:
    """The README picture's pipeline: offline samples -> LiveScene -> matplotlib."""
    from twsbr_foxglove import render

    scenes = render.scenes_of_scenario('paper_scenario_1', (0.03, 0.5))
    assert [s.stamp_ns for s in scenes] == [30_000_000, 500_000_000]
    box = scenes[0].entity('robot').boxes[0]
    corners = render.box_corners(box)
    centre = tuple(sum(c[i] for c in corners) / 8 for i in range(3))
    assert centre == pytest.approx(box.position)
    assert math.dist(corners[0], corners[7]) == pytest.approx(math.hypot(*box.size))
    out = render.render(scenes, tmp_path / 'scene.png', 'test')
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
