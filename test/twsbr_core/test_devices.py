"""The simulated robot's motors and sensors: delay, clamp, lag, torque-speed curve, encoders,
IMU, jitter, each against a reference computed another way."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from twsbr_core import kernels
from twsbr_core.commands import COMMAND_QUEUE
from twsbr_core.devices import ActuatorConfig, SensorConfig
from twsbr_core.loop import COLUMNS, ClosedLoop, build_plant
from twsbr_core.models import PhysicalModel
from twsbr_core.plant import MeasurementNoise, PlantSimulator
from twsbr_core.timebase import time_from_ns
from twsbr_offline.simulation import simulate
from twsbr_testing.scenarios import scenario_with_everything

MODEL = PhysicalModel()
PERIOD_NS = 5_000_000  # 200 Hz
START = (0.0, 0.05, 0.0, 0.1, -0.2, 0.3)


def _commands(n: int) -> list[tuple[float, float]]:
    """A command sequence that changes every sample (C_L, C_R) [N m]."""
    return [(10.0 * math.sin(0.7 * k) + 3.0, -8.0 * math.cos(0.4 * k)) for k in range(n)]


def _sample_time(k: int) -> float:
    return time_from_ns(k * PERIOD_NS)


def _drive(plant: PlantSimulator, commands: list[tuple[float, float]]) -> list[list[float]]:
    """Issue command k at t_k and advance to t_{k+1}, as the loop does; the states at t_k."""
    states = []
    for k, (left, right) in enumerate(commands):
        plant.time = _sample_time(k)
        states.append(plant.state)
        plant.advance(_sample_time(k + 1) - _sample_time(k), left, right)
    return states


# --------------------------------------------------------------------------------------------
# actuator.delay
@pytest.mark.parametrize("samples", [1, 2, 3])
def test_a_delay_of_whole_periods_is_the_command_that_many_samples_late(samples: int) -> None:
    commands = _commands(40)
    delay = samples * PERIOD_NS / 1e9
    delayed = PlantSimulator(MODEL, START, actuator=ActuatorConfig(delay=delay))
    reference = PlantSimulator(MODEL, START)
    late = [(0.0, 0.0)] * samples + commands[:-samples]  # zero before t_0 + delay
    assert _drive(delayed, commands) == _drive(reference, late)  # bit for bit: no split
    assert delayed.state == reference.state


@pytest.mark.parametrize("delay", [0.0025, 0.0073, 0.0125])
def test_a_fractional_delay_switches_commands_within_the_interval(delay: float) -> None:
    """Against a hand-split integration: over [t_k, t_{k+1}] the command of sample j acts
    from t_j + delay, each piece integrated on the fine step with its own command."""
    commands = _commands(40)
    delayed = PlantSimulator(MODEL, START, actuator=ActuatorConfig(delay=delay))
    got = _drive(delayed, commands)
    reference = PlantSimulator(MODEL, START)
    expected = []
    whole, fraction = divmod(round(delay * 1e9), PERIOD_NS)
    for k in range(len(commands)):
        t0, t1 = _sample_time(k), _sample_time(k + 1)
        expected.append(reference.state)
        switch = time_from_ns(k * PERIOD_NS + fraction)  # where command k - whole starts
        before = commands[k - whole - 1] if k - whole - 1 >= 0 else (0.0, 0.0)
        after = commands[k - whole] if k - whole >= 0 else (0.0, 0.0)
        reference.time = t0
        reference.advance(switch - t0, *before)
        reference.time = switch
        reference.advance(t1 - switch, *after)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13)
    np.testing.assert_allclose(delayed.state, reference.state, rtol=0, atol=1e-13)


def test_before_the_first_command_acts_the_torque_is_zero() -> None:
    delayed = PlantSimulator(MODEL, START, actuator=ActuatorConfig(delay=0.012))
    free = PlantSimulator(MODEL, START)
    _drive(delayed, [(50.0, 50.0), (50.0, 50.0)])  # to t = 10 ms, before 12 ms
    _drive(free, [(0.0, 0.0), (0.0, 0.0)])
    assert delayed.state == free.state


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 40_000_000), st.floats(0.0, 0.02), st.integers(0, 30))
def test_pieces_cover_the_interval_with_the_acting_commands(
    delay_ns: int, t0: float, pushed: int
) -> None:
    """command_pieces: contiguous pieces from t0 to t1; each piece's command is the newest
    whose start (stamp + delay) is not after the piece's start."""
    queue = np.zeros(1, COMMAND_QUEUE)
    stamps = [k * PERIOD_NS for k in range(pushed)]
    for k, stamp in enumerate(stamps):
        kernels.queue_push(queue, stamp, float(k), 0.0, 0.0, 0.0)
    out = np.empty((65, 3))
    n = kernels.command_pieces(queue, delay_ns, t0, 0.005, out)
    assert out[0, 0] == t0 and math.isclose(out[n - 1, 0] + out[n - 1, 1], t0 + 0.005)
    for i in range(n):
        start = out[i, 0]
        if i:
            assert math.isclose(start, out[i - 1, 0] + out[i - 1, 1], abs_tol=1e-15)
        acting = [k for k, s in enumerate(stamps) if (s + delay_ns) / 1e9 <= start + 1e-12]
        assert out[i, 2] == (acting[-1] % 64 if acting else -1)


