"""The simulated robot's motors and sensors: what a real robot adds to eq. (1).

Each model is off by default, and off it changes no number (the shipped scenarios run as
before, bit for bit). Scenario keys ``actuator.*`` and ``sensors.*`` (the tunables table)
set them; :class:`~twsbr_core.plant.PlantSimulator` owns them and the kernels run them:

* actuator (phase 6 of the loop, :func:`~twsbr_core.kernels.actuated_advance`): a command
  acts ``delay`` [s] after it was computed (any value, integrated on the plant's fine step);
  each wheel is clamped to ``torque_limit`` [N m]; a first-order torque lag of
  ``time_constant`` [s]; a linear torque-speed curve that leaves no torque at
  ``no_load_speed`` [rad/s] (:func:`~twsbr_core.kernels.motor_torque`).
* sensors (phase 1, :func:`~twsbr_core.kernels.measure`): wheel encoders of
  ``encoder_resolution`` counts per revolution and an IMU pitch with ``pitch_bias`` and white
  ``pitch_noise_std`` [rad], combined as the ros2_control adapter does (x, delta from encoder
  angle + pitch); ``sample_jitter_std`` [s]: each sample is taken off its instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import kernels

#: The motors (:func:`actuator_record`): delay [ns], per-wheel clamp [N m], time constant
#: [s] (0: none), no-load speed [rad/s] (0: no curve), and the true wheel radius [m] and half
#: track [m] that turn (x', delta', psi') into wheel speeds relative to the body.
ACTUATOR = kernels.struct(
    ("delay_ns", np.int64),
    ("torque_limit", np.float64),
    ("time_constant", np.float64),
    ("no_load_speed", np.float64),
    ("wheel_radius", np.float64),
    ("half_track", np.float64),
)

#: The sensors (:func:`sensor_record`): whether any encoder / IMU model is on (``enabled``),
#: the encoder step [rad] (0: exact angles), the IMU's bias and noise std [rad], the jitter
#: std [s], and the wheel radius and track [m] the odometry assumes (the nominal robot's).
SENSORS = kernels.struct(
    ("enabled", np.bool_),
    ("encoder_step", np.float64),
    ("pitch_bias", np.float64),
    ("pitch_noise_std", np.float64),
    ("sample_jitter_std", np.float64),
    ("wheel_radius", np.float64),
    ("track", np.float64),
)

#: Columns of one sample's noise draws (:func:`~twsbr_core.kernels.measure`): the scenario's
#: white noise on (x, psi, delta), then standard normal draws for the IMU pitch and the jitter.
NOISE_COLUMNS = 5


def _check(name: str, value: float, ok: bool) -> None:
    if not (math.isfinite(value) and ok):
        raise ValueError(f"'{name}' must be finite and >= 0, got {value!r}")


@dataclass(frozen=True)
class ActuatorConfig:
    """The wheel motors of the simulated robot (scenario section ``actuator``).

    Attributes:
        delay: [s] a command computed at t_k acts from t_k + delay (0 before t_0 + delay).
        torque_limit: [N m] per-wheel clamp of the motors; None: none (a
            :class:`~twsbr_core.scenario.Scenario` sets it to ``control.torque_limit``).
        time_constant: [s] first-order lag of each wheel's torque (0: none).
        no_load_speed: [rad/s] wheel speed (relative to the body) at which the torque the
            motor gives in the direction of motion has fallen linearly to 0 (0: no curve).
    """

    delay: float = 0.0
    torque_limit: float | None = None
    time_constant: float = 0.0
    no_load_speed: float = 0.0

    def __post_init__(self) -> None:
        for name in ("delay", "time_constant", "no_load_speed"):
            _check(f"actuator.{name}", getattr(self, name), getattr(self, name) >= 0)
        if self.torque_limit is not None:
            _check("actuator.torque_limit", self.torque_limit, self.torque_limit > 0)

    @property
    def active(self) -> bool:
        """Whether anything but the clamp is modelled (a delay, a lag or a curve)."""
        return self.delay > 0 or self.time_constant > 0 or self.no_load_speed > 0


@dataclass(frozen=True)
class SensorConfig:
    """The sensors of the simulated robot (scenario section ``sensors``).

    Attributes:
        encoder_resolution: wheel encoder counts per revolution (0: exact wheel angles).
        pitch_noise_std: [rad] white noise of the IMU pitch, per sample.
        pitch_bias: [rad] constant error of the IMU pitch.
        sample_jitter_std: [s] each sample is taken at t_k + j, j ~ N(0, std^2) clipped to
            half a period, and still stamped t_k (0: on time).
    """

    encoder_resolution: int = 0
    pitch_noise_std: float = 0.0
    pitch_bias: float = 0.0
    sample_jitter_std: float = 0.0

    def __post_init__(self) -> None:
        for name in ("encoder_resolution", "pitch_noise_std", "sample_jitter_std"):
            _check(f"sensors.{name}", getattr(self, name), getattr(self, name) >= 0)
        if not math.isfinite(self.pitch_bias):
            raise ValueError(f"'sensors.pitch_bias' must be finite, got {self.pitch_bias!r}")

    @property
    def encoders_and_imu(self) -> bool:
        """Whether y is built from encoders and an IMU (any of those models is on)."""
        return self.encoder_resolution > 0 or self.pitch_noise_std > 0 or self.pitch_bias != 0

    @property
    def draws(self) -> bool:
        """Whether the sensors draw random numbers (pitch noise or jitter)."""
        return self.pitch_noise_std > 0 or self.sample_jitter_std > 0


def actuator_record(
    config: ActuatorConfig, wheel_radius: float, track: float
) -> np.ndarray:
    """The :data:`ACTUATOR` record of ``config`` for wheels of ``wheel_radius`` [m] ``track``
    [m] apart (no clamp when ``config.torque_limit`` is None).

    Raises:
        ValueError: a torque-speed curve without a torque limit (the curve scales it).
    """
    limit = math.inf if config.torque_limit is None else config.torque_limit
    if config.no_load_speed > 0 and not math.isfinite(limit):
        raise ValueError("'actuator.no_load_speed' needs a finite 'actuator.torque_limit'")
    return kernels.record(
        ACTUATOR,
        frozen=True,
        delay_ns=round(config.delay * 1e9),
        torque_limit=limit,
        time_constant=config.time_constant,
        no_load_speed=config.no_load_speed,
        wheel_radius=wheel_radius,
        half_track=0.5 * track,
    )


def sensor_record(config: SensorConfig, wheel_radius: float, track: float) -> np.ndarray:
    """The :data:`SENSORS` record of ``config``; odometry with ``wheel_radius`` and ``track``
    [m] (what the adapter is configured with: the nominal robot)."""
    step = 2 * math.pi / config.encoder_resolution if config.encoder_resolution else 0.0
    return kernels.record(
        SENSORS,
        frozen=True,
        enabled=config.encoders_and_imu,
        encoder_step=step,
        pitch_bias=config.pitch_bias,
        pitch_noise_std=config.pitch_noise_std,
        sample_jitter_std=config.sample_jitter_std,
        wheel_radius=wheel_radius,
        track=track,
    )


class SensorNoise:
    """The sensors' random draws: per sample two standard normals (IMU pitch, jitter).

    Seeded reproducibly from the scenario's ``noise.seed`` on a stream of its own
    (``numpy.random.default_rng([seed, 1])``), so the scenario's white noise keeps its draws.
    Sensors that draw nothing (no pitch noise, no jitter) give zeros without drawing.
    """

    def __init__(self, config: SensorConfig, seed: int = 0) -> None:
        self.enabled = config.draws
        self._rng = np.random.default_rng([seed, 1])

    def block(self, count: int) -> np.ndarray:
        """The next ``count`` samples' draws, shape (count, 2): the same numbers, in the same
        order, as ``count`` blocks of one."""
        if not self.enabled:
            return np.zeros((count, 2))
        return self._rng.standard_normal((count, 2))
