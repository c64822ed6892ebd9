"""Offline picture of the bridge's scene (the README's figure): matplotlib, not Foxglove.

``python -m twsbr_foxglove.render [--out docs/figures/foxglove_scene.png]`` runs paper scenario
1 offline, feeds its samples through :class:`~.scene.LiveScene` in the order the bridge gets
them (true state and slope of a sample, then its estimates and reference), and draws the
primitives of the scenes at two instants with matplotlib's 3D axes: every box, cylinder, line
and label the bridge sends as ``foxglove.SceneUpdate``. Foxglove's own renderer (lighting,
grid, camera) looks different; the geometry is the same.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from .scene import Box, Cylinder, Geometry, LiveScene, Scene, Vec3, rotate

DEFAULT_OUT = Path('docs/figures/foxglove_scene.png')
#: Instants drawn [s]: the violent start (estimate far from the truth), and on the slope.
INSTANTS = (0.03, 24.0)


def box_corners(box: Box) -> list[Vec3]:
    """The 8 corners of ``box`` in the scene frame (order: x, y, z sign bits)."""
    hx, hy, hz = (s / 2.0 for s in box.size)
    corners = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                d = rotate(box.orientation, (sx * hx, sy * hy, sz * hz))
                corners.append(tuple(p + q for p, q in zip(box.position, d)))
    return corners


def box_faces(box: Box) -> list[list[Vec3]]:
    c = box_corners(box)
    quads = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
    return [[c[i] for i in q] for q in quads]


def cylinder_faces(cyl: Cylinder, segments: int = 24) -> list[list[Vec3]]:
    """Side quads and the two end caps of ``cyl`` as polygons."""
    r, h = cyl.diameter / 2.0, cyl.height / 2.0

    def point(angle: float, z: float) -> Vec3:
        d = rotate(cyl.orientation, (r * math.cos(angle), r * math.sin(angle), z))
        return tuple(p + q for p, q in zip(cyl.position, d))

    angles = [2.0 * math.pi * i / segments for i in range(segments + 1)]
    sides = [[point(a, -h), point(b, -h), point(b, h), point(a, h)]
             for a, b in zip(angles, angles[1:])]
    return [*sides, [point(a, -h) for a in angles], [point(a, h) for a in angles]]


def draw(ax, scene: Scene, half_width: float = 1.0) -> None:  # noqa: ANN001 (Axes3D)
    """Draw every primitive of ``scene`` on the 3D axes ``ax`` around the robot."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    # One collection for every face: matplotlib depth-sorts faces within a collection, but
    # whole collections against each other (the terrain would hide the wheels).
    cx, cy, cz = scene.follow[0]
    faces, colors = [], []
    for entity in scene.entities:
        for box in entity.boxes:
            faces += box_faces(box)
            colors += [box.color] * 6
        for cyl in entity.cylinders:
            cyl_faces = cylinder_faces(cyl)
            faces += cyl_faces
            colors += [cyl.color] * len(cyl_faces)
        for line in entity.lines:
            # matplotlib does not clip 3D lines to the axes: keep the part in view.
            kept = [p for p in line.points
                    if abs(p[0] - cx) <= half_width and abs(p[1] - cy) <= half_width]
            if len(kept) < 2:
                continue
            xs, ys, zs = zip(*kept)
            ax.plot(xs, ys, zs, color=line.color, linewidth=2.0, zorder=10)
        for text in entity.texts:
            ax.text(*text.position, text.text, fontsize=7, family='monospace', ha='center',
                    va='bottom', color='black')
    ax.add_collection3d(Poly3DCollection(faces, facecolors=colors, edgecolors=(0, 0, 0, 0.15),
                                         linewidths=0.2))
    ax.set_xlim(cx - half_width, cx + half_width)
    ax.set_ylim(cy - half_width, cy + half_width)
    ax.set_zlim(cz - 0.2, cz - 0.2 + 2.0 * half_width)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.view_init(elev=18, azim=-62)


def scenes_of_scenario(name: str, instants: Sequence[float]) -> list[Scene]:
    """The bridge's scenes at ``instants`` [s] of an offline run of scenario ``name``."""
    from twsbr_core.scenario import load_scenario
    from twsbr_offline.simulation import simulate

    scenario = load_scenario(name).with_overrides(duration=max(instants) + 0.01)
    result = simulate(scenario)
    col = {c: result.column(c) for c in ('t', 'x', 'psi', 'delta', 'alpha', 'x_hat',
                                          'psi_hat', 'alpha_hat', 'x_r')}
    live = LiveScene(Geometry.from_params(scenario.true_robot), 0)
    scenes: list[Scene] = []
    for k, t in enumerate(col['t']):
        ns = round(t * 1e9)
        scenes += live.on_state(ns, float(col['x'][k]), float(col['psi'][k]),
                                float(col['delta'][k]))
        scenes += live.on_slope(ns, float(col['alpha'][k]))
        scenes += live.on_estimate(ns, float(col['x_hat'][k]), float(col['psi_hat'][k]))
        scenes += live.on_slope_estimate(ns, float(col['alpha_hat'][k]))
        scenes += live.on_reference(ns, float(col['x_r'][k]))
    by_stamp = {s.stamp_ns: s for s in scenes}
    scenes = [by_stamp[round(t * 1e9)] for t in instants]
    return scenes


def render(scenes: Sequence[Scene], out: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(5.0 * len(scenes), 5.4))
    for i, scene in enumerate(scenes, start=1):
        ax = fig.add_subplot(1, len(scenes), i, projection='3d')
        draw(ax, scene)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m twsbr_foxglove.render', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--out', type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    scenes = scenes_of_scenario('paper_scenario_1', INSTANTS)
    title = ('twsbr-foxglove scene, drawn with matplotlib from the SceneUpdate primitives; '
             'paper_scenario_1 offline.\nOrange: body at the true pitch; blue ghost: at the '
             'pitch estimate; blue line: estimated slope; green pole: x_r; yellow: path')
    print(f'wrote {render(scenes, args.out, title)}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
