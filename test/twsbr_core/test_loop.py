"""The closed loop: its phases on the classes (ClosedLoop), the same step compiled, one row."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from twsbr_core.control import Command
from twsbr_core.loop import (
    COLUMNS,
    FALL_PITCH,
    ClosedLoop,
    build_controller,
    build_observer,
    build_plant,
    build_reference,
    run_compiled,
    sample_row,
)
from twsbr_core.observer import Estimate
from twsbr_core.plant import PlantSimulator
from twsbr_core.reference import ReferenceSample
from twsbr_core.timebase import sample_count, time_from_ns
from twsbr_testing.scenarios import scenario_with_everything


class RecordingPlant(PlantSimulator):
    """The simulator, logging what the loop asks of it (a plant of another kind works the
    same way: the loop only uses the Plant interface)."""

    #: (call, plant time, argument); the constructor's own kernel load included.
    calls: list[tuple[str, float, float]]

    def __init__(self, *args: object, **kwargs: object) -> None:
        self.calls = []
        super().__init__(*args, **kwargs)

    def measure(self, period: float) -> tuple[float, float, float]:
        self.calls.append(("measure", self.time, period))
        return super().measure(period)

    def advance(self, duration: float, c_left: float, c_right: float) -> None:
        self.calls.append(("advance", self.time, duration))
        super().advance(duration, c_left, c_right)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))


def test_the_loop_runs_every_sample_in_phase_order_on_any_plant():
    scenario = scenario_with_everything("coupled", duration=0.5)
    plant = build_plant(scenario, RecordingPlant)
    plant.calls.clear()  # the constructor loads its kernels
    loop = ClosedLoop.from_scenario(scenario, plant)
    rows = loop.run()
    n = sample_count(scenario.duration, scenario.control_rate)
    assert loop.done and not loop.fell and loop.k == n and rows.shape == (n, len(COLUMNS))
    times = [time_from_ns(k * loop.step_ns) for k in range(n)]
    assert rows[:, COLUMNS.index("t")].tolist() == times
    # Per sample: measured at t_k, then (but after the last) advanced to the next sample time.
    expected = []
    for k, t in enumerate(times):
        expected.append(("measure", t, loop.period))
        if k + 1 < n:
            expected.append(("advance", t, times[k + 1] - t))
    assert plant.calls == expected
    # The same numbers as on the simulator itself.
    assert _same(rows, ClosedLoop.from_scenario(scenario).run())


def test_the_first_sample_only_starts_the_observer_and_the_held_torque_is_zero():
    scenario = scenario_with_everything("coupled", duration=0.1)
    first = ClosedLoop.from_scenario(scenario).step()
    estimate = [first[COLUMNS.index(c)] for c in ("x_hat", "psi_hat", "x_dot_hat", "alpha_hat")]
    cfg = scenario.observer
    assert estimate == [*cfg.initial_estimate[:2], cfg.initial_estimate[3], cfg.initial_alpha]
    assert first[COLUMNS.index("P")] == cfg.p0


def test_the_loop_stops_at_the_first_sample_past_the_fall_pitch():
    scenario = scenario_with_everything("paper", duration=3.0)  # the paper law cannot balance
    loop = ClosedLoop.from_scenario(scenario)
    psi = loop.run()[:, COLUMNS.index("psi")]
    assert loop.fell and loop.done and loop.k < loop.n_samples
    assert abs(psi[-1]) > FALL_PITCH and np.all(np.abs(psi[:-1]) <= FALL_PITCH)


@pytest.mark.parametrize("law", ["coupled", "lqr"])
def test_the_compiled_step_is_the_class_step_bit_for_bit(law: str):
    """run_compiled on the classes' records, in segments, against ClosedLoop."""
    base = scenario_with_everything(law, duration=1.0)
    scenario = dataclasses.replace(
        base, observer=dataclasses.replace(base.observer, start_at_measurement=True)
    )
    expected = ClosedLoop.from_scenario(scenario).run()
    compiled = ClosedLoop.from_scenario(scenario).compiled()
    robot, n = compiled.record, int(compiled.record[0]["n_samples"])
    rows = np.full((n, len(COLUMNS)), math.nan)
    for k_stop in (1, 2, 77, n + 5):
        run_compiled(k_stop, robot, compiled.tables, compiled.noise, rows)
        assert robot[0]["k"] == min(k_stop, n)
    assert not robot[0]["fell"]
    assert _same(rows, expected)


def test_only_a_fresh_loop_of_matching_parts_compiles():
    lqr, coupled = scenario_with_everything("lqr"), scenario_with_everything("coupled")
    mixed = ClosedLoop(
        build_plant(lqr),
        build_observer(lqr),
        build_reference(lqr),
        build_controller(coupled),
        200.0,
        1.0,
    )
    with pytest.raises(ValueError, match="both its observer and its controller"):
        mixed.compiled()
    started = ClosedLoop.from_scenario(coupled)
    started.step()
    with pytest.raises(ValueError, match="only a fresh loop"):
        started.compiled()


def test_a_row_puts_every_value_under_its_column():
    estimate = Estimate(0.5, (11.0, 12.0, 13.0, 14.0, 15.0, 16.0), 17.0, 18.0)
    reference = ReferenceSample(0.5, (19.0, 20.0, 21.0), (22.0, 0.0, 0.0), (23.0, 24.0, 25.0))
    command = Command(26.0, 27.0, 28.0, 29.0, (30.0, 31.0), False)
    state = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    row = sample_row(0.5, state, 7.0, (8.0, 9.0, 10.0), estimate, reference, command)
    values = dict(zip(COLUMNS, row.tolist(), strict=True))
    assert values.pop("t") == 0.5 and math.isnan(values.pop("s_2"))  # two sliding values
    assert list(values.values()) == [float(v) for v in range(1, 32)]


def test_a_sensor_model_goes_into_the_measure_phase():
    """The seam of phase 1: a loop whose measurement is quantized to 1 mm / 1 mrad."""

    class QuantizedLoop(ClosedLoop):
        def measure(self) -> tuple[float, float, float]:
            return tuple(round(v, 3) for v in super().measure())  # type: ignore[return-value]

    scenario = scenario_with_everything("coupled", duration=0.3)
    measured = [COLUMNS.index(c) for c in ("y_x", "y_psi", "y_delta")]
    y = QuantizedLoop.from_scenario(scenario).run()[:, measured]
    assert np.array_equal(y, np.round(y, 3))
    assert not np.array_equal(y, ClosedLoop.from_scenario(scenario).run()[:, measured])
