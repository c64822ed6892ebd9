"""The closed loop: one control sample, phase by phase, for the classes and in compiled code.

Control sample k at t_k = k T (T the control period in integer nanoseconds,
:mod:`~twsbr_core.timebase`) runs these phases in this order; the ROS graph does the same, a
node per phase (sim, observer, reference, controller)::

    1. measure    y_k    = plant.measure(T)                       noisy positions
    2. estimate   est_k  = observer.update(t_k, y_k, u_{k-1})     (7) over [t_{k-1}, t_k]
    3. reference  ref_k  = reference.sample(t_k, est_k.alpha)     x_r, psi_ref(alpha-hat), delta_r
    4. control    u*_k   = controller.request(est_k, ref_k)       the law's torques, unlimited
    5. limit      u_k    = limited_command(u*_k, torque_limit)    per wheel, merged back
       record the sample (:data:`COLUMNS`); stop if :func:`fallen` (psi_k)
    6. apply      plant.advance(T, C_L, C_R)                      RK4 at the plant step, u_k held

The sample count is :func:`~twsbr_core.timebase.sample_count` (t_0 = 0 to the duration); u_{-1}
is zero and the observer's first sample only sets its time origin
(:func:`~twsbr_core.kernels.take_measurement`).

Two codings of that one sequence, with one kernel per phase shared by both:

* :class:`ClosedLoop` calls the classes the ROS nodes use, one call per phase, on any plant
  with the :class:`Plant` interface (:class:`~twsbr_core.plant.PlantSimulator`, MuJoCo's
  offline plant, the benchmark's solve_ivp plant). Tests and those comparisons run it.
* :func:`compiled_step` (run by :func:`run_compiled`) is the same sequence in compiled code
  on a :data:`ROBOT` record that :meth:`ClosedLoop.compiled` builds from the very records the
  classes hold; :mod:`twsbr_offline.batch` runs it for many robots in parallel, ``simulate``
  for one. A test checks the two codings against each other bit for bit
  (test/twsbr_offline/test_batch.py, test/twsbr_core/test_loop.py).

Seams for actuator and sensor models (issue 11; none is implemented yet)
------------------------------------------------------------------------
* **Sensors** belong to phase 1. Encoder quantization (x and delta from quantized wheel
  angles, :mod:`twsbr_ros2_control.kinematics`) and an IMU pitch (bias, noise, filter lag on
  psi) map the true state to y: :meth:`ClosedLoop.measure` (a plant wrapper's ``measure``,
  as MuJoCo's offline plant does with its odometry) and the one ``y = ...`` line of phase 1 in
  :func:`compiled_step`, with the sensor's parameters as a new record field of :data:`ROBOT`
  and its state (last angles, filter) beside ``plant_state``.
* **Actuators** belong to phase 6, which integrates the plant over [t_k, t_{k+1}] and may
  split that interval. A command delay d applies u_{k-1} until t_k + d and u_k after it:
  :meth:`ClosedLoop.apply` and phase 6 of :func:`compiled_step` then advance twice (held
  commands per piece; on the plant's fine step when d is a multiple of it). A first-order
  torque lag or a torque-speed curve changes the torque within a fine step:
  :func:`~twsbr_core.kernels.plant_advance` (which evaluates (C_psi, C_delta) once per
  interval, in one place) would carry the applied torques as extra RK4 states (the lag) or
  clamp them per stage by the wheel speed x'/R - psi' (the curve), with their parameters in
  :data:`~twsbr_core.plant.PLANT`. The controller's own wheel limit stays phase 5.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from . import kernels
from .baseline import LINEAR_OBSERVER, LQR, LinearObserver, LqrController
from .control import SLIDING_MODE, Command, ControlLaw, SlidingModeController, limited_command
from .kernels import FALL_PITCH as FALL_PITCH  # the fall rule, re-exported with the loop
from .kernels import fallen as fallen
from .models import make_model
from .observer import ADAPTIVE_OBSERVER, SAMPLING, AdaptiveObserver, Estimate
from .plant import PLANT, Disturbance, MeasurementNoise, PlantSimulator
from .reference import REFERENCE, ReferenceGenerator, ReferenceSample
from .scenario import Scenario
from .timebase import NS_PER_S, period_ns, sample_count, time_from_ns

#: Columns of the time series, in order. Units: SI (m, rad, m/s, rad/s, N m).
COLUMNS = (
    "t",
    *("x", "psi", "delta", "x_dot", "psi_dot", "delta_dot"),
    "alpha",
    *("y_x", "y_psi", "y_delta"),
    *("x_hat", "psi_hat", "delta_hat", "x_dot_hat", "psi_dot_hat", "delta_dot_hat"),
    *("alpha_hat", "P"),
    *("x_r", "x_r_dot", "x_r_ddot", "psi_ref", "delta_r", "delta_r_dot", "delta_r_ddot"),
    *("c_psi", "c_delta", "c_left", "c_right"),
    *("s_0", "s_1", "s_2"),
)


# --------------------------------------------------------------------------------------------
# The loop's parts, from a scenario.
def build_plant(scenario: Scenario, kind: type[PlantSimulator] = PlantSimulator) -> PlantSimulator:
    """The true robot of ``scenario`` (true parameters, slope, disturbance, noise); ``kind``:
    a subclass that integrates or measures otherwise (the benchmark's, a test's)."""
    return kind(
        make_model(scenario.plant_model, scenario.true_robot),
        scenario.initial_state,
        slope=scenario.slope,
        disturbance=Disturbance(scenario.disturbance),
        noise=MeasurementNoise(scenario.noise_power, scenario.noise_seed),
        step=scenario.plant_step,
    )


def build_observer(scenario: Scenario) -> AdaptiveObserver | LinearObserver:
    """Observer (7), or the baseline's linear observer when the law is ``lqr``."""
    model = make_model(scenario.control_model, scenario.robot)
    if scenario.controller.law == "lqr":
        return LinearObserver(model, scenario.observer)
    return AdaptiveObserver(model, scenario.observer)


