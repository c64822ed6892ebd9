"""Adaptive observer (7)-(8): S-bar, the gain structure, convergence, irregular sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twsbr_core.models import PhysicalModel
from twsbr_core.observer import (
    MAX_INTERVAL_S,
    PAPER_INITIAL_ESTIMATE,
    AdaptiveObserver,
    ObserverConfig,
    observer_matrices,
    solve_s_bar,
)
from twsbr_core.plant import PlantSimulator, SlopeProfile


def _steady_motion_measurements(times, alpha=0.1):
    """A robot rolling uphill at constant speed on its equilibrium torque, sampled at ``times``.

    Returns (samples, torque): samples are (t, y) pairs; the torque is constant, so any sample
    spacing sees the same zero-order-hold input.
    """
    model = PhysicalModel()
    psi_eq = model.equilibrium_pitch(alpha)
    hold = model.equilibrium_torque(psi_eq, alpha)
    plant = PlantSimulator(model, [0, psi_eq, 0, 0.3, 0, 0.2], SlopeProfile(alpha), step=5e-4)
    samples = []
    for t in times:
        plant.advance(t - plant.time, hold, hold)
        samples.append((t, tuple(plant.state[:3])))
    return samples, hold


def test_s_bar_solves_lyapunov_equation_8():
    a, _, c = observer_matrices(3)
    s = solve_s_bar(3)
    np.testing.assert_allclose(s + a.T @ s + s @ a - c.T @ c, 0.0, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(s) > 0)
    np.testing.assert_allclose(np.linalg.solve(s, c.T), np.vstack([2 * np.eye(3), np.eye(3)]))
    # (A - S^-1 C^T C) is Hurwitz, as (8) promises.
    assert np.all(np.linalg.eigvals(a - np.linalg.solve(s, c.T) @ c).real < 0)


def test_observer_recovers_velocities_and_slope_on_a_moving_robot():
    """A PD on the true pitch keeps the robot up on a slope; (7) finds x2 and alpha from y."""
    model = PhysicalModel()
    alpha = 0.1
    psi_eq = model.equilibrium_pitch(alpha)
    hold = model.equilibrium_torque(psi_eq, alpha)
    plant = PlantSimulator(model, [0, psi_eq, 0, 0.3, 0, 0.2], SlopeProfile(alpha), step=5e-4)
    obs = AdaptiveObserver(model, ObserverConfig(initial_estimate=(0.1, psi_eq, 0.5, 0, 0, 0)))
    period, applied = 0.005, (0.0, 0.0)
    for k in range(int(3.0 / period) + 1):
        est = obs.update(k * period, plant.state[:3], applied)
        # A positive wheel torque pitches the body back. Open-loop in x, so the robot moves.
        u = hold + 150.0 * (plant.state[1] - psi_eq) + 30.0 * plant.state[4]
        plant.advance(period, u, u)
        applied = (u, 0.0)
    assert abs(est.alpha - alpha) < 5e-3
    np.testing.assert_allclose(est.state[3:], plant.state[3:], atol=2e-2)


def test_irregular_sampling_gives_the_same_estimate_as_regular():
    """Arbitrary spacing, and one long dropout, only change the integration, not the result."""
    model = PhysicalModel()
    regular = np.arange(0.0, 2.0 + 1e-9, 0.002)
    rng = np.random.default_rng(4)
    irregular = np.sort(np.concatenate([[0.0, 2.0], rng.uniform(0.0, 2.0, 500)]))
    irregular = irregular[(irregular < 1.0) | (irregular > 1.05)]  # a 50 ms dropout
    results = []
    for times in (regular, irregular):
        samples, hold = _steady_motion_measurements(times)
        obs = AdaptiveObserver(model, ObserverConfig(max_substep=5e-4))
        for t, y in samples:
            est = obs.update(t, y, (hold, 0.0))
        results.append(est)
    assert results[0].time == results[1].time == pytest.approx(2.0)
    np.testing.assert_allclose(results[0].state, results[1].state, atol=2e-3)
    assert results[0].alpha == pytest.approx(results[1].alpha, abs=2e-3)
    assert results[0].alpha == pytest.approx(0.1, abs=5e-3)  # and both found the slope


def test_observer_rejects_bad_measurements_and_time_going_backwards():
    obs = AdaptiveObserver(PhysicalModel())
    obs.update(0.0, (0, 0, 0), (0, 0))
    obs.update(0.01, (0, 0, 0), (0, 0))
    with pytest.raises(ValueError, match="finite"):
        obs.update(0.02, (math.nan, 0, 0), (0, 0))
    with pytest.raises(ValueError, match="backwards"):
        obs.update(0.005, (0, 0, 0), (0, 0))
    assert obs.time == pytest.approx(0.01)
    # A stamp years ahead (a garbage message) is refused at once, not integrated for hours.
    with pytest.raises(ValueError, match="lost stream"):
        obs.update(1e9, (0, 0, 0), (0, 0))
    assert obs.time == pytest.approx(0.01)
    obs.update(0.01 + MAX_INTERVAL_S, (0, 0, 0), (0, 0))  # the longest interval still counts


def test_observer_config_validation_names_the_field():
    with pytest.raises(ValueError, match="theta"):
        ObserverConfig(theta=-1.0)
    with pytest.raises(ValueError, match="initial_estimate"):
        ObserverConfig(initial_estimate=(0.0, 0.0))


def test_the_default_start_is_at_rest_at_the_first_measurement():
    obs = AdaptiveObserver(PhysicalModel())
    assert obs.estimate().state == (0.0,) * 6
    obs.update(0.0, (0.2, 0.3, -0.1), (0, 0))
    assert obs.estimate().state == (0.2, 0.3, -0.1, 0.0, 0.0, 0.0)


def test_reset_restores_paper_initial_conditions():
    config = ObserverConfig(initial_estimate=PAPER_INITIAL_ESTIMATE, start_at_measurement=False)
    obs = AdaptiveObserver(PhysicalModel(), config)
    first = obs.estimate()
    obs.update(0.0, (0, 0.3, 0), (0, 0))
    obs.update(0.1, (0, 0.3, 0), (1.0, 0))
    obs.reset()
    assert obs.estimate().state == first.state == (0.1, 0.24, 0.5, 0.5, 0.5, 0.0)
    assert obs.estimate().adaptation_gain == 1.0 and obs.time is None
