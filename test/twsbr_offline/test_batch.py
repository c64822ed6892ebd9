"""The compiled loop (simulate / simulate_batch) against the classes the ROS nodes run.

One implementation of each algorithm (twsbr_core.kernels): the per-sample classes, a single
offline run and a batch of robots must give the same numbers bit for bit, and the plain-Python
fallback (no numba) the same logic.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twsbr_core.loop import COLUMNS, ClosedLoop
from twsbr_core.scenario import Scenario, load_scenario
from twsbr_offline.batch import simulate_batch
from twsbr_offline.simulation import simulate
from twsbr_testing.scenarios import scenario_with_everything


def class_loop(scenario: Scenario) -> np.ndarray:
    """The loop on the classes, one class call per phase (as the nodes)."""
    return ClosedLoop.from_scenario(scenario).run()


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit-equal, NaN where NaN."""
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))


@pytest.mark.parametrize("law", ["coupled", "paper", "lqr"])
def test_compiled_loop_equals_the_classes_bit_for_bit(law: str) -> None:
    scenario = scenario_with_everything(law)
    expected = class_loop(scenario)
    result = simulate(scenario)
    assert result.data.shape[1] == len(COLUMNS)
    assert _same(result.data, expected), np.nanmax(np.abs(result.data - expected))


def test_paper_model_and_eq18_reference_through_the_compiled_loop() -> None:
    scenario = dataclasses.replace(
        scenario_with_everything("coupled").with_overrides(plant="paper"),
        psi_reference="paper",
        control_rate=333.0,  # a period that is not a whole number of plant steps
    )
    assert _same(simulate(scenario).data, class_loop(scenario))


def test_a_batch_equals_its_runs_one_by_one() -> None:
    """Different laws, rates, durations, slopes and disturbances in one batch (padding)."""
    flat = load_scenario("paper_scenario_1").with_overrides(duration=0.8)
    scenarios = [
        scenario_with_everything("coupled"),
        dataclasses.replace(flat, mismatch={"M_p": 1.15}, control_rate=500.0),
        scenario_with_everything("lqr", duration=1.0),
        scenario_with_everything("paper", duration=2.0),  # falls: shorter series
        flat,
    ]
    batch = list(simulate_batch(scenarios, chunk_size=4))
    assert len(batch) == len(scenarios)
    for scenario, result in zip(scenarios, batch, strict=True):
        single = simulate(scenario)
        assert result.scenario is scenario
        assert result.fell == single.fell
        assert _same(result.data, single.data), scenario.name
    assert batch[3].fell and batch[3].sim_seconds < 2.0  # the paper law cannot balance
    assert not batch[0].fell and batch[0].sim_seconds == pytest.approx(1.5)


def test_progress_is_reported_to_the_end() -> None:
    seen: list[float] = []
    scenario = load_scenario("paper_scenario_1").with_overrides(duration=0.5)
    simulate(scenario, progress=seen.append)
    assert len(seen) >= 50 and seen == sorted(seen) and seen[-1] == pytest.approx(1.0)


@pytest.mark.parametrize("law", ["coupled", "lqr"])
def test_observer_started_at_the_first_measurement(law: str) -> None:
    """observer.start_at_measurement: xh(0) positions = y(0), in the classes and compiled."""
    base = scenario_with_everything(law)
    scenario = dataclasses.replace(
        base, observer=dataclasses.replace(base.observer, start_at_measurement=True)
    )
    result = simulate(scenario)
    assert _same(result.data, class_loop(scenario))
    first = result.data[0]
    estimated = [first[COLUMNS.index(c)] for c in ("x_hat", "psi_hat", "delta_hat")]
    measured = [first[COLUMNS.index(c)] for c in ("y_x", "y_psi", "y_delta")]
    assert estimated == measured
    assert first[COLUMNS.index("x_dot_hat")] == base.observer.initial_estimate[3]
    default = simulate(base).data[0]
    assert default[COLUMNS.index("psi_hat")] == base.observer.initial_estimate[1]


def test_the_psi_ref_clamp_is_read_from_its_own_home() -> None:
    """reference.alpha_limit (Scenario.alpha_limit), not the prolongation bound, clamps
    psi_ref in the classes, a single run and a batch alike."""
    base = scenario_with_everything("coupled")  # its slope reaches 0.05 rad
    clamped = dataclasses.replace(base, alpha_limit=0.01)
    assert clamped.controller.bounds.alpha == base.controller.bounds.alpha
    single = simulate(clamped).data
    assert _same(single, class_loop(clamped))
    assert _same(next(iter(simulate_batch([clamped]))).data, single)
    psi_ref = COLUMNS.index("psi_ref")
    assert not np.array_equal(single[:, psi_ref], simulate(base).data[:, psi_ref])