def build_reference(scenario: Scenario) -> ReferenceGenerator:
    return ReferenceGenerator(
        make_model(scenario.control_model, scenario.robot),
        scenario.x_reference,
        scenario.delta_reference,
        psi_mode=scenario.psi_reference,
        alpha_limit=scenario.alpha_limit,
    )


def build_controller(scenario: Scenario) -> SlidingModeController | LqrController:
    """The scenario's law: sliding mode (coupled or paper), or the LQR baseline."""
    model = make_model(scenario.control_model, scenario.robot)
    if scenario.controller.law == "lqr":
        return LqrController(model, scenario.controller)
    return SlidingModeController(model, scenario.controller)


# --------------------------------------------------------------------------------------------
# One row of the time series, written once for both codings of the loop.
@kernels.jit
def _put(row: np.ndarray, i: int, values: Any) -> int:
    """Write ``values`` into ``row`` from column ``i`` on; the next free column."""
    for value in values:
        row[i] = value
        i += 1
    return i


@kernels.jit
def write_row(
    row: np.ndarray,
    t: float,
    state: Any,
    alpha: float,
    y: tuple[float, float, float],
    estimate: tuple[float, ...],
    alpha_hat: float,
    gain: float,
    reference: tuple[tuple[float, float, float], ...],
    torques: tuple[float, float, float, float],
    sliding: tuple[float, float, float],
) -> None:
    """Fill ``row`` in :data:`COLUMNS` order (torques: C_psi, C_delta, C_L, C_R)."""
    x_r, psi_r, delta_r = reference
    i = _put(row, 0, (t,))
    i = _put(row, i, state)
    i = _put(row, i, (alpha,))
    i = _put(row, i, y)
    i = _put(row, i, estimate)
    i = _put(row, i, (alpha_hat, gain))
    i = _put(row, i, x_r)
    i = _put(row, i, (psi_r[0],))
    i = _put(row, i, delta_r)
    i = _put(row, i, torques)
    _put(row, i, sliding)


def sample_row(
    t: float,
    state: Sequence[float],
    alpha: float,
    measurement: Sequence[float],
    estimate: Estimate,
    reference: ReferenceSample,
    command: Command,
) -> np.ndarray:
    """One row of the time series, in :data:`COLUMNS` order (missing sliding values: NaN)."""
    sliding = (*command.sliding, math.nan, math.nan, math.nan)[:3]
    row = np.empty(len(COLUMNS))
    write_row(
        row,
        float(t),
        tuple(float(v) for v in state),
        float(alpha),
        tuple(float(v) for v in measurement),
        estimate.state,
        float(estimate.alpha),
        float(estimate.adaptation_gain),
        reference.triples(),
        (command.c_psi, command.c_delta, command.c_left, command.c_right),
        tuple(float(v) for v in sliding),
    )
    return row


