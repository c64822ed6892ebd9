"""The disturbance-aware observer: its design, its checks, and what it estimates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twsbr_core.disturbance_observer import (
    DisturbanceModel,
    DisturbanceObserver,
    augmented_system,
    design_poles,
    observability_rank,
    observer_gain,
)
from twsbr_core.loop import ClosedLoop, build_observer
from twsbr_core.models import PaperModel, PhysicalModel
from twsbr_core.observer import AdaptiveObserver
from twsbr_core.params import ConfigError
from twsbr_core.scenario import load_scenario

#: The frequencies of scenario 2's d1, d2, d3 [rad/s].
SCENARIO_2_MODEL = {"x": [3.0], "psi": [2.0], "delta": [5.0]}


def _overrides(model: dict[str, list[float]]) -> dict[str, list[float]]:
    return {f"observer.disturbance_model.{ch}": w for ch, w in model.items()}


@pytest.mark.parametrize("model", [PhysicalModel(), PaperModel()])
def test_slope_and_both_disturbances_are_observable(model):
    """x/psi with d1, d2 as oscillators and alpha as a state: rank 9 of 9 (issue 16)."""
    oscillators = DisturbanceModel(x=(3.0,), psi=(2.0,)).oscillators
    assert observability_rank(model, oscillators, channels=(0, 1)) == (9, 9)


def test_the_gain_places_the_poles_of_the_augmented_error():
    model = PhysicalModel()
    oscillators = DisturbanceModel(**{k: tuple(v) for k, v in SCENARIO_2_MODEL.items()}).oscillators
    a, c = augmented_system(model, oscillators)
    gain = observer_gain(model, oscillators, 10.0)
    poles = np.sort(np.linalg.eigvals(a - gain @ c).real)
    # x/psi block: 8 states (x, psi, x', psi', d1, d1', d2, d2'); yaw block: 4.
    expected = np.sort(np.concatenate([design_poles(8, 10.0), design_poles(4, 10.0)]))
    np.testing.assert_allclose(poles, expected, rtol=1e-6)
    assert np.all(gain[[0, 1, 3, 4, 6, 7, 8, 9], 2] == 0.0)  # no yaw output in x/psi rows


def test_the_gain_does_not_hang_on_the_last_bit(monkeypatch):
    """Two outputs leave the gain free; the design's pick must not move with rounding, or runs
    differ between CPUs (LAPACK's kernels): A perturbed by about one ulp moves L by < 1e-7."""
    import scipy.signal

    model = PaperModel()
    oscillators = DisturbanceModel(**{k: tuple(v) for k, v in SCENARIO_2_MODEL.items()}).oscillators
    gain = observer_gain(model, oscillators, 10.0)
    place, rng = scipy.signal.place_poles, np.random.default_rng(7)

    def perturbed(a, b, poles, **kw):
        return place(a * (1.0 + 2e-16 * rng.standard_normal(a.shape)), b, poles, **kw)

    monkeypatch.setattr(scipy.signal, "place_poles", perturbed)
    for _ in range(3):
        moved = observer_gain(model, oscillators, 10.0)
        assert np.max(np.abs(moved - gain)) < 1e-7 * np.max(np.abs(gain))


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"psi": (0.0,)}, "finite and > 0"),
        ({"psi": (math.nan,)}, "finite and > 0"),
        ({"x": (2.0, 2.0)}, "distinct"),
        ({"x": (1.0, 2.0, 3.0), "psi": (1.0, 2.0, 3.0), "delta": (4.0,)}, "at most 6"),
    ],
)
def test_a_bad_disturbance_model_is_refused(values, message):
    with pytest.raises(ValueError, match=message):
        DisturbanceModel(**values)


def test_the_observer_needs_a_frequency_and_lqr_has_none():
    with pytest.raises(ValueError, match="at least one frequency"):
        DisturbanceObserver(PhysicalModel(), disturbance=DisturbanceModel())
    with pytest.raises(ConfigError, match="lqr"):
        load_scenario("paper_scenario_2", {**_overrides(SCENARIO_2_MODEL), "control.law": "lqr"})


def test_default_is_observer_7():
    """No frequency anywhere (the shipped scenarios): the loop runs observer (7)."""
    for name in ("paper_scenario_1", "paper_scenario_2"):
        assert type(build_observer(load_scenario(name))) is AdaptiveObserver
    empty = load_scenario("paper_scenario_2", _overrides({"x": [], "psi": [], "delta": []}))
    assert type(build_observer(empty)) is AdaptiveObserver


def _tracking_errors(noise_power: float) -> tuple[np.ndarray, float]:
    """Scenario 2 (30 s) on the class loop with ``noise.power``: d-hat - d (x'', psi'',
    delta'') at every sample from 25 s on, and the largest |alpha-hat - alpha| there."""
    overrides = {**_overrides(SCENARIO_2_MODEL), "noise.power": noise_power}
    scenario = load_scenario("paper_scenario_2", overrides).with_overrides(duration=30.0)
    loop = ClosedLoop.from_scenario(scenario)
    assert isinstance(loop.observer, DisturbanceObserver)
    errors, worst_alpha = [], 0.0
    while not loop.done:
        row = loop.step()
        t = row[0]
        if t >= 25.0:
            errors.append(np.array(loop.observer.disturbances()) - loop.plant.disturbance(t))
            worst_alpha = max(worst_alpha, abs(loop.observer.estimate().alpha - loop.plant.alpha))
    assert not loop.fell
    return np.array(errors), worst_alpha


def test_it_estimates_the_disturbances_and_the_slope_of_scenario_2():
    """From 25 s (slope 0.1 rad since 21 s) d-hat follows d1, d2, d3 (amplitudes 0.2, 0.2,
    0.3) and alpha-hat the slope, where observer (7) stays about 0.008 rad off. Measurement
    noise (scenario 2's, power 1e-9) is what is left in d-hat: without it the error is 1e-4."""
    errors, worst_alpha = _tracking_errors(1e-9)
    assert worst_alpha < 0.005
    rms = np.sqrt(np.mean(errors**2, axis=0))
    assert np.all(rms < np.array([0.02, 0.02, 0.03])), rms  # 10 % of each amplitude
    errors, worst_alpha = _tracking_errors(0.0)
    assert worst_alpha < 1e-3
    assert np.max(np.abs(errors)) < 1e-3
