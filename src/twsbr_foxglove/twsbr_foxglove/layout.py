"""The shipped Foxglove layout (``share/twsbr_foxglove/layout.json``), built from the channels.

The file is the JSON the Foxglove app exports and imports (Layouts -> Import from file:
``configById``, ``layout``, ``globalVariables``, ``userNodes``, ``playbackConfig``, the form
foxglove-sdk's examples ship): a 3D panel on :data:`~.channels.SCENE` whose camera follows
``base_footprint``, and four plots (pitch, position, slope, torques) of the signal channels.

``python -m twsbr_foxglove.layout [PATH]`` writes it (default: the package source's
``layout.json``); a test checks that the shipped file equals :func:`build_layout`.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import channels
from .scene import FOLLOW_FRAME, FRAME

SOURCE_PATH = Path(__file__).resolve().parents[1] / 'layout.json'
THREE_D = '3D!twsbr'
#: Plot panel id -> (title, [(signal, field, label, color)]).
PLOTS: dict[str, tuple[str, list[tuple[channels.Signal, str, str, str]]]] = {
    'Plot!pitch': ('pitch [rad]', [
        (channels.PITCH, 'value', 'psi (true)', '#e8803a'),
        (channels.PITCH_ESTIMATE, 'value', 'psi-hat', '#3a86e8'),
    ]),
    'Plot!x': ('position [m]', [
        (channels.X, 'value', 'x (true)', '#e8803a'),
        (channels.X_REFERENCE, 'value', 'x_r', '#2fbf4f'),
    ]),
    'Plot!slope': ('slope [rad]', [
        (channels.SLOPE, 'value', 'alpha (true)', '#e8803a'),
        (channels.SLOPE_ESTIMATE, 'value', 'alpha-hat', '#3a86e8'),
    ]),
    'Plot!torques': ('wheel torques [N m]', [
        (channels.TORQUES, 'C_L', 'C_L', '#d94c8a'),
        (channels.TORQUES, 'C_R', 'C_R', '#8a4cd9'),
    ]),
}


def _plot(title: str, series: list[tuple[channels.Signal, str, str, str]]) -> dict[str, Any]:
    return {
        'foxglovePanelTitle': title,
        'paths': [
            {'value': f'{signal.topic}.{field}', 'enabled': True, 'label': label,
             'color': color, 'timestampMethod': 'receiveTime'}
            for signal, field, label, color in series
        ],
        'showLegend': True,
        'legendDisplay': 'floating',
        'showXAxisLabels': True,
        'showYAxisLabels': True,
        'isSynced': True,
        'xAxisVal': 'timestamp',
        'timeWindowMode': 'sliding',
        'followingViewWidth': 20,
    }


def _three_d() -> dict[str, Any]:
    return {
        'foxglovePanelTitle': 'twsbr (ghost: estimate)',
        'cameraState': {
            'perspective': True, 'distance': 3.5, 'phi': 70, 'thetaOffset': -60,
            'target': [0, 0, 0.4], 'targetOffset': [0, 0, 0],
            'targetOrientation': [0, 0, 0, 1], 'fovy': 45, 'near': 0.05, 'far': 500,
        },
        'followMode': 'follow-position',
        'followTf': FOLLOW_FRAME,
        'scene': {'transforms': {'visible': False}},
        'transforms': {},
        'topics': {channels.SCENE: {'visible': True}},
        'layers': {
            'grid': {
                'visible': True, 'frameLocked': True, 'label': 'Grid', 'instanceId': 'grid',
                'layerId': 'foxglove.Grid', 'frameId': FRAME, 'size': 20, 'divisions': 40,
                'lineWidth': 1, 'color': '#248eff', 'position': [0, 0, 0],
                'rotation': [0, 0, 0],
            },
        },
        'publish': {'type': 'point'},
    }


def build_layout() -> dict[str, Any]:
    """The layout as a JSON-ready dict."""
    config: dict[str, Any] = {THREE_D: _three_d()}
    config.update({pid: _plot(title, series) for pid, (title, series) in PLOTS.items()})
    return {
        'configById': config,
        'globalVariables': {},
        'userNodes': {},
        'playbackConfig': {'speed': 1},
        'layout': {
            'direction': 'row',
            'splitPercentage': 55,
            'first': THREE_D,
            'second': {
                'direction': 'column',
                'first': {'direction': 'column', 'first': 'Plot!pitch', 'second': 'Plot!x'},
                'second': {'direction': 'column', 'first': 'Plot!slope',
                           'second': 'Plot!torques'},
            },
        },
    }


def layout_text() -> str:
    return json.dumps(build_layout(), indent=2) + '\n'


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    path = Path(args[0]) if args else SOURCE_PATH
    path.write_text(layout_text())
    print(f'wrote {path}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