# --------------------------------------------------------------------------------------------
# The loop on the classes.
class Plant(Protocol):
    """What the loop needs of a plant: :class:`~twsbr_core.plant.PlantSimulator` has it."""

    #: Time [s]; the loop sets it to t_k before phase 1 (exact sample times, no drift).
    time: float

    @property
    def state(self) -> Sequence[float]:
        """True [x, psi, delta, x', psi', delta'] now (SI): recorded, and the fall rule's psi."""

    @property
    def alpha(self) -> float:
        """True slope [rad] now (recorded)."""

    def measure(self, period: float) -> tuple[float, float, float]:
        """y = (x [m], psi [rad], delta [rad]) now; ``period`` [s] is the sample period."""

    def advance(self, duration: float, c_left: float, c_right: float) -> None:
        """Integrate ``duration`` [s] with wheel torques (C_L, C_R) [N m] held."""


class Observer(Protocol):
    def update(
        self, time: float, measurement: Sequence[float], control: Sequence[float]
    ) -> Estimate: ...


class ClosedLoop:
    """The loop of the module docstring on the classes: :meth:`step` is one control sample.

    Args:
        plant: the robot (anything with the :class:`Plant` interface).
        observer, reference, controller: the classes the ROS nodes run (:func:`build_observer`,
            :func:`build_reference`, :func:`build_controller`).
        rate_hz: control rate [Hz].
        duration: run length [s] (:func:`~twsbr_core.timebase.sample_count` samples).
    """

    def __init__(
        self,
        plant: Plant,
        observer: Observer,
        reference: ReferenceGenerator,
        controller: ControlLaw,
        rate_hz: float,
        duration: float,
    ) -> None:
        self.plant = plant
        self.observer = observer
        self.reference = reference
        self.controller = controller
        self.step_ns = period_ns(rate_hz)
        self.period = time_from_ns(self.step_ns)
        self.n_samples = sample_count(duration, rate_hz)
        self.k = 0  # the next sample
        self.fell = False  # set by the fall rule on the plant's pitch
        self._held = (0.0, 0.0)  # u_{k-1} = (C_psi, C_delta) [N m], held since t_{k-1}

    @classmethod
    def from_scenario(cls, scenario: Scenario, plant: Plant | None = None) -> ClosedLoop:
        """The loop of ``scenario``; ``plant`` replaces its simulated robot (e.g. MuJoCo)."""
        return cls(
            plant if plant is not None else build_plant(scenario),
            build_observer(scenario),
            build_reference(scenario),
            build_controller(scenario),
            scenario.control_rate,
            scenario.duration,
        )

    @property
    def done(self) -> bool:
        """True after the last sample, or once the robot fell."""
        return self.fell or self.k >= self.n_samples

    def sample_time(self, k: int) -> float:
        """t_k [s], from integer nanoseconds (as the ROS stamps)."""
        return time_from_ns(k * self.step_ns)

    def step(self) -> np.ndarray:
        """Run sample k (phases 1-6) and return its row of the time series (:data:`COLUMNS`)."""
        t = self.sample_time(self.k)
        plant = self.plant
        plant.time = t
        y = self.measure()
        estimate = self.observer.update(t, y, self._held)
        reference = self.reference.sample(t, estimate.alpha)
        request = self.controller.request(estimate.state, estimate.alpha, reference)
        command = limited_command(*request, self.controller.config.torque_limit)
        self._held = (command.c_psi, command.c_delta)
        state = plant.state
        row = sample_row(t, state, plant.alpha, y, estimate, reference, command)
        self.k += 1
        self.fell = fallen(float(state[1]))
        if not self.done:
            self.apply(self.sample_time(self.k) - t, command)
        return row

    def measure(self) -> tuple[float, float, float]:
        """Phase 1: the plant's measurement (where a sensor model goes)."""
        return self.plant.measure(self.period)

    def apply(self, duration: float, command: Command) -> None:
        """Phase 6: the plant over the next ``duration`` [s] (where an actuator model goes)."""
        self.plant.advance(duration, command.c_left, command.c_right)

    def run(self) -> np.ndarray:
        """Every remaining sample; the rows, shape (samples, len(COLUMNS))."""
        rows = []
        while not self.done:
            rows.append(self.step())
        return np.array(rows).reshape(-1, len(COLUMNS))

    def compiled(self) -> CompiledRobot:
        """This loop as :func:`run_compiled` takes it, from sample 0 (a fresh loop on a
        :class:`~twsbr_core.plant.PlantSimulator`): the same records, tables and noise draws
        (drawn from the plant's generator, so step the compiled robot, not this loop).

        Raises:
            ValueError: after a sample has run, on another plant, or for an LQR controller
                with observer (7) (or the other way round).
        """
        plant, observer, controller = self.plant, self.observer, self.controller
        if self.k != 0 or not isinstance(plant, PlantSimulator):
            raise ValueError("only a fresh loop on a PlantSimulator can be compiled")
        baseline = isinstance(observer, LinearObserver)
        if baseline != isinstance(controller, LqrController):
            raise ValueError("the LQR baseline needs both its observer and its controller")
        adaptive, linear = (None, observer) if baseline else (observer, None)
        sliding, lqr = (None, controller) if baseline else (controller, None)
        record = kernels.record(
            ROBOT,
            plant=plant.params,
            sampling=observer.sampling,
            observer=_gains_or_zero(adaptive, ADAPTIVE_OBSERVER),
            linear_observer=_gains_or_zero(linear, LINEAR_OBSERVER),
            reference=self.reference.params,
            controller=_gains_or_zero(sliding, SLIDING_MODE),
            lqr=_gains_or_zero(lqr, LQR),
            baseline=baseline,
            torque_limit=controller.config.torque_limit,
            step_ns=self.step_ns,
            n_samples=self.n_samples,
            k=0,
            fell=False,
            held_psi=0.0,
            held_delta=0.0,
            plant_state=plant.state,
            adaptive_state=adaptive.initial_state() if adaptive else 0.0,
            linear_state=linear.initial_state() if linear else 0.0,
        )
        tables = RobotTables(
            plant.slope.changes_array(),
            plant.disturbance.as_array(),
            self.reference.x_profile.moves_array(),
            self.reference.delta_profile.moves_array(),
        )
        return CompiledRobot(record, tables, plant.noise.block(self.n_samples, self.period))


