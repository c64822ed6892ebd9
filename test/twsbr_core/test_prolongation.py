"""The Lipschitz prolongation of section 3: smooth saturations of psi, psi_dot and alpha."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twsbr_core.prolongation import ProlongationBounds, smooth_saturation

values = st.floats(-1e3, 1e3)
bounds = st.floats(0.01, 50.0)
fractions = st.floats(0.01, 0.99)


@settings(max_examples=300, deadline=None)
@given(value=values, bound=bounds, fraction=fractions)
def test_saturation_is_bounded_odd_monotone_and_the_identity_inside(value, bound, fraction):
    margin = fraction * bound
    sigma, slope = smooth_saturation(value, bound, margin)
    assert abs(sigma) <= bound * (1 + 1e-15)  # (-bound, bound), up to rounding far out
    assert 0.0 <= slope <= 1.0
    assert smooth_saturation(-value, bound, margin)[0] == -sigma
    assert abs(sigma) <= abs(value) + 1e-15 * bound  # it only ever pulls towards zero
    if abs(value) <= bound - margin:
        assert (sigma, slope) == (value, 1.0)
    bigger = smooth_saturation(value + 0.1 * bound, bound, margin)[0]
    assert bigger >= sigma


@settings(max_examples=100, deadline=None)
@given(value=st.floats(-5.0, 5.0), fraction=fractions)
def test_saturation_derivative_is_the_slope_of_sigma(value, fraction):
    bound, h = 1.0, 1e-6
    margin = fraction * bound
    up = smooth_saturation(value + h, bound, margin)[0]
    down = smooth_saturation(value - h, bound, margin)[0]
    assert smooth_saturation(value, bound, margin)[1] == pytest.approx(
        (up - down) / (2 * h), abs=1e-5
    )


@pytest.mark.parametrize("fraction", [0.05, 0.2, 0.6])
def test_saturation_is_smooth_across_the_knee(fraction):
    """Value and first derivative continuous at bound - margin (the tanh knee starts there)."""
    bound = 2.0
    margin = fraction * bound
    knee = bound - margin
    below = smooth_saturation(math.nextafter(knee, 0.0), bound, margin)
    above = smooth_saturation(math.nextafter(knee, 10.0), bound, margin)
    assert above[0] == pytest.approx(below[0], abs=1e-12)
    assert above[1] == pytest.approx(below[1], abs=1e-12)


def test_bounds_saturate_each_quantity_with_its_own_bound():
    b = ProlongationBounds(psi=1.0, psi_dot=10.0, alpha=0.5, margin=0.2)
    assert b.saturate(0.5, 5.0, 0.3) == (0.5, 5.0, 0.3, 1.0)  # inside X x Theta
    psi, psi_dot, alpha, d_alpha = b.saturate(3.0, -40.0, 0.45)
    assert 0.8 < psi < 1.0 and -10.0 < psi_dot < -8.0 and 0.4 < alpha < 0.45
    assert 0.0 < d_alpha < 1.0
    assert (alpha, d_alpha) == smooth_saturation(0.45, 0.5, 0.1)


def test_bounds_record_is_what_the_kernels_read():
    b = ProlongationBounds(psi=1.1, psi_dot=9.0, alpha=0.4, margin=0.3)
    r = b.record
    assert [r[0][name] for name in ("psi", "psi_dot", "alpha", "margin")] == [1.1, 9.0, 0.4, 0.3]
    assert b.record is r  # built once
    with pytest.raises(ValueError, match="read-only"):
        r["psi"] = 2.0


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"psi": 0.0}, "'psi' must be finite and > 0"),
        ({"alpha": math.inf}, "'alpha' must be finite and > 0"),
        ({"margin": 1.0}, "'margin' must be in"),
        ({"margin": 0.0}, "'margin' must be in"),
    ],
)
def test_bad_bounds_are_rejected(fields, message):
    with pytest.raises(ValueError, match=message):
        ProlongationBounds(**fields)
