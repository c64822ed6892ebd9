"""References: trapezoidal moves, profiles, psi_ref from alpha-hat, the reference sample."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twsbr_core.models import PaperModel, PhysicalModel, paper_equilibrium_pitch
from twsbr_core.params import TABLE_1
from twsbr_core.reference import (
    Profile,
    ReferenceGenerator,
    ReferenceSample,
    TrapezoidalMove,
)

moves = st.builds(
    TrapezoidalMove,
    start=st.floats(-5.0, 5.0),
    distance=st.floats(-10.0, 10.0),
    max_speed=st.floats(0.05, 5.0),
    max_acceleration=st.floats(0.05, 5.0),
)


def _dense(move: TrapezoidalMove, n: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """Times over the move (and a bit either side), and (p, v, a) at each."""
    t = np.linspace(move.start - 0.5, move.start + move.duration + 0.5, n)
    return t, np.array([move.sample(ti) for ti in t])


@settings(max_examples=80, deadline=None)
@given(move=moves)
def test_a_move_is_continuous_and_within_its_speed_and_acceleration(move):
    t, samples = _dense(move)
    p, v, a = samples.T
    dt = t[1] - t[0]
    assert np.all(np.abs(v) <= move.max_speed * (1 + 1e-12))
    assert np.all(np.abs(a) <= move.max_acceleration * (1 + 1e-12))
    # Position and velocity are continuous: steps bounded by the next derivative's bound.
    assert np.max(np.abs(np.diff(p))) <= move.max_speed * dt * (1 + 1e-9) + 1e-12
    assert np.max(np.abs(np.diff(v))) <= move.max_acceleration * dt * (1 + 1e-9) + 1e-12
    # The velocity is the integral of the acceleration, the position that of the velocity.
    trapezoid = 0.5 * (v[1:] + v[:-1]) * dt
    np.testing.assert_allclose(np.diff(p), trapezoid, atol=move.max_acceleration * dt**2)


@settings(max_examples=80, deadline=None)
@given(move=moves)
def test_a_move_rests_before_its_start_and_after_its_duration(move):
    assert move.sample(move.start - 1.0) == (0.0, 0.0, 0.0)
    assert move.sample(move.start) == (0.0, 0.0, 0.0)
    end = move.start + move.duration
    assert move.sample(end + 1e-9) == (move.distance, 0.0, 0.0)
    position, velocity, _ = move.sample(end - 1e-12 * max(1.0, move.duration))
    assert position == pytest.approx(move.distance, abs=1e-6)
    assert velocity == pytest.approx(0.0, abs=1e-6)


def test_a_short_move_is_triangular_and_a_long_one_cruises():
    short = TrapezoidalMove(0.0, 0.1, 1.0, 1.0)  # sqrt(0.1) s of ramp < the 1 s to cruise
    assert short.duration == pytest.approx(2 * math.sqrt(0.1))
    peak = max(abs(short.sample(t)[1]) for t in np.linspace(0, short.duration, 1001))
    assert peak == pytest.approx(math.sqrt(0.1), rel=1e-3) and peak < 1.0
    long = TrapezoidalMove(2.0, -4.0, 0.2, 0.1)  # the paper's 4 m move, backwards
    assert long.duration == pytest.approx(2 * 2.0 + (4.0 - 0.4) / 0.2)
    assert long.sample(2.0 + long.duration / 2) == pytest.approx((-2.0, -0.2, 0.0))


def test_bad_moves_are_rejected():
    with pytest.raises(ValueError, match="must be > 0"):
        TrapezoidalMove(0.0, 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="'start' must be finite"):
        TrapezoidalMove(math.nan, 1.0, 1.0, 1.0)


def test_a_profile_is_its_initial_value_plus_its_moves():
    a, b = TrapezoidalMove(1.0, 2.0, 0.5, 1.0), TrapezoidalMove(3.0, -0.5, 0.3, 0.2)
    profile = Profile(0.25, (a, b))
    assert profile.moves_array().shape == (2,) and profile.moves_array()[1]["distance"] == -0.5
    for t in (0.0, 1.7, 3.4, 9.0):
        expected = np.array([0.25, 0.0, 0.0]) + np.add(a.sample(t), b.sample(t))
        assert profile.sample(t) == pytest.approx(tuple(expected), rel=1e-15, abs=1e-15)
    assert Profile().sample(5.0) == (0.0, 0.0, 0.0)


def test_psi_reference_follows_alpha_hat_within_its_limit():
    model = PhysicalModel()
    gen = ReferenceGenerator(model, alpha_limit=0.2)
    assert gen.psi_reference(0.1) == model.equilibrium_pitch(0.1)
    assert gen.psi_reference(0.5) == model.equilibrium_pitch(0.2)  # a wild estimate, clamped
    assert gen.psi_reference(-0.9) == model.equilibrium_pitch(-0.2)
    paper = ReferenceGenerator(PaperModel(), psi_mode="paper")
    assert paper.psi_reference(0.1) == paper_equilibrium_pitch(TABLE_1, 0.1)  # eq. (18)
    with pytest.raises(ValueError, match="psi reference mode"):
        ReferenceGenerator(model, psi_mode="lqr")


def test_a_reference_sample_holds_x_r_psi_ref_and_delta_r():
    x = Profile(0.5, (TrapezoidalMove(0.0, 1.0, 0.5, 1.0),))
    delta = Profile(-0.1, (TrapezoidalMove(1.0, 0.3, 0.2, 0.5),))
    gen = ReferenceGenerator(PhysicalModel(), x, delta)
    sample = gen.sample(1.5, 0.05)
    assert sample.time == 1.5
    assert sample.x == x.sample(1.5) and sample.delta == delta.sample(1.5)
    assert sample.psi == (gen.psi_reference(0.05), 0.0, 0.0)
    positions, rates, accelerations = sample.as_rows()
    assert positions == (sample.x[0], sample.psi[0], sample.delta[0])
    assert rates == (sample.x[1], 0.0, sample.delta[1])
    assert accelerations == (sample.x[2], 0.0, sample.delta[2])
    assert sample.triples() == (sample.x, sample.psi, sample.delta)
    rest = ReferenceSample.at_rest(2.0)
    assert rest.time == 2.0 and rest.triples() == ((0.0,) * 3,) * 3