# --------------------------------------------------------------------------------------------
# The loop in compiled code, one ROBOT record per robot.
#: One robot of the compiled loop: the classes' records (the unused observer and law of the
#: other kind stay zero), the loop's settings and its state between samples.
ROBOT = kernels.struct(
    ("plant", PLANT),
    ("sampling", SAMPLING),
    ("observer", ADAPTIVE_OBSERVER),
    ("linear_observer", LINEAR_OBSERVER),
    ("reference", REFERENCE),
    ("controller", SLIDING_MODE),
    ("lqr", LQR),
    ("baseline", np.bool_),  # LQR + Luenberger observer instead of a sliding mode + (7)
    ("torque_limit", np.float64),  # phase 5, per wheel [N m]
    ("step_ns", np.int64),  # control period [ns]
    ("n_samples", np.int64),
    ("k", np.int64),  # next sample
    ("fell", np.bool_),
    ("held_psi", np.float64),  # u_{k-1} = (C_psi, C_delta) [N m]
    ("held_delta", np.float64),
    ("plant_state", np.float64, (6,)),  # true state, state order (SI)
    ("adaptive_state", np.float64, (kernels.ADAPTIVE_STATE_SIZE,)),  # z of observer (7)
    ("linear_state", np.float64, (6,)),  # x-hat of the linear observer
)


class RobotTables(NamedTuple):
    """One robot's tables beside its :data:`ROBOT` record (their lengths differ between
    robots): slope changes and disturbance terms of the plant, the moves of x_r and delta_r."""

    slope_changes: np.ndarray  # plant.SLOPE_CHANGE rows
    disturbance: np.ndarray  # plant.SINUSOID rows
    x_moves: np.ndarray  # reference.MOVE rows
    delta_moves: np.ndarray  # reference.MOVE rows


