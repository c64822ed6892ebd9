"""The compiled loop (simulate / simulate_batch) against the classes the ROS nodes run.

One implementation of each algorithm (twsbr_core.kernels): the per-sample classes, a single
offline run and a batch of robots must give the same numbers bit for bit, and the plain-Python
fallback (no numba) the same logic.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twsbr_core.batch import simulate_batch
from twsbr_core.plant import Sinusoid, SlopeChange, SlopeProfile
from twsbr_core.reference import Profile, TrapezoidalMove
from twsbr_core.scenario import Scenario, load_scenario
from twsbr_core.simulation import (
    COLUMNS,
    FALL_PITCH,
    build_controller,
    build_observer,
    build_plant,
    build_reference,
    sample_row,
    simulate,
)
from twsbr_core.timebase import period_ns, time_from_ns


def class_loop(scenario: Scenario) -> np.ndarray:
    """The loop of twsbr_core.simulation's docstring, one class call per step (as the nodes)."""
    plant = build_plant(scenario)
    observer = build_observer(scenario)
    reference = build_reference(scenario)
    controller = build_controller(scenario)
    step_ns = period_ns(scenario.control_rate)
    period = time_from_ns(step_ns)
    n_samples = int(math.floor(scenario.duration / period + 1e-9)) + 1
    rows = []
    control = (0.0, 0.0)
    for k in range(n_samples):
        t = time_from_ns(k * step_ns)
        plant.time = t
        y = plant.measure(period)
        estimate = observer.update(t, y, control)
        ref = reference.sample(t, estimate.alpha)
        command = controller.compute(estimate.state, estimate.alpha, ref)
        control = (command.c_psi, command.c_delta)
        rows.append(sample_row(t, plant.state, plant.alpha, y, estimate, ref, command))
        if abs(plant.state[1]) > FALL_PITCH:
            break
        plant.advance(time_from_ns((k + 1) * step_ns) - t, command.c_left, command.c_right)
    return np.array(rows)


def _scenario_with_everything(law: str, duration: float = 1.5) -> Scenario:
    """Noise, disturbance on all channels, a slope ramp inside the run, x and yaw moves."""
    base = load_scenario("paper_scenario_2").with_overrides(law=law, duration=duration)
    return dataclasses.replace(
        base,
        initial_state=(0.0, 0.1, 0.0, 0.0, 0.0, 0.0),
        noise_power=1e-8,
        noise_seed=11,
        slope=SlopeProfile(0.0, (SlopeChange(0.4, 0.05, 0.3), SlopeChange(1.0, -0.02))),
        disturbance=(
            Sinusoid(0, 0.1, 3.0),
            Sinusoid(1, -0.2, 2.0, 0.5),
            Sinusoid(2, 0.05, 1.0),
        ),
        x_reference=Profile(0.0, (TrapezoidalMove(0.2, 0.3, 0.5, 1.0),)),
        delta_reference=Profile(0.1, (TrapezoidalMove(0.5, 0.2, 0.4, 2.0),)),
    )


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit-equal, NaN where NaN."""
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))


@pytest.mark.parametrize("law", ["coupled", "paper", "lqr"])
def test_compiled_loop_equals_the_classes_bit_for_bit(law: str) -> None:
    scenario = _scenario_with_everything(law)
    expected = class_loop(scenario)
    result = simulate(scenario)
    assert result.data.shape[1] == len(COLUMNS)
    assert _same(result.data, expected), np.nanmax(np.abs(result.data - expected))


def test_paper_model_and_eq18_reference_through_the_compiled_loop() -> None:
    scenario = dataclasses.replace(
        _scenario_with_everything("coupled").with_overrides(plant="paper"),
        psi_reference="paper",
        control_rate=333.0,  # a period that is not a whole number of plant steps
    )
    assert _same(simulate(scenario).data, class_loop(scenario))


def test_a_batch_equals_its_runs_one_by_one() -> None:
    """Different laws, rates, durations, slopes and disturbances in one batch (padding)."""
    flat = load_scenario("paper_scenario_1").with_overrides(duration=0.8)
    scenarios = [
        _scenario_with_everything("coupled"),
        dataclasses.replace(flat, mismatch={"M_p": 1.15}, control_rate=500.0),
        _scenario_with_everything("lqr", duration=1.0),
        _scenario_with_everything("paper", duration=2.0),  # falls: shorter series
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


def test_plain_python_fallback_runs_the_same_logic(tmp_path: Path) -> None:
    """NUMBA_DISABLE_JIT=1 runs kernels.py as Python: the same numbers (no fastmath)."""
    scenario = _scenario_with_everything("coupled", duration=0.3)
    compiled = simulate(scenario).data
    (tmp_path / "scenario.pkl").write_bytes(pickle.dumps(scenario))
    code = (
        "import pickle, sys, numpy as np\n"
        "from twsbr_core.simulation import simulate\n"
        "scenario = pickle.loads(open(sys.argv[1] + '/scenario.pkl', 'rb').read())\n"
        "np.save(sys.argv[1] + '/python.npy', simulate(scenario).data)\n"
    )
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    subprocess.run([sys.executable, "-c", code, str(tmp_path)], env=env, check=True, timeout=300)
    python = np.load(tmp_path / "python.npy")
    assert python.shape == compiled.shape
    np.testing.assert_allclose(python, compiled, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("law", ["coupled", "lqr"])
def test_observer_started_at_the_first_measurement(law: str) -> None:
    """observer.start_at_measurement: xh(0) positions = y(0), in the classes and compiled."""
    base = _scenario_with_everything(law)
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
