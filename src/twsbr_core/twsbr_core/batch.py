"""Batch simulation: many scenarios (robots) at once, for Monte Carlo.

Interface (stable): :func:`simulate_batch` takes a sequence of scenarios and yields one
:class:`~twsbr_core.simulation.SimulationResult` per scenario, in order, so a caller can turn
each into metrics and drop its time series (1000 runs x 60 s do not fit in memory at once).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

from .scenario import Scenario
from .simulation import SimulationResult, simulate


def simulate_batch(
    scenarios: Sequence[Scenario],
    progress: Callable[[float], None] | None = None,
    chunk_size: int = 64,
) -> Iterator[SimulationResult]:
    """Run every scenario; yield their results in order; ``progress(fraction)`` as they finish."""
    del chunk_size  # robots simulated together; this version runs them one after another
    total = len(scenarios)
    for i, scenario in enumerate(scenarios):
        yield simulate(scenario)
        if progress is not None:
            progress((i + 1) / total)
