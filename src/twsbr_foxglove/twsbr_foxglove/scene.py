"""The robot's 3D scene as plain primitives: one geometry for every way it is shown.

No ROS and no Foxglove here: :mod:`.foxglove_out` turns a :class:`Scene` into a
``foxglove.SceneUpdate``, :mod:`.markers` into a ``visualization_msgs/MarkerArray`` and
:mod:`.render` into a matplotlib picture, so all three show the same thing.

Frame ``world`` (REP 103): z up against gravity; the robot starts at the origin heading +x.
The model's terrain is a slope along the direction of travel (README, conventions), so the
scene integrates the path from the samples it sees: the wheel contact point moves by
``dx * s(alpha, delta)`` per sample, ``s`` the uphill-forward unit vector of the slope under a
robot heading ``delta``; the positions are relative to the first sample the viewer saw.

Drawn (entity ids): ``terrain`` (a patch of the slope plane under the robot), ``robot`` (body
and wheels at the true pitch, a spoke per wheel turning with x / R), ``estimate`` (a ghost body
at psi-hat, placed at x-hat, and a line along the estimated slope alpha-hat), ``reference``
(a pole at x_r), ``trail`` (the path travelled) and ``label`` (the numbers).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field

from twsbr_core.params import RobotParameters

Vec3 = tuple[float, float, float]
#: Unit quaternion (x, y, z, w).
Quat = tuple[float, float, float, float]
#: RGBA, each 0..1.
Rgba = tuple[float, float, float, float]

FRAME = 'world'
#: Frame that follows the robot (contact point, heading); the layout's camera follows it.
FOLLOW_FRAME = 'base_footprint'
ENTITY_IDS = ('terrain', 'robot', 'estimate', 'reference', 'trail', 'label')

BODY_COLOR: Rgba = (0.85, 0.45, 0.15, 1.0)
GHOST_COLOR: Rgba = (0.2, 0.5, 1.0, 0.35)
WHEEL_COLOR: Rgba = (0.15, 0.15, 0.15, 1.0)
SPOKE_COLOR: Rgba = (0.95, 0.95, 0.95, 1.0)
TERRAIN_COLOR: Rgba = (0.55, 0.6, 0.5, 0.8)
REFERENCE_COLOR: Rgba = (0.1, 0.75, 0.25, 1.0)
TRAIL_COLOR: Rgba = (0.95, 0.7, 0.1, 1.0)
LABEL_COLOR: Rgba = (1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Box:
    """A box centred at ``position``; ``size`` along its local x, y, z [m]."""

    position: Vec3
    orientation: Quat
    size: Vec3
    color: Rgba


@dataclass(frozen=True)
class Cylinder:
    """A cylinder centred at ``position``, its axis along the local z [m]."""

    position: Vec3
    orientation: Quat
    diameter: float
    height: float
    color: Rgba


@dataclass(frozen=True)
class LineStrip:
    """Points in the scene frame joined in order; ``width`` [m]."""

    points: tuple[Vec3, ...]
    width: float
    color: Rgba


@dataclass(frozen=True)
class Text:
    """A camera-facing label; ``height`` of one line [m]."""

    position: Vec3
    text: str
    height: float
    color: Rgba


@dataclass(frozen=True)
class Entity:
    """One named group of primitives; a new scene replaces the entity with the same id."""

    id: str
    boxes: tuple[Box, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    lines: tuple[LineStrip, ...] = ()
    texts: tuple[Text, ...] = ()


@dataclass(frozen=True)
class Scene:
    """Everything drawn at ``stamp_ns`` (a sample stamp) in :data:`FRAME`.

    ``follow`` is the pose of :data:`FOLLOW_FRAME` in :data:`FRAME` (contact point, heading).
    """

    stamp_ns: int
    entities: tuple[Entity, ...]
    follow: tuple[Vec3, Quat]
    frame_id: str = FRAME

    def entity(self, entity_id: str) -> Entity:
        return next(e for e in self.entities if e.id == entity_id)


@dataclass(frozen=True)
class Geometry:
    """Dimensions drawn [m]: R, L, D from Table 1, the rest only for the picture.

    The body is a box from the axle to 2 L along its axis (centre of mass at L), as wide as
    the space between the wheels; the wheels (diameter 2 R) sit at +-D/2 on the axle.
    """

    R: float
    L: float
    D: float
    wheel_width: float = 0.05
    body_depth: float = 0.12
    terrain_size: tuple[float, float] = (2.4, 1.2)

    @classmethod
    def from_params(cls, params: RobotParameters | None = None) -> Geometry:
        p = params or RobotParameters()
        return cls(R=p.R, L=p.L, D=p.D)

    @property
    def body_width(self) -> float:
        return max(self.D - 2.0 * self.wheel_width - 0.02, 0.05)


# --- rotations -------------------------------------------------------------------------------
def quat_mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product a * b (apply b first, then a)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def quat_axis(axis: str, angle: float) -> Quat:
    """Rotation by ``angle`` [rad] about the unit axis ``'x'``, ``'y'`` or ``'z'``."""
    s, c = math.sin(angle / 2.0), math.cos(angle / 2.0)
    return {'x': (s, 0.0, 0.0, c), 'y': (0.0, s, 0.0, c), 'z': (0.0, 0.0, s, c)}[axis]


def rotate(q: Quat, v: Vec3) -> Vec3:
    """``v`` rotated by the unit quaternion ``q``."""
    x, y, z, w = q
    # v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    return (
        v[0] + w * tx + (y * tz - z * ty),
        v[1] + w * ty + (z * tx - x * tz),
        v[2] + w * tz + (x * ty - y * tx),
    )


def pitch_of(q: Quat) -> float:
    """Pitch [rad] of an orientation Rz(yaw) Ry(pitch) (the inverse of how bodies are built)."""
    x, y, z, w = q
    return math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))


def _add(a: Vec3, b: Vec3, k: float = 1.0) -> Vec3:
    return (a[0] + k * b[0], a[1] + k * b[1], a[2] + k * b[2])


def heading(delta: float) -> Quat:
    """Orientation of a robot with yaw ``delta`` [rad] on level ground."""
    return quat_axis('z', delta)


def slope_frame(alpha: float, delta: float) -> Quat:
    """Orientation of the slope plane under a robot heading ``delta``: x forward along the
    slope (uphill for ``alpha`` > 0 [rad]), z its normal."""
    return quat_mul(heading(delta), quat_axis('y', -alpha))


def body_frame(psi: float, delta: float) -> Quat:
    """Body orientation: pitch ``psi`` [rad] from the gravity vertical, positive forward."""
    return quat_mul(heading(delta), quat_axis('y', psi))


# --- the scene -------------------------------------------------------------------------------
@dataclass
class Latest:
    """The latest value of every input [SI]; ``None`` until one arrived."""

    x: float | None = None
    psi: float | None = None
    delta: float = 0.0
    alpha: float | None = None
    x_hat: float | None = None
    psi_hat: float | None = None
    alpha_hat: float | None = None
    x_ref: float | None = None


@dataclass
class PathIntegrator:
    """Contact point of the wheels in :data:`FRAME`, integrated from x, delta and alpha.

    The first sample places the robot at ``x * s(alpha, delta)`` (so a straight run on level
    ground has the contact point at (x, 0, 0)). The trail keeps one point per
    ``trail_period_ns`` of sample time, at most ``trail_points``.
    """

    trail_period_ns: int = 100_000_000
    trail_points: int = 600
    contact: Vec3 | None = None
    _x: float = 0.0
    _next_trail_ns: int = 0
    trail: deque[Vec3] = field(default_factory=deque)

    def update(self, stamp_ns: int, x: float, delta: float, alpha: float) -> Vec3:
        s = rotate(slope_frame(alpha, delta), (1.0, 0.0, 0.0))
        if self.contact is None:
            self.contact = (x * s[0], x * s[1], x * s[2])
        else:
            self.contact = _add(self.contact, s, x - self._x)
        self._x = x
        if stamp_ns >= self._next_trail_ns:
            self.trail.append(self.contact)
            while len(self.trail) > self.trail_points:
                self.trail.popleft()
            self._next_trail_ns = stamp_ns + self.trail_period_ns
        return self.contact


def _fmt(value: float | None, spec: str) -> str:
    return '-' if value is None else format(value, spec)


def build_scene(
    stamp_ns: int, latest: Latest, contact: Vec3, trail: tuple[Vec3, ...], geometry: Geometry
) -> Scene:
    """The scene of one sample: ``latest`` values, wheel ``contact`` point, ``trail``."""
    g = geometry
    x = latest.x or 0.0
    psi = latest.psi or 0.0
    delta = latest.delta
    alpha = latest.alpha or 0.0
    q_h = heading(delta)
    q_s = slope_frame(alpha, delta)
    along = rotate(q_s, (1.0, 0.0, 0.0))  # forward along the slope
    normal = rotate(q_s, (0.0, 0.0, 1.0))
    lateral = rotate(q_h, (0.0, 1.0, 0.0))  # the axle direction, left positive
    axle = _add(contact, normal, g.R)

    def body(center_axle: Vec3, pitch: float, color: Rgba) -> Box:
        q_b = body_frame(pitch, delta)
        return Box(
            _add(center_axle, rotate(q_b, (0.0, 0.0, 1.0)), g.L), q_b,
            (g.body_depth, g.body_width, 2.0 * g.L), color,
        )

    # Wheels: cylinder axis (local z) along the axle; the spoke turns with the rolling angle.
    roll = x / g.R
    q_wheel = quat_mul(q_h, quat_axis('x', math.pi / 2.0))
    q_spoke = quat_mul(q_h, quat_axis('y', roll))
    wheels, spokes = [], []
    for side in (1.0, -1.0):
        center = _add(axle, lateral, side * g.D / 2.0)
        wheels.append(Cylinder(center, q_wheel, 2.0 * g.R, g.wheel_width, WHEEL_COLOR))
        spokes.append(Box(
            _add(center, lateral, side * (g.wheel_width / 2.0 + 0.003)), q_spoke,
            (1.8 * g.R, 0.004, 0.025), SPOKE_COLOR,
        ))
    robot = Entity('robot', boxes=(body(axle, psi, BODY_COLOR), *spokes), cylinders=tuple(wheels))

    estimate = Entity('estimate')
    if latest.psi_hat is not None:
        contact_hat = _add(contact, along, (latest.x_hat if latest.x_hat is not None else x) - x)
        lines: tuple[LineStrip, ...] = ()
        if latest.alpha_hat is not None:
            s_hat = rotate(slope_frame(latest.alpha_hat, delta), (1.0, 0.0, 0.0))
            mid = _add(contact_hat, normal, 0.004)
            lines = (LineStrip((_add(mid, s_hat, -0.9), _add(mid, s_hat, 0.9)), 0.012,
                               GHOST_COLOR[:3] + (1.0,)),)
        estimate = Entity(
            'estimate', boxes=(body(_add(contact_hat, normal, g.R), latest.psi_hat, GHOST_COLOR),),
            lines=lines,
        )

    reference = Entity('reference')
    if latest.x_ref is not None:
        foot = _add(contact, along, latest.x_ref - x)
        reference = Entity('reference', cylinders=(
            Cylinder(_add(foot, normal, 0.15), q_s, 0.02, 0.3, REFERENCE_COLOR),
        ))

    terrain = Entity('terrain', boxes=(
        Box(_add(contact, normal, -0.005), q_s, (*g.terrain_size, 0.01), TERRAIN_COLOR),
    ))
    lifted = tuple((p[0], p[1], p[2] + 0.003) for p in trail)
    trail_entity = Entity(
        'trail', lines=(LineStrip(lifted, 0.01, TRAIL_COLOR),) if len(lifted) >= 2 else ()
    )
    text = (
        f't {stamp_ns * 1e-9:.2f} s\n'
        f'psi {_fmt(latest.psi, "+.4f")} rad (est. {_fmt(latest.psi_hat, "+.4f")})\n'
        f'alpha {_fmt(latest.alpha, "+.4f")} rad (est. {_fmt(latest.alpha_hat, "+.4f")})\n'
        f'x {_fmt(latest.x, "+.3f")} m (x_r {_fmt(latest.x_ref, "+.3f")})'
    )
    label = Entity('label', texts=(
        Text(_add(axle, (0.0, 0.0, 1.0), 2.0 * g.L + 0.35), text, 0.06, LABEL_COLOR),
    ))
    return Scene(
        stamp_ns, (terrain, robot, estimate, reference, trail_entity, label), (contact, q_h)
    )


@dataclass
class _Pending:
    """A due scene waiting for the other inputs of its sample."""

    stamp_ns: int
    latest: Latest
    contact: Vec3
    trail: tuple[Vec3, ...]
    missing: set[str]


#: Inputs a scene waits for, besides the true state that makes it due.
SCENE_INPUTS = ('slope', 'estimate', 'slope_estimate', 'reference')
#: A scene still missing inputs this long [ns of sample time] after it fell due is drawn as
#: it stands (e.g. no observer running).
MAX_WAIT_NS = 500_000_000


class LiveScene:
    """Pairs the inputs of one sample into its scene (pure; the bridge feeds it).

    A scene is due at the first true (or measured) state of every ``scene_period_ns`` of
    sample time (bins ``stamp // period``; 0: every sample). It is drawn once the slope,
    estimate, slope estimate and reference with the same stamp have arrived, as the controller
    pairs its inputs, so the ghost shows psi-hat of that very sample; scenes come out in stamp
    order. An input that skips the stamp (a lost message) fills in with its next value; an
    input that does not come within :data:`MAX_WAIT_NS` of sample time (no observer running)
    is drawn as it last was, or not at all. A stamp earlier than the last one (a restarted
    simulator) starts the path again.

    Every ``on_*`` method returns the scenes that became complete (usually none or one).
    """

    def __init__(self, geometry: Geometry, scene_period_ns: int) -> None:
        if scene_period_ns < 0:
            raise ValueError(f'scene period must be >= 0 ns, got {scene_period_ns}')
        self.geometry = geometry
        self.scene_period_ns = scene_period_ns
        self.latest = Latest()
        self.path = PathIntegrator()
        self._stamps: dict[str, int] = {}  # input -> stamp of its latest value
        self._pending: deque[_Pending] = deque()
        self._last_stamp: int | None = None
        self._last_bin: int | None = None
        self.restarts = 0

    def _ready(self) -> list[Scene]:
        """The scenes at the head of the queue that are complete or waited long enough."""
        out = []
        newest = self._last_stamp if self._last_stamp is not None else 0
        while self._pending and (not self._pending[0].missing
                                 or newest - self._pending[0].stamp_ns > MAX_WAIT_NS):
            p = self._pending.popleft()
            out.append(build_scene(p.stamp_ns, p.latest, p.contact, p.trail, self.geometry))
        return out

    def _input(self, name: str, stamp_ns: int, **values: float) -> list[Scene]:
        for key, value in values.items():
            setattr(self.latest, key, value)
        self._stamps[name] = stamp_ns
        for p in self._pending:
            if name in p.missing and stamp_ns >= p.stamp_ns:
                for key, value in values.items():
                    setattr(p.latest, key, value)
                p.missing.discard(name)
        return self._ready()

    def on_state(self, stamp_ns: int, x: float, psi: float, delta: float) -> list[Scene]:
        """A true (or measured) state [m, rad, rad] stamped ``stamp_ns``."""
        if self._last_stamp is not None and stamp_ns < self._last_stamp:
            self.path = PathIntegrator()
            self._last_bin = None
            self._pending.clear()
            self.restarts += 1
        self._last_stamp = stamp_ns
        self.latest.x, self.latest.psi, self.latest.delta = x, psi, delta
        contact = self.path.update(stamp_ns, x, delta, self.latest.alpha or 0.0)
        bin_ = stamp_ns // self.scene_period_ns if self.scene_period_ns else stamp_ns
        if self._last_bin is None or bin_ > self._last_bin:
            self._last_bin = bin_
            missing = {n for n in SCENE_INPUTS if self._stamps.get(n) != stamp_ns}
            self._pending.append(_Pending(stamp_ns, dataclasses.replace(self.latest), contact,
                                          tuple(self.path.trail), missing))
        return self._ready()

    def on_slope(self, stamp_ns: int, alpha: float) -> list[Scene]:
        return self._input('slope', stamp_ns, alpha=alpha)

    def on_estimate(self, stamp_ns: int, x_hat: float, psi_hat: float) -> list[Scene]:
        return self._input('estimate', stamp_ns, x_hat=x_hat, psi_hat=psi_hat)

    def on_slope_estimate(self, stamp_ns: int, alpha_hat: float) -> list[Scene]:
        return self._input('slope_estimate', stamp_ns, alpha_hat=alpha_hat)

    def on_reference(self, stamp_ns: int, x_ref: float) -> list[Scene]:
        return self._input('reference', stamp_ns, x_ref=x_ref)
