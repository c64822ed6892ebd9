"""The LQR + Luenberger baseline: what it places, and how it fares without a slope estimate."""

from __future__ import annotations

import numpy as np

from twsbr_core.baseline import LinearObserver, linearize_at_upright, lqr_gain, luenberger_gain
from twsbr_core.loop import build_observer
from twsbr_core.models import PhysicalModel
from twsbr_core.observer import observer_matrices
from twsbr_core.scenario import load_scenario
from twsbr_offline.metrics import result_metrics
from twsbr_offline.simulation import simulate


def test_lqr_gain_stabilizes_the_upright_model():
    model = PhysicalModel()
    a, b = linearize_at_upright(model)
    assert np.max(np.linalg.eigvals(a).real) > 3.0  # open loop: falls
    closed = a - b @ lqr_gain(model)
    assert np.max(np.linalg.eigvals(closed).real) < 0


def test_luenberger_gain_places_the_observer_poles():
    model = PhysicalModel()
    poles = [-8.0, -9.0, -10.0, -11.0, -12.0, -13.0]
    a, _ = linearize_at_upright(model)
    _, _, c = observer_matrices(3)
    eig = np.sort(np.linalg.eigvals(a - luenberger_gain(model, poles) @ c).real)
    np.testing.assert_allclose(eig, sorted(poles), rtol=1e-6)


def test_lqr_law_builds_the_linear_observer_and_balances_scenario_1():
    scenario = load_scenario("paper_scenario_1").with_overrides(law="lqr")
    assert isinstance(build_observer(scenario), LinearObserver)
    baseline = result_metrics(simulate(scenario))
    coupled = result_metrics(simulate(load_scenario("paper_scenario_1")))
    assert not baseline["fell"]
    # Without a slope estimate it holds the slope worse than the adaptive scheme.
    assert baseline["x_max_abs_error_m"] > coupled["x_max_abs_error_m"]
    assert baseline["alpha_final_abs_error_rad"] > 0.09  # alpha-hat stays 0