@dataclass
class CompiledRobot:
    """What :func:`run_compiled` takes for one robot (:meth:`ClosedLoop.compiled`)."""

    record: np.ndarray  # ROBOT: the parts' records and the loop's state
    tables: RobotTables
    noise: np.ndarray  # (n_samples, 3): the measurement noise draws, sample by sample


def _gains_or_zero(part: Any, dtype: np.dtype) -> Any:
    return part.gains if part is not None else np.zeros(1, dtype)


@kernels.jit
def compiled_step(robot: Any, tables: RobotTables, noise: np.ndarray, row: np.ndarray) -> None:
    """Sample ``robot.k`` of one robot (phases 1-6), its ``row`` of the time series filled.

    ``noise``: this sample's measurement noise draw (x, psi, delta).
    """
    k = robot["k"]
    t = (k * robot["step_ns"]) / NS_PER_S
    state = robot["plant_state"]
    # 1. measure
    y = (state[0] + noise[0], state[1] + noise[1], state[2] + noise[2])
    # 2. estimate, over [t_{k-1}, t_k] with u_{k-1} held
    u = (robot["held_psi"], robot["held_delta"])
    if robot["baseline"]:
        x_hat = robot["linear_state"]
        interval, steps, y_prev = kernels.take_measurement(robot["sampling"], x_hat, t, y)
        if steps > 0:
            kernels.linear_observer_integrate(
                robot["linear_observer"], x_hat, interval, steps, y_prev, y, u
            )
        estimate = (x_hat[0], x_hat[1], x_hat[2], x_hat[3], x_hat[4], x_hat[5])
        alpha_hat, gain = 0.0, math.nan
    else:
        z = robot["adaptive_state"]
        interval, steps, y_prev = kernels.take_measurement(robot["sampling"], z, t, y)
        if steps > 0:
            kernels.adaptive_observer_integrate(robot["observer"], z, interval, steps, y_prev, y, u)
        estimate, alpha_hat, gain = kernels.adaptive_observer_estimate(z)
    # 3. reference
    reference = kernels.reference_sample(
        robot["reference"], tables.x_moves, tables.delta_moves, t, alpha_hat
    )
    # 4. control
    if robot["baseline"]:
        c_psi, c_delta = kernels.lqr_command(robot["lqr"], estimate, reference)
        sliding = (math.nan, math.nan, math.nan)
    else:
        c_psi, c_delta, s0, s1, s2 = kernels.sliding_mode_command(
            robot["controller"], estimate, alpha_hat, reference
        )
        sliding = (s0, s1, s2)
    # 5. limit
    c_psi, c_delta, c_left, c_right, _ = kernels.limit_torques(
        c_psi, c_delta, robot["torque_limit"]
    )
    robot["held_psi"] = c_psi
    robot["held_delta"] = c_delta
    alpha = kernels.slope_at(robot["plant"]["slope_initial"], tables.slope_changes, t)
    torques = (c_psi, c_delta, c_left, c_right)
    write_row(row, t, state, alpha, y, estimate, alpha_hat, gain, reference, torques, sliding)
    robot["k"] = k + 1
    if kernels.fallen(state[1]):
        robot["fell"] = True
        return
    # 6. apply, over [t_k, t_{k+1}]
    if k + 1 < robot["n_samples"]:
        duration = ((k + 1) * robot["step_ns"]) / NS_PER_S - t
        slope_changes, disturbance = tables.slope_changes, tables.disturbance
        kernels.plant_advance(
            robot["plant"], state, t, duration, c_left, c_right, slope_changes, disturbance
        )


@kernels.jit
def run_compiled(
    k_stop: int, robot: Any, tables: RobotTables, noise: np.ndarray, rows: np.ndarray
) -> None:
    """Samples ``robot.k`` up to ``k_stop`` (exclusive), the robot's last one or its fall.

    ``noise`` (n_samples, 3) and ``rows`` (n_samples, len(COLUMNS)) by sample index.
    """
    robot = kernels.fields(robot)
    stop = min(k_stop, robot["n_samples"])
    while robot["k"] < stop and not robot["fell"]:
        k = robot["k"]
        compiled_step(robot, tables, noise[k], rows[k])
