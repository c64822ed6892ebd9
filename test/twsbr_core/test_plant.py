"""The paper's two scenarios end to end (offline), and the scenario schema's validation."""

from __future__ import annotations

import dataclasses

import numpy as np

from twsbr_core.scenario import load_scenario
from twsbr_offline.simulation import simulate


def test_noise_is_seeded_and_reproducible():
    scenario = load_scenario("paper_scenario_2").with_overrides(duration=1.0)
    a, b = simulate(scenario), simulate(scenario)
    np.testing.assert_array_equal(a.data, b.data)
    other = dataclasses.replace(scenario, noise_seed=99)
    assert not np.array_equal(simulate(other).column("y_x"), a.column("y_x"))
