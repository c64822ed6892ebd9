"""The simulated robot: slope profile, disturbance, measurement noise, RK4 under held torques."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twsbr_core.models import PhysicalModel
from twsbr_core.plant import (
    Disturbance,
    MeasurementNoise,
    PlantSimulator,
    Sinusoid,
    SlopeChange,
    SlopeProfile,
)
from twsbr_core.scenario import load_scenario
from twsbr_offline.simulation import simulate

RAMPS = SlopeProfile(
    0.02, (SlopeChange(1.0, 0.1, 0.5), SlopeChange(2.0, -0.05), SlopeChange(3.0, 0.0, 2.0))
)


def test_noise_is_seeded_and_reproducible():
    scenario = load_scenario("paper_scenario_2").with_overrides(duration=1.0)
    a, b = simulate(scenario), simulate(scenario)
    np.testing.assert_array_equal(a.data, b.data)
    other = dataclasses.replace(scenario, noise_seed=99)
    assert not np.array_equal(simulate(other).column("y_x"), a.column("y_x"))


def test_noise_block_draws_what_the_samples_draw():
    """The batch draws a run's noise at once: the same numbers as sample by sample."""
    one, block = MeasurementNoise(1e-6, seed=5), MeasurementNoise(1e-6, seed=5)
    drawn = block.block(50, 0.005)
    assert drawn.shape == (50, 3)
    assert [one.sample(0.005) for _ in range(50)] == [tuple(row) for row in drawn]
    assert np.std(drawn) == pytest.approx(math.sqrt(1e-6 / 0.005), rel=0.3)
    assert not MeasurementNoise(0.0).block(4, 0.005).any()
    with pytest.raises(ValueError, match="noise 'power'"):
        MeasurementNoise(-1.0)


def test_slope_steps_and_ramps():
    assert RAMPS(0.0) == 0.02 and RAMPS(0.999) == 0.02
    assert RAMPS(1.25) == pytest.approx(0.06)  # half way up the ramp from 0.02 to 0.1
    assert RAMPS(1.5) == 0.1 and RAMPS(1.99) == 0.1
    assert RAMPS(2.0) == -0.05  # a step applies at its time
    assert RAMPS(4.0) == pytest.approx(-0.025) and RAMPS(6.0) == 0.0
    assert RAMPS.settled_times() == [1.5, 2.0, 5.0]
    assert RAMPS.changes_array()[2]["duration"] == 2.0


@settings(max_examples=200, deadline=None)
@given(t=st.floats(0.0, 6.0))
def test_a_ramp_is_continuous_and_a_step_is_the_only_jump(t):
    h = 1e-7
    jump = abs(RAMPS(t + h) - RAMPS(t))
    if not (t < 2.0 <= t + h):
        assert jump <= 0.16 * h * 1.01  # the steepest ramp: 0.08 rad over 0.5 s
    else:
        assert jump == pytest.approx(0.15)


def test_slope_changes_must_be_sorted_and_apart():
    with pytest.raises(ValueError, match="sorted"):
        SlopeProfile(0.0, (SlopeChange(2.0, 0.1), SlopeChange(1.0, 0.0)))
    with pytest.raises(ValueError, match="starts before"):
        SlopeProfile(0.0, (SlopeChange(1.0, 0.1, 1.0), SlopeChange(1.5, 0.0)))
    with pytest.raises(ValueError, match="'duration' must be >= 0"):
        SlopeChange(1.0, 0.1, -1.0)


def test_disturbance_sums_its_terms_per_channel():
    d = Disturbance((Sinusoid(0, 0.3, 2.0), Sinusoid(1, -0.2, 1.0, 0.5), Sinusoid(0, 0.1, 5.0)))
    t = 0.7
    assert d(t) == pytest.approx(
        (0.3 * math.sin(2.0 * t) + 0.1 * math.sin(5.0 * t), -0.2 * math.sin(t + 0.5), 0.0)
    )
    assert Disturbance()(3.0) == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="'channel'"):
        Sinusoid(3, 1.0, 1.0)


def _plant(step: float = 5e-4) -> PlantSimulator:
    return PlantSimulator(
        PhysicalModel(),
        (0.0, 0.1, 0.0, 0.2, -0.3, 0.1),
        slope=RAMPS,
        disturbance=Disturbance((Sinusoid(0, 0.1, 3.0), Sinusoid(2, 0.05, 1.0))),
        step=step,
    )


def test_an_interval_of_whole_steps_can_be_split_without_changing_a_bit():
    """Phase 6 of the loop may split its interval (an actuator delay): at a point of the
    plant's step grid, two advances are one advance (times exact: a step of 2^-11 s)."""
    step = 2.0**-11
    whole, split = _plant(step), _plant(step)
    for k in range(8):  # across the ramp starting at 1 s
        whole.time = split.time = 1.0 - 64 * step + 20 * k * step
        whole.advance(20 * step, 3.0, -1.0)
        split.advance(8 * step, 3.0, -1.0)
        split.advance(12 * step, 3.0, -1.0)
        assert whole.state == split.state


def test_advance_integrates_the_held_torques_and_keeps_time():
    plant = _plant()
    state0 = plant.state
    plant.advance(0.0, 50.0, 50.0)
    assert plant.state == state0 and plant.time == 0.0  # nothing to integrate
    plant.advance(0.01, 5.0, 5.0)
    assert plant.time == 0.01
    coarse = _plant(step=1e-3)
    coarse.advance(0.01, 5.0, 5.0)
    np.testing.assert_allclose(coarse.state, plant.state, rtol=0, atol=1e-9)  # RK4 converged
    assert plant.state[4] != state0[4] and plant.alpha == RAMPS(0.01)


def test_measure_adds_noise_to_the_positions():
    plant = PlantSimulator(
        PhysicalModel(), (1.0, 0.2, -0.5, 0, 0, 0), noise=MeasurementNoise(1e-8, 3)
    )
    noise = MeasurementNoise(1e-8, 3).sample(0.005)
    assert plant.measure(0.005) == (1.0 + noise[0], 0.2 + noise[1], -0.5 + noise[2])


@pytest.mark.parametrize(
    ("state", "step", "message"),
    [
        ((0.0,) * 5, 5e-4, "6 finite numbers"),
        ((0, math.nan, 0, 0, 0, 0), 5e-4, "6 finite"),
        ((0.0,) * 6, 0.0, "'step' must be finite and > 0"),
    ],
)
def test_bad_plants_are_rejected(state, step, message):
    with pytest.raises(ValueError, match=message):
        PlantSimulator(PhysicalModel(), state, step=step)
