"""Offline runs of the closed loop of :mod:`twsbr_core.loop`: results and :func:`simulate`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from twsbr_core.loop import COLUMNS
from twsbr_core.scenario import Scenario


@dataclass
class SimulationResult:
    """Time series of one run: ``data[:, COLUMNS.index(name)]``, one row per control sample."""

    scenario: Scenario
    data: np.ndarray
    fell: bool
    wall_seconds: float

    def column(self, name: str) -> np.ndarray:
        return self.data[:, COLUMNS.index(name)]

    @property
    def sim_seconds(self) -> float:
        return float(self.data[-1, 0]) if len(self.data) else 0.0


def simulate(
    scenario: Scenario, progress: Callable[[float], None] | None = None
) -> SimulationResult:
    """Run ``scenario`` offline; ``progress(fraction)`` is called about 100 times.

    The loop of the module docstring, compiled: a batch of one robot
    (:func:`twsbr_offline.batch.simulate_batch`); a law that is not a kernel (``mpc``) runs
    on the classes instead (:func:`twsbr_offline.classloop.simulate_classes`).
    """
    from .batch import simulate_batch  # batch builds on this module
    from .classloop import COMPILED_LAWS, simulate_classes

    if scenario.controller.law not in COMPILED_LAWS:
        return simulate_classes(scenario, progress)

    segments = 100 if progress is not None else 1
    return next(iter(simulate_batch([scenario], progress, chunk_size=1, segments=segments)))