def test_a_repeated_stamp_is_not_queued_twice() -> None:
    queue = np.zeros(1, COMMAND_QUEUE)
    assert kernels.queue_push(queue, 5, 1.0, 0.0, 0.0, 0.0)
    assert not kernels.queue_push(queue, 5, 2.0, 0.0, 0.0, 0.0)
    assert not kernels.queue_push(queue, 4, 2.0, 0.0, 0.0, 0.0)
    assert queue[0]["pushed"] == 1 and queue[0]["c_psi"][0] == 1.0


# --------------------------------------------------------------------------------------------
# actuator.torque_limit, time_constant, no_load_speed
def test_the_motor_clamp_is_the_plants_own() -> None:
    clamped = PlantSimulator(MODEL, START, actuator=ActuatorConfig(torque_limit=10.0))
    reference = PlantSimulator(MODEL, START)
    clamped.advance(0.02, 50.0, -30.0)
    reference.advance(0.02, 10.0, -10.0)
    assert clamped.state == reference.state


def test_the_torque_lag_is_a_first_order_step_response() -> None:
    time_constant, torque = 0.02, 6.0
    lagged = PlantSimulator(MODEL, (0.0,) * 6, actuator=ActuatorConfig(time_constant=0.02))
    for k in range(1, 11):
        lagged.time = _sample_time(k - 1)
        lagged.advance(_sample_time(k) - _sample_time(k - 1), torque, torque)
        expected = torque * (1.0 - math.exp(-_sample_time(k) / time_constant))
        assert lagged.motor_torques == pytest.approx((expected, expected), rel=0, abs=1e-12)

    # The body feels C(t) = C (1 - exp(-t / T)): against an adaptive integration of eq. (1).
    def rhs(t: float, s: np.ndarray) -> list[float]:
        c = torque * (1.0 - math.exp(-t / time_constant))
        f1, f2, g11, g21, _ = MODEL.terms(s[1], s[4], 0.0)
        return [s[3], s[4], s[5], f1 + g11 * c, f2 + g21 * c, 0.0]

    exact = solve_ivp(rhs, (0.0, 0.05), np.zeros(6), rtol=1e-11, atol=1e-13).y[:, -1]
    np.testing.assert_allclose(lagged.state, exact, rtol=0, atol=1e-9)


def test_the_lag_is_stable_for_any_time_constant() -> None:
    """A time constant far below the plant step (exact exponential, no RK4 stiffness)."""
    fast = PlantSimulator(MODEL, START, actuator=ActuatorConfig(time_constant=1e-6))
    fast.advance(0.01, 4.0, -2.0)
    assert fast.motor_torques == pytest.approx((4.0, -2.0), abs=1e-12)
    assert all(math.isfinite(v) for v in fast.state)


