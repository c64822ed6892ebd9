"""Sliding-mode laws: the paper's (21)+(45) and the coupled surface; limits; linear analysis."""

from __future__ import annotations

import numpy as np
import pytest

from twsbr_core.control import (
    ControllerConfig,
    SlidingModeController,
    coupled_surface_coefficients,
    reaching,
)
from twsbr_core.models import PaperModel, PhysicalModel, make_model
from twsbr_core.reference import ReferenceSample
from twsbr_offline.analysis import closed_loop_eigenvalues


def g_pinv_45(g11: float, g21: float, g32: float) -> np.ndarray:
    """The generalized inverse of eq. (45)."""
    return np.array([[1 / (2 * g11), 1 / (2 * g21), 0.0], [0.0, 0.0, 1 / g32]])


@pytest.mark.parametrize("model", [PhysicalModel(), PaperModel()])
def test_generalized_inverse_45_satisfies_g_gplus_g_equals_g(model):
    for psi, alpha in ((0.0, 0.0), (0.4, 0.1), (-0.3, -0.2)):
        g = model.G([0, psi, 0, 0, 0, 0], alpha)
        gp = g_pinv_45(g[0, 0], g[1, 0], g[2, 1])
        np.testing.assert_allclose(g @ gp @ g, g, rtol=1e-12)
        np.testing.assert_allclose(gp @ g @ gp, gp, rtol=1e-12)


def test_paper_law_uses_exactly_21_with_45():
    """C_psi, C_delta from the controller equal G+ (45) times the bracket of (21)."""
    model = PaperModel()
    cfg = ControllerConfig(law="paper", torque_limit=1e9)
    ctrl = SlidingModeController(model, cfg)
    state = (0.02, 0.05, 0.1, 0.1, -0.2, 0.3)
    alpha = 0.05
    ref = ReferenceSample(1.0, (0.1, 0.05, 0.02), (0.01, 0.0, 0.0), (0.2, 0.1, -0.1))
    cmd = ctrl.compute(state, alpha, ref)
    r, rd, rdd = (np.array(v) for v in ref.as_rows())
    x1, x2 = np.array(state[:3]), np.array(state[3:])
    s = cfg.lam * (r - x1) + (rd - x2)
    bracket = rdd - model.F(state, alpha) + cfg.lam * (rd - x2)
    bracket += cfg.k * s / (np.abs(s) + cfg.epsilon) + cfg.beta * s
    g = model.G(state, alpha)
    expected = g_pinv_45(g[0, 0], g[1, 0], g[2, 1]) @ bracket
    assert (cmd.c_psi, cmd.c_delta) == pytest.approx(tuple(expected), rel=1e-12)
    assert cmd.sliding == pytest.approx(tuple(s), rel=1e-12)


@pytest.mark.parametrize("name", ["physical", "paper"])
def test_coupled_law_places_the_chosen_sliding_poles(name):
    poles = (-6.0, -7.0, -8.0)
    cfg = ControllerConfig(sliding_poles=poles)
    eig = closed_loop_eigenvalues(make_model(name), cfg)
    assert np.all(eig.real < 0)
    # Three sliding poles, the yaw pole -lambda, and the reaching poles -(k/eps + beta).
    for pole in (*poles, -cfg.lam, -(cfg.k / cfg.epsilon + cfg.beta)):
        assert np.min(np.abs(eig - pole)) < 1e-3 * abs(pole)


def test_surface_coefficients_follow_from_the_poles():
    model = PhysicalModel()
    slow = coupled_surface_coefficients(model, (-2.0, -2.5, -3.0))
    fast = coupled_surface_coefficients(model, (-6.0, -7.0, -8.0))
    assert slow != fast
    assert all(np.isfinite(slow + fast))


def test_wheel_torque_limit_is_applied_after_the_split():
    ctrl = SlidingModeController(PhysicalModel(), ControllerConfig(torque_limit=5.0))
    ref = ReferenceSample(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    cmd = ctrl.compute((0.0, 0.4, 0.0, 0.0, 0.0, 0.0), 0.0, ref)
    assert cmd.saturated
    assert abs(cmd.c_left) <= 5.0 and abs(cmd.c_right) <= 5.0
    assert max(abs(cmd.c_left), abs(cmd.c_right)) == 5.0
    assert (cmd.c_psi, cmd.c_delta) == pytest.approx(
        (0.5 * (cmd.c_left + cmd.c_right), 0.5 * (cmd.c_right - cmd.c_left))
    )


def test_reaching_term_is_the_boundary_layer_of_21():
    assert reaching(0.0, 16, 0.1, 10) == 0.0
    assert reaching(1.0, 16, 0.1, 10) == pytest.approx(16 / 1.1 + 10)
    assert reaching(-1.0, 16, 0.1, 10) == -reaching(1.0, 16, 0.1, 10)


def test_controller_config_validation_names_the_field():
    with pytest.raises(ValueError, match="law"):
        ControllerConfig(law="pid")
    with pytest.raises(ValueError, match="epsilon"):
        ControllerConfig(epsilon=0.0)
    with pytest.raises(ValueError, match="sliding_poles"):
        ControllerConfig(sliding_poles=(-1.0, 2.0, -3.0))
