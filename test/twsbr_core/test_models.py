"""Plant models of eq. (1): derivatives, energy, the paper's discrepancies, torque split."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twsbr_core.models import (
    PaperModel,
    PhysicalModel,
    make_model,
    merge_torques,
    paper_equilibrium_pitch,
    physical_equilibrium_pitch,
    split_torques,
)
from twsbr_core.params import TABLE_1
from twsbr_offline.analysis import energy_drift

angles = st.floats(-1.0, 1.0)


rates = st.floats(-5.0, 5.0)


slopes = st.floats(-0.4, 0.4)


@pytest.mark.parametrize("name", ["physical", "paper"])
@settings(max_examples=60, deadline=None)
@given(psi=angles, psi_dot=rates, alpha=slopes)
def test_alpha_derivatives_match_central_differences(name, psi, psi_dot, alpha):
    model = make_model(name)
    state = [0.3, psi, 0.1, 0.2, psi_dot, -0.4]
    h = 1e-6
    fd_f = (model.F(state, alpha + h) - model.F(state, alpha - h)) / (2 * h)
    fd_g = (model.G(state, alpha + h) - model.G(state, alpha - h)) / (2 * h)
    np.testing.assert_allclose(model.dF_dalpha(state, alpha), fd_f, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(model.dG_dalpha(state, alpha), fd_g, rtol=1e-6, atol=1e-7)


def test_physical_model_conserves_energy_without_input():
    drift = energy_drift(PhysicalModel(), [0.0, 0.3, 0.0, 0.1, 0.2, 0.5], alpha=0.1, duration=2.0)
    assert abs(drift) < 1e-6


def test_physical_model_work_energy_balance_under_torque():
    """E(T) - E(0) = integral of motor power, for a torque profile, to integration accuracy."""
    model = PhysicalModel()
    alpha, h = 0.1, 2e-4
    state = np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0])

    def torques(t: float) -> tuple[float, float]:
        return 3.0 * math.sin(2.0 * t), 1.5 * math.cos(3.0 * t)

    def f(t: float, s: np.ndarray) -> np.ndarray:
        c_psi, c_delta = torques(t)
        return np.array([s[3], s[4], s[5], *model.accelerations(s, alpha, c_psi, c_delta)])

    e0 = model.energy(state, alpha)
    work, t = 0.0, 0.0
    power_prev = model.wheel_power(state, *torques(0.0))
    for _ in range(5000):  # 1 s
        k1 = f(t, state)
        k2 = f(t + h / 2, state + h / 2 * k1)
        k3 = f(t + h / 2, state + h / 2 * k2)
        k4 = f(t + h, state + h * k3)
        state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
        power = model.wheel_power(state, *torques(t))
        work += 0.5 * h * (power + power_prev)  # trapezoid: O(h^2) error
        power_prev = power
    gained = model.energy(state, alpha) - e0
    assert abs(work) > 0.05  # the torques did real work
    assert gained == pytest.approx(work, abs=1e-5)


def test_paper_model_violates_energy_conservation_by_this_much():
    """Pinned: the printed eq. (1) gains about 10.9 J in 1 s with no input (physical: 0)."""
    drift = energy_drift(PaperModel(), [0.0, 0.3, 0.0, 0.1, 0.2, 0.5], alpha=0.1, duration=1.0)
    assert 10.5 < drift < 11.3


@settings(max_examples=40, deadline=None)
@given(psi=angles, psi_dot=rates, alpha=slopes)
def test_paper_and_physical_differ_exactly_in_f2_slope_term_and_g21(psi, psi_dot, alpha):
    phys = PhysicalModel().terms(psi, psi_dot, alpha)
    paper = PaperModel().terms(psi, psi_dot, alpha)
    p = TABLE_1
    assert paper[0] == pytest.approx(phys[0], rel=1e-12, abs=1e-12)  # f1
    assert paper[2] == pytest.approx(phys[2], rel=1e-12)  # g11
    assert paper[4] == phys[4]  # g32
    assert paper[3] == pytest.approx(-phys[3] / p.R, rel=1e-12)  # g21 = -g21_true / R
    b_bar = PhysicalModel().B_bar(psi, alpha)
    slope_term = p.M_p * (p.M_p + 2 * p.M_r) * p.L * p.R**2 * p.g * math.sin(alpha)
    slope_term *= math.cos(psi + alpha) / b_bar
    assert paper[1] - phys[1] == pytest.approx(2 * slope_term, rel=1e-9, abs=1e-12)


def test_b_bar_is_minus_r_squared_times_mass_matrix_determinant():
    p, model = TABLE_1, PhysicalModel()
    psi, alpha = 0.3, 0.1
    m11 = 2 * p.M_r + 2 * p.J_r / p.R**2 + p.M_p
    m12 = p.M_p * p.L * math.cos(psi + alpha)
    m22 = p.M_p * p.L**2 + p.J_p
    assert model.B_bar(psi, alpha) == pytest.approx(-(p.R**2) * (m11 * m22 - m12**2), rel=1e-12)


@settings(max_examples=100, deadline=None)
@given(c_psi=st.floats(-100, 100), c_delta=st.floats(-100, 100))
def test_torque_split_round_trip(c_psi, c_delta):
    left, right = split_torques(c_psi, c_delta)
    back = merge_torques(left, right)
    assert back[0] == pytest.approx(c_psi, abs=1e-12)
    assert back[1] == pytest.approx(c_delta, abs=1e-12)


def test_torque_split_matches_how_g_scales_inputs():
    """One wheel alone: 1 N m on the right wheel is C_psi = C_delta = 1/2 (g11's 2, g32's 2D)."""
    assert merge_torques(0.0, 1.0) == (0.5, 0.5)
    assert split_torques(1.0, 0.0) == (1.0, 1.0)


@pytest.mark.parametrize("name", ["physical", "paper"])
@pytest.mark.parametrize("alpha", [-0.3, -0.1, 0.0, 0.05, 0.2])
def test_equilibrium_pitch_holds_both_rows_at_rest(name, alpha):
    model = make_model(name)
    psi = model.equilibrium_pitch(alpha)
    c_psi = model.equilibrium_torque(psi, alpha)
    acc = model.accelerations([0, psi, 0, 0, 0, 0], alpha, c_psi, 0.0)
    assert max(abs(a) for a in acc) < 1e-9


def test_eq18_is_within_four_percent_of_the_physical_equilibrium_only():
    for alpha in (0.05, 0.1, 0.2, 0.3):
        exact = physical_equilibrium_pitch(TABLE_1, alpha)
        eq18 = paper_equilibrium_pitch(TABLE_1, alpha)
        assert 0.02 < (exact - eq18) / exact < 0.04
        paper_exact = PaperModel().equilibrium_pitch(alpha)
        assert paper_exact * eq18 < 0  # the printed model leans the other way


def test_unknown_model_name_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown plant model"):
        make_model("lagrangian")