@given(st.floats(-200.0, 200.0), st.floats(-50.0, 50.0))
def test_the_torque_speed_curve_falls_linearly_in_the_direction_of_motion(
    command: float, speed: float
) -> None:
    limit, no_load = 20.0, 40.0
    command = max(-limit, min(limit, command))
    got = kernels.motor_torque(command, speed, limit, no_load)
    upper = limit * min(1.0, max(0.0, 1.0 - speed / no_load))
    lower = -limit * min(1.0, max(0.0, 1.0 + speed / no_load))
    assert got == min(upper, max(lower, command))
    assert kernels.motor_torque(limit, 0.5 * no_load, limit, no_load) == 0.5 * limit
    assert kernels.motor_torque(-limit, 0.5 * no_load, limit, no_load) == -limit  # braking
    assert kernels.motor_torque(limit, no_load, limit, no_load) == 0.0
    assert kernels.motor_torque(command, speed, limit, 0.0) == command  # no curve


def test_the_curve_acts_at_the_wheel_speed_relative_to_the_body() -> None:
    """x' = R w, psi' = 0, no yaw: both motors at w; the x acceleration is f1 + g11 C with
    C = limit (1 - w / w0)."""
    limit, no_load, speed = 20.0, 40.0, 10.0
    radius = MODEL.params.R
    state = (0.0, 0.0, 0.0, radius * speed, 0.0, 0.0)
    plant = PlantSimulator(
        MODEL, state, actuator=ActuatorConfig(torque_limit=limit, no_load_speed=no_load)
    )
    dt = 1e-7
    plant.advance(dt, limit, limit)
    f1, _, g11, _, _ = MODEL.terms(0.0, 0.0, 0.0)
    expected = f1 + g11 * limit * (1.0 - speed / no_load)
    assert (plant.state[3] - state[3]) / dt == pytest.approx(expected, rel=1e-5)
    # Spinning (delta' > 0): the right wheel turns faster, so it has less torque.
    spin = PlantSimulator(
        MODEL, (0.0, 0.0, 0.0, 0.0, 0.0, 2.0),
        actuator=ActuatorConfig(torque_limit=limit, no_load_speed=no_load),
    )
    spin.advance(dt, limit, limit)
    yaw_acceleration = spin.state[5] - 2.0
    assert yaw_acceleration < 0  # C_delta = (C_R - C_L) / 2 < 0


# --------------------------------------------------------------------------------------------
# sensors.*
def _sensed(config: SensorConfig, state: tuple[float, ...], seed: int = 0) -> PlantSimulator:
    return PlantSimulator(MODEL, state, noise=MeasurementNoise(0.0, seed), sensors=config)


@pytest.mark.parametrize("psi", [0.0, 0.13])
def test_encoders_quantize_the_wheel_angles_relative_to_the_body(psi: float) -> None:
    counts = 1024
    step = 2 * math.pi / counts
    radius, track = MODEL.params.R, MODEL.params.D
    seen_x, seen_delta = set(), set()
    for x in np.linspace(0.0, 0.02, 401):
        for delta in (0.0, 0.0031):
            y = _sensed(SensorConfig(encoder_resolution=counts), (x, psi, delta, 0, 0, 0))
            y_x, y_psi, y_delta = y.measure(0.005)
            assert y_psi == psi  # an exact IMU
            # Each wheel's encoder reads phi - psi rounded to whole counts.
            left = round((x / radius - delta * track / (2 * radius) - psi) / step)
            right = round((x / radius + delta * track / (2 * radius) - psi) / step)
            assert y_x == pytest.approx(radius * (0.5 * (left + right) * step + psi), abs=1e-12)
            assert y_delta == pytest.approx(radius * (right - left) * step / track, abs=1e-12)
            assert abs(y_x - x) <= 0.5 * radius * step + 1e-12
            seen_x.add(round(y_x, 12))
            seen_delta.add(round(y_delta, 12))
    # The quantization step of x is R 2 pi / counts (both wheels move together).
    levels = np.diff(sorted(seen_x))
    assert levels.min() == pytest.approx(0.5 * radius * step, rel=1e-6)


