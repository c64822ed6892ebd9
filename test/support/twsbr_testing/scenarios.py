"""Scenarios shared by tests: one that exercises every input of the loop, and the same through
every motor and sensor model."""

from __future__ import annotations

import dataclasses

from twsbr_core.devices import ActuatorConfig, SensorConfig
from twsbr_core.plant import Sinusoid, SlopeChange, SlopeProfile
from twsbr_core.reference import Profile, TrapezoidalMove
from twsbr_core.scenario import Scenario, load_scenario


def scenario_with_everything(law: str, duration: float = 1.5) -> Scenario:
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


def scenario_with_devices(law: str, duration: float = 1.5) -> Scenario:
    """:func:`scenario_with_everything` through every motor and sensor model: a delay that is
    not a multiple of the period or of the plant step, a torque lag, a torque-speed curve, a
    motor limit below the controller's, encoders, an IMU with bias and noise, jitter."""
    base = scenario_with_everything(law, duration)
    return dataclasses.replace(
        base,
        actuator=ActuatorConfig(
            delay=0.0073, torque_limit=80.0, time_constant=0.004, no_load_speed=60.0
        ),
        sensors=SensorConfig(
            encoder_resolution=4096, pitch_noise_std=1e-3, pitch_bias=0.002,
            sample_jitter_std=2e-4,
        ),
    )


def scenario_with_expected_delay(law: str, duration: float = 1.5) -> Scenario:
    """:func:`scenario_with_devices` with the controller and observer told a loop delay
    (``control.expected_delay``, 1.5 periods: the command queues, the prediction, the led
    reference) that is not the actuator's."""
    base = scenario_with_devices(law, duration)
    return dataclasses.replace(
        base, controller=dataclasses.replace(base.controller, expected_delay=0.0075)
    )


def at_rest(law: str, psi0: float, torque_limit: float, duration: float = 5.0) -> Scenario:
    """Start at rest leaning ``psi0`` [rad] on flat ground, hold x = 0: no moves, slope,
    disturbance or noise; the observer starts at the first measurement with zero velocities;
    the controller and the motors limited to ``torque_limit`` [N m]."""
    base = load_scenario("paper_scenario_1").with_overrides(law=law, duration=duration)
    return dataclasses.replace(
        base,
        initial_state=(0.0, psi0, 0.0, 0.0, 0.0, 0.0),
        noise_power=0.0,
        slope=SlopeProfile(0.0, ()),
        disturbance=(),
        x_reference=Profile(0.0, ()),
        delta_reference=Profile(0.0, ()),
        observer=dataclasses.replace(
            base.observer, initial_estimate=(0.0,) * 6, start_at_measurement=True
        ),
        controller=dataclasses.replace(base.controller, torque_limit=torque_limit),
        actuator=dataclasses.replace(base.actuator, torque_limit=torque_limit),
    )
