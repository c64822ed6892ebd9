"""The Foxglove channels of ``twsbr-foxglove``: names, sources, units, JSON schemas.

One table, read by the bridge (what it advertises and logs), the layout (what it plots) and the
tests. Every signal message is JSON ``{"timestamp": {"sec", "nsec"}, <fields>}`` with the
stamp of the ROS sample it comes from, which is also the message's log time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: foxglove.SceneUpdate: the robot in 3D (entities of :mod:`.scene`).
SCENE = '/scene'
#: foxglove.FrameTransforms: world -> base_footprint, which the layout's 3D camera follows.
TRANSFORMS = '/tf'
#: visualization_msgs/MarkerArray on the ROS side (relative: follows the node's namespace).
ROBOT_MARKERS = 'robot_markers'


@dataclass(frozen=True)
class Signal:
    """A plottable channel: ``topic`` with number ``fields`` [``unit``] from ``source``."""

    topic: str
    fields: tuple[str, ...]
    unit: str
    source: str
    description: str

    @property
    def schema(self) -> dict[str, Any]:
        """JSON schema of the channel's messages."""
        stamp = {
            'type': 'object',
            'properties': {'sec': {'type': 'integer'}, 'nsec': {'type': 'integer'}},
        }
        props: dict[str, Any] = {'timestamp': stamp}
        props.update({f: {'type': 'number', 'description': f'[{self.unit}]'} for f in self.fields})
        name = ''.join(part.capitalize() for part in self.topic.strip('/').split('_'))
        return {
            'title': f'twsbr.{name}', 'description': self.description, 'type': 'object',
            'properties': props, 'required': ['timestamp', *self.fields],
        }

    @property
    def metadata(self) -> dict[str, str]:
        return {'unit': self.unit, 'source': self.source}


PITCH = Signal('/pitch', ('value',), 'rad', 'ground_truth/state position[1]',
               'True body pitch psi from the gravity vertical, positive leaning forward')
PITCH_ESTIMATE = Signal('/pitch_estimate', ('value',), 'rad', 'estimated_state position[1]',
                        'Pitch estimate psi-hat of observer (7)')
X = Signal('/x', ('value',), 'm', 'ground_truth/state position[0]',
           'True travel x of the axle along the slope')
X_REFERENCE = Signal('/x_reference', ('value',), 'm', 'reference points[0].positions[0]',
                     'Position reference x_r')
SLOPE = Signal('/slope', ('value',), 'rad', 'ground_truth/slope position[0]',
               'True slope alpha, positive uphill')
SLOPE_ESTIMATE = Signal('/slope_estimate', ('value',), 'rad', 'estimated_slope position[0]',
                        'Slope estimate alpha-hat of observer (7)')
TORQUES = Signal('/torques', ('C_L', 'C_R', 'C_psi', 'C_delta'), 'N m', 'control_effort effort',
                 'Applied wheel torques C_L, C_R and C_psi = (C_L + C_R) / 2, '
                 'C_delta = (C_R - C_L) / 2')

SIGNALS: tuple[Signal, ...] = (PITCH, PITCH_ESTIMATE, X, X_REFERENCE, SLOPE, SLOPE_ESTIMATE,
                               TORQUES)