def test_the_imu_bias_and_noise_reach_psi_and_x_as_the_adapter_builds_x() -> None:
    state = (0.3, 0.1, 0.2, 0, 0, 0)
    bias = _sensed(SensorConfig(pitch_bias=0.01), state).measure(0.005)
    assert bias[1] == pytest.approx(0.11, abs=1e-15)
    assert bias[0] == pytest.approx(0.3 + MODEL.params.R * 0.01, abs=1e-14)  # R (enc + pitch)
    assert bias[2] == pytest.approx(0.2, abs=1e-14)  # the pitch cancels in delta
    noisy = _sensed(SensorConfig(pitch_noise_std=1e-3), state, seed=4)
    ys = np.array([noisy.measure(0.005) for _ in range(4000)])
    pitch_error = ys[:, 1] - 0.1
    assert np.std(pitch_error) == pytest.approx(1e-3, rel=0.05)
    np.testing.assert_allclose(ys[:, 0] - 0.3, MODEL.params.R * pitch_error, atol=1e-14)
    again = _sensed(SensorConfig(pitch_noise_std=1e-3), state, seed=4)
    assert again.measure(0.005) == tuple(ys[0])  # seeded


def test_jitter_takes_the_sample_off_its_instant() -> None:
    period, std = 0.005, 5e-4
    rates = (0.4, -0.8, 2.0)
    plant = _sensed(SensorConfig(sample_jitter_std=std), (1.0, 0.1, 0.2, *rates), seed=3)
    ys = np.array([plant.measure(period) for _ in range(3000)])
    offsets = (ys[:, 0] - 1.0) / rates[0]
    assert np.max(np.abs(offsets)) <= 0.5 * period
    assert np.std(offsets) == pytest.approx(std, rel=0.06)
    np.testing.assert_allclose((ys[:, 1] - 0.1) / rates[1], offsets, atol=1e-12)
    np.testing.assert_allclose((ys[:, 2] - 0.2) / rates[2], offsets, atol=1e-12)


def test_sensor_draws_leave_the_scenario_noise_as_it_was() -> None:
    """The sensors draw from a stream of their own: noise.power's draws do not move."""
    state = (0.0, 0.1, 0.0, 0, 0, 0)
    plain = PlantSimulator(MODEL, state, noise=MeasurementNoise(1e-8, 9))
    sensed = PlantSimulator(
        MODEL, state, noise=MeasurementNoise(1e-8, 9), sensors=SensorConfig(sample_jitter_std=1e-4)
    )
    for _ in range(20):
        assert plain.measure(0.005) == sensed.measure(0.005)  # at rest jitter moves nothing


# --------------------------------------------------------------------------------------------
# In the loop
def test_every_model_off_changes_no_number() -> None:
    scenario = scenario_with_everything("coupled", duration=0.5)
    off = dataclasses.replace(
        scenario, actuator=ActuatorConfig(torque_limit=1e4), sensors=SensorConfig()
    )
    assert np.array_equal(simulate(off).data, simulate(scenario).data, equal_nan=True)


def test_the_plant_of_a_scenario_clamps_at_the_controllers_limit_unless_told() -> None:
    scenario = scenario_with_everything("coupled", duration=0.1)
    assert build_plant(scenario).params[0]["actuator"]["torque_limit"] == 100.0
    own = dataclasses.replace(scenario, actuator=ActuatorConfig(torque_limit=30.0))
    assert build_plant(own).params[0]["actuator"]["torque_limit"] == 30.0
    assert own.controller.torque_limit == 100.0  # what the law assumes stays


def test_a_delayed_loop_applies_each_command_late() -> None:
    """The loop through a 2-sample delay: the torque acting on [t_k, t_{k+1}] is the one
    recorded at t_{k-2} (checked against a plant driven by hand with the recorded torques)."""
    scenario = dataclasses.replace(
        scenario_with_everything("coupled", duration=0.3), actuator=ActuatorConfig(delay=0.01)
    )
    loop = ClosedLoop.from_scenario(scenario)
    rows = loop.run()
    left, right = rows[:, COLUMNS.index("c_left")], rows[:, COLUMNS.index("c_right")]
    plant = build_plant(dataclasses.replace(scenario, actuator=ActuatorConfig()))
    for k in range(len(rows) - 1):
        plant.time = _sample_time(k)
        plant.measure(loop.period)  # the same noise draws
        j = k - 2
        plant.advance(
            _sample_time(k + 1) - _sample_time(k),
            left[j] if j >= 0 else 0.0,
            right[j] if j >= 0 else 0.0,
        )
    assert plant.state == loop.plant.state

