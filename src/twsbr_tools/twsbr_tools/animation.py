"""An animated GIF of a run: the robot seen from the side, on its wheels, on the slope.

Drawn with pillow in a small indexed palette (fast, small files): the body is a bar from the
wheel axle, leaning by the pitch psi from the gravity vertical (forward = right); the wheel
carries a spoke that turns with x / R; the ground is inclined by the slope alpha and scrolls
under the robot (ticks every :data:`TICK_M`), which the camera follows; an orange mark on
the ground is the reference position x_r. One frame per ``1 / fps`` seconds of the run,
played in real time.

Columns used (SI): ``t``, ``x``, ``psi``, ``alpha`` and ``x_r``. Without ground truth (a real
robot's bag) the measured ``y_x``, ``y_psi`` and the estimate ``alpha_hat`` stand in, and
:attr:`Animation.sources` says so.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from twsbr_core.loop import FALL_PITCH
from twsbr_core.params import TABLE_1, RobotParameters

#: Frame size [px] and scale [px/m].
WIDTH, HEIGHT, SCALE = 360, 300, 150.0
#: Frames per second of run time (and of playback: real time) ...
FPS = 10.0
#: ... lowered for long runs to keep at most this many frames (size and time stay bounded).
MAX_FRAMES = 900
#: Ground tick spacing along the slope [m].
TICK_M = 0.25
#: Drawn body: a bar of this many times the axle-to-centre-of-mass distance L.
BODY_LENGTHS = 2.0
BODY_WIDTH_M = 0.12

_PALETTE = {  # index -> RGB
    'bg': (255, 255, 255), 'ground': (120, 120, 120), 'earth': (225, 222, 214),
    'body': (31, 119, 180), 'wheel': (40, 40, 40), 'spoke': (230, 230, 230),
    'text': (20, 20, 20), 'ref': (255, 127, 14), 'fell': (214, 39, 40), 'com': (255, 255, 255),
    'vertical': (170, 170, 170),
}
_INDEX = {name: i for i, name in enumerate(_PALETTE)}


@dataclass(frozen=True)
class Animation:
    """A rendered GIF.

    Attributes:
        gif: the GIF file's bytes.
        frames: number of frames.
        seconds: run time shown [s] (= playback time).
        sources: role -> column used (``position``, ``pitch``, ``slope``, ``reference``).
    """

    gif: bytes
    frames: int
    seconds: float
    sources: dict[str, str]


def _pick(series: Mapping[str, np.ndarray], *names: str) -> tuple[str | None, np.ndarray | None]:
    for name in names:
        values = series.get(name)
        if values is not None and np.isfinite(np.asarray(values, dtype=float)).any():
            return name, np.asarray(values, dtype=float)
    return None, None


def _resample(t: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    ok = np.isfinite(values)
    return np.interp(at, t[ok], values[ok]) if ok.any() else np.zeros_like(at)


def _palette() -> list[int]:
    flat = [c for rgb in _PALETTE.values() for c in rgb]
    return flat + [0] * (3 * 16 - len(flat))  # 16 entries: 4-bit GIF codes


def render_animation(
    series: Mapping[str, np.ndarray],
    robot: RobotParameters = TABLE_1,
    *,
    fps: float = FPS,
    fall_time_s: float | None = None,
) -> Animation | None:
    """The GIF of ``series``; None without a time axis, a position or a pitch to draw."""
    t = np.asarray(series.get('t', ()), dtype=float)
    x_name, x = _pick(series, 'x', 'y_x')
    psi_name, psi = _pick(series, 'psi', 'y_psi')
    if len(t) < 2 or x is None or psi is None:
        return None
    alpha_name, alpha = _pick(series, 'alpha', 'alpha_hat')
    ref_name, x_ref = _pick(series, 'x_r')
    fps = min(fps, MAX_FRAMES / max(float(t[-1] - t[0]), 1e-9))
    frame_t = np.arange(t[0], t[-1], 1.0 / fps)
    frame_t = np.append(frame_t, t[-1])  # the last state (e.g. the fall) is always shown
    xs, psis = _resample(t, x, frame_t), _resample(t, psi, frame_t)
    alphas = _resample(t, alpha, frame_t) if alpha is not None else np.zeros_like(frame_t)
    refs = _resample(t, x_ref, frame_t) if x_ref is not None else None
    font = ImageFont.load_default(size=13)
    palette = _palette()
    frames = []
    for k, tk in enumerate(frame_t):
        fell = fall_time_s is not None and tk >= fall_time_s
        frames.append(_frame(
            float(tk), float(xs[k]), float(psis[k]), float(alphas[k]),
            None if refs is None else float(refs[k]), robot, font, palette, fell,
        ))
    buffer = io.BytesIO()
    durations = [round(1000.0 / fps)] * len(frames)
    durations[-1] = 1500  # hold the last frame before the loop restarts
    frames[0].save(buffer, format='GIF', save_all=True, append_images=frames[1:],
                   duration=durations, loop=0)
    sources = {'position': x_name, 'pitch': psi_name,
               'slope': alpha_name or 'none (drawn flat)', 'reference': ref_name or 'none'}
    return Animation(buffer.getvalue(), len(frames), float(frame_t[-1] - frame_t[0]),
                     {k: str(v) for k, v in sources.items()})


def _frame(
    t: float, x: float, psi: float, alpha: float, x_ref: float | None,
    robot: RobotParameters, font: ImageFont.ImageFont, palette: list[int], fell: bool,
) -> Image.Image:
    image = Image.new('P', (WIDTH, HEIGHT), _INDEX['bg'])
    image.putpalette(palette)
    draw = ImageDraw.Draw(image)
    cx, cy = WIDTH / 2, HEIGHT * 0.8

    def px(u: float, v: float) -> tuple[float, float]:
        """World (metres, camera at the wheel's contact point, z up) -> pixels."""
        return cx + u * SCALE, cy - v * SCALE

    along = (math.cos(alpha), math.sin(alpha))  # down the slope -> up the slope (forward)
    normal = (-math.sin(alpha), math.cos(alpha))
    reach = WIDTH / SCALE  # ground drawn beyond both edges
    g0 = (-reach * along[0], -reach * along[1])
    g1 = (reach * along[0], reach * along[1])
    draw.polygon([px(*g0), px(*g1), px(g1[0], -reach), px(g0[0], -reach)], fill=_INDEX['earth'])
    draw.line([px(*g0), px(*g1)], fill=_INDEX['ground'], width=2)
    first = math.ceil((x - reach) / TICK_M)
    for k in range(first, first + int(2 * reach / TICK_M) + 2):
        s = k * TICK_M - x
        base = (s * along[0], s * along[1])
        tip = (base[0] - 0.05 * normal[0], base[1] - 0.05 * normal[1])
        draw.line([px(*base), px(*tip)], fill=_INDEX['ground'], width=1)
    if x_ref is not None:
        s = min(max(x_ref - x, -0.95 * reach / 2), 0.95 * reach / 2)
        base = (s * along[0], s * along[1])
        left = (base[0] - 0.04 * along[0] - 0.07 * normal[0],
                base[1] - 0.04 * along[1] - 0.07 * normal[1])
        right = (base[0] + 0.04 * along[0] - 0.07 * normal[0],
                 base[1] + 0.04 * along[1] - 0.07 * normal[1])
        draw.polygon([px(*base), px(*left), px(*right)], fill=_INDEX['ref'])

    radius = robot.R
    axle = (radius * normal[0], radius * normal[1])
    lean = max(min(psi, math.pi / 2), -math.pi / 2)  # a fallen body lies on the ground
    up = (math.sin(lean), math.cos(lean))
    side = (up[1] * BODY_WIDTH_M / 2, -up[0] * BODY_WIDTH_M / 2)
    top = (axle[0] + BODY_LENGTHS * robot.L * up[0], axle[1] + BODY_LENGTHS * robot.L * up[1])
    body = [(axle[0] + side[0], axle[1] + side[1]), (top[0] + side[0], top[1] + side[1]),
            (top[0] - side[0], top[1] - side[1]), (axle[0] - side[0], axle[1] - side[1])]
    ax, ay = px(*axle)
    length = BODY_LENGTHS * robot.L * SCALE
    for k in range(0, int(length), 8):  # the gravity vertical through the axle (psi = 0)
        draw.line([(ax, ay - k), (ax, ay - k - 4)], fill=_INDEX['vertical'], width=1)
    colour = _INDEX['fell'] if fell else _INDEX['body']
    draw.polygon([px(*p) for p in body], fill=colour)
    com = (axle[0] + robot.L * up[0], axle[1] + robot.L * up[1])
    r_com = 0.025 * SCALE
    cxp, cyp = px(*com)
    draw.ellipse([cxp - r_com, cyp - r_com, cxp + r_com, cyp + r_com], fill=_INDEX['com'])
    r_px = radius * SCALE
    draw.ellipse([ax - r_px, ay - r_px, ax + r_px, ay + r_px], fill=_INDEX['wheel'])
    turn = -x / radius + alpha  # rolling without slip: the spoke turns clockwise going forward
    draw.line([(ax, ay), (ax + 0.85 * r_px * math.cos(turn), ay - 0.85 * r_px * math.sin(turn))],
              fill=_INDEX['spoke'], width=3)

    lines = [f't = {t:6.2f} s', f'psi = {psi:+.3f} rad', f'alpha = {alpha:+.3f} rad']
    if x_ref is not None:
        lines.append(f'x - x_r = {x - x_ref:+.3f} m')
    draw.multiline_text((8, 6), '\n'.join(lines), fill=_INDEX['text'], font=font, spacing=4)
    if fell:
        draw.text((WIDTH - 130, 6), f'FELL (|psi| > {FALL_PITCH:g})', fill=_INDEX['fell'],
                  font=font)
    return image
