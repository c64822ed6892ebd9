"""The closed loop: one control sample, phase by phase, for the classes and in compiled code.

Control sample k at t_k = k T (T the control period in integer nanoseconds,
:mod:`~twsbr_core.timebase`) runs these phases in this order; the ROS graph does the same, a
node per phase (sim, observer, reference, controller)::

    1. measure    y_k    = plant.measure(T)                       positions, through the sensors
    2. estimate   est_k  = observer.update(t_k, y_k, u_{k-1})     (7) over [t_{k-1}, t_k]
    3. reference  ref_k  = reference.sample(t_k, est_k.alpha)     x_r, psi_ref(alpha-hat), delta_r
    4. control    u*_k   = controller.request(est_k, ref_k)       the law's torques, unlimited
    5. limit      u_k    = allocate(u*_k, torque_limit)           within the limit per wheel
       record the sample (:data:`COLUMNS`); stop if :func:`fallen` (psi_k)
    6. apply      plant.advance(T, C_L, C_R)                      RK4, through the motors

Phases 4 and 5 are ``controller.compute`` (the balance-first or per-wheel allocation of
:func:`~twsbr_core.kernels.allocate_torques`). With an expected delay d_e
(``control.expected_delay``) the loop assumes the command of t_k acts from t_k + d_e: the
observer integrates each interval with the commands as they act (its command queue), the
reference is that of t_k + d_e, and the law runs on the estimate predicted to t_k + d_e over
the commands in flight (:func:`~twsbr_core.kernels.predict_state`).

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

Actuator and sensor models (issue 11; :mod:`twsbr_core.devices`, all off by default)
--------------------------------------------------------------------------------------
Both live in the plant (:class:`~twsbr_core.plant.PlantSimulator` and its :data:`PLANT`
record), so the classes, the compiled loop and the simulator node run the same kernels:

* **Sensors**, phase 1: :func:`~twsbr_core.kernels.measure` maps the true state to y
  (encoders and an IMU pitch combined as the ros2_control adapter does, sample-time jitter),
  from one row of noise draws per sample (the scenario's white noise, then the sensors'
  standard normal draws: :meth:`~twsbr_core.plant.PlantSimulator.noise_block`).
* **Actuators**, phase 6: :func:`~twsbr_core.kernels.actuated_advance` integrates
  [t_k, t_{k+1}] through the motors: with a delay d the command joins the plant's command
  queue (:mod:`twsbr_core.commands`) and the interval is split where the acting command
  changes; each piece runs :func:`~twsbr_core.kernels.plant_advance` (clamp to the motors'
  limit, then RK4 with the torque lag and the torque-speed curve evaluated per stage). The
  controller's own wheel limit stays phase 5. A plant other than the simulator (MuJoCo's,
  the benchmark's) brings its own ``measure`` and ``advance``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from . import kernels
from .baseline import LINEAR_OBSERVER, LQR, LinearObserver, LqrController
from .commands import COMMAND_QUEUE
from .control import (
    LINEAR_OBSERVER_LAWS,
    PREDICTION,
    SLIDING_MODE,
    Command,
    ControlLaw,
    SlidingModeController,
)
from .disturbance_observer import DISTURBANCE_OBSERVER, DisturbanceObserver
from .kernels import FALL_PITCH as FALL_PITCH  # the fall rule, re-exported with the loop
from .kernels import fallen as fallen
from .laws import PROVIDERS, provided_law
from .models import make_model
from .observer import ADAPTIVE_OBSERVER, SAMPLING, AdaptiveObserver, Estimate
from .plant import PLANT, Disturbance, MeasurementNoise, PlantSimulator
from .reference import REFERENCE, ReferenceGenerator, ReferenceSample
from .scenario import Scenario
from .timebase import NS_PER_S, period_ns, sample_count, time_from_ns

#: Laws :func:`compiled_step` runs (kernels); the others (``mpc``: a QP solver called from
#: Python) run on the classes only (:class:`ClosedLoop`).
COMPILED_LAWS = ("robust", "coupled", "paper", "lqr")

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
    """The true robot of ``scenario`` (true parameters, slope, disturbance, noise, motors,
    sensors; the odometry of the nominal robot); ``kind``: a subclass that integrates or
    measures otherwise (the benchmark's, a test's)."""
    return kind(
        make_model(scenario.plant_model, scenario.true_robot),
        scenario.initial_state,
        slope=scenario.slope,
        disturbance=Disturbance(scenario.disturbance),
        noise=MeasurementNoise(scenario.noise_power, scenario.noise_seed),
        step=scenario.plant_step,
        actuator=scenario.actuator,
        sensors=scenario.sensors,
        odometry=(scenario.robot.R, scenario.robot.D),
    )


def build_observer(scenario: Scenario) -> AdaptiveObserver | LinearObserver | DisturbanceObserver:
    """Observer (7), the baseline's linear observer when the law is ``lqr`` or ``mpc``, or (7)
    with the disturbance model when ``observer.disturbance_model`` names frequencies; (7) and
    the linear observer with the controller's expected delay (their command queue)."""
    model = make_model(scenario.control_model, scenario.robot)
    delay = scenario.controller.expected_delay
    if scenario.controller.law in LINEAR_OBSERVER_LAWS:
        return LinearObserver(model, scenario.observer, expected_delay=delay)
    if scenario.disturbance_model.active:  # no command queue: the scenario refuses a delay
        return DisturbanceObserver(model, scenario.observer, scenario.disturbance_model)
    return AdaptiveObserver(model, scenario.observer, expected_delay=delay)


def build_reference(scenario: Scenario) -> ReferenceGenerator:
    """x_r, psi_ref, delta_r, led by the controller's expected delay."""
    return ReferenceGenerator(
        make_model(scenario.control_model, scenario.robot),
        scenario.x_reference,
        scenario.delta_reference,
        psi_mode=scenario.psi_reference,
        alpha_limit=scenario.alpha_limit,
        lead=scenario.controller.expected_delay,
    )


def build_controller(scenario: Scenario) -> ControlLaw:
    """The scenario's law: sliding mode (robust, coupled or paper), the LQR baseline, or a law
    another package provides (``mpc``: :mod:`twsbr_core.laws`)."""
    if scenario.controller.law in PROVIDERS:
        return provided_law(scenario.controller.law)(scenario)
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
        command = self.controller.compute(estimate.state, estimate.alpha, reference)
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
            ValueError: after a sample has run, on another plant, for a law outside
                :data:`COMPILED_LAWS`, or for an LQR controller with observer (7) (or the
                other way round).
        """
        plant, observer, controller = self.plant, self.observer, self.controller
        if self.k != 0 or not isinstance(plant, PlantSimulator):
            raise ValueError("only a fresh loop on a PlantSimulator can be compiled")
        if not isinstance(controller, (SlidingModeController, LqrController)):
            raise ValueError(f"{type(controller).__name__} has no compiled coding "
                             f"(compiled laws: {', '.join(COMPILED_LAWS)})")
        baseline = isinstance(observer, LinearObserver)
        if baseline != isinstance(controller, LqrController):
            raise ValueError("the LQR baseline needs both its observer and its controller")
        adaptive, linear = (None, observer) if baseline else (observer, None)
        dob = adaptive if isinstance(adaptive, DisturbanceObserver) else None
        adaptive = None if dob is not None else adaptive
        sliding, lqr = (None, controller) if baseline else (controller, None)
        record = kernels.record(
            ROBOT,
            plant=plant.params,
            sampling=observer.sampling,
            observer=_gains_or_zero(adaptive, ADAPTIVE_OBSERVER),
            linear_observer=_gains_or_zero(linear, LINEAR_OBSERVER),
            disturbance_observer=_gains_or_zero(dob, DISTURBANCE_OBSERVER),
            reference=self.reference.params,
            controller=_gains_or_zero(sliding, SLIDING_MODE),
            lqr=_gains_or_zero(lqr, LQR),
            prediction=controller.prediction,
            issued=controller.issued,
            baseline=baseline,
            disturbance_aware=dob is not None,
            torque_limit=controller.config.torque_limit,
            balance_first=controller.config.balance_first,
            step_ns=self.step_ns,
            n_samples=self.n_samples,
            k=0,
            fell=False,
            held_psi=0.0,
            held_delta=0.0,
            plant_state=plant.state,
            motor_torques=plant.motor_torques,
            plant_commands=plant.commands,
            adaptive_state=adaptive.initial_state() if adaptive else 0.0,
            linear_state=linear.initial_state() if linear else 0.0,
            disturbance_state=dob.initial_state() if dob else 0.0,
        )
        tables = RobotTables(
            plant.slope.changes_array(),
            plant.disturbance.as_array(),
            self.reference.x_profile.moves_array(),
            self.reference.delta_profile.moves_array(),
        )
        return CompiledRobot(record, tables, plant.noise_block(self.n_samples, self.period))


# --------------------------------------------------------------------------------------------
# The loop in compiled code, one ROBOT record per robot.
#: One robot of the compiled loop: the classes' records (the unused observer and law of the
#: other kind stay zero), the loop's settings and its state between samples.
ROBOT = kernels.struct(
    ("plant", PLANT),
    ("sampling", SAMPLING),
    ("observer", ADAPTIVE_OBSERVER),
    ("linear_observer", LINEAR_OBSERVER),
    ("disturbance_observer", DISTURBANCE_OBSERVER),
    ("reference", REFERENCE),
    ("controller", SLIDING_MODE),
    ("lqr", LQR),
    ("prediction", PREDICTION),  # the law's prediction over the expected delay (phase 4)
    ("issued", COMMAND_QUEUE),  # the commands the law issued (what the prediction integrates)
    ("baseline", np.bool_),  # LQR + Luenberger observer instead of a sliding mode + (7)
    ("disturbance_aware", np.bool_),  # (7) with the disturbance model instead of (7)
    ("torque_limit", np.float64),  # phase 5, per wheel [N m]
    ("balance_first", np.bool_),  # phase 5: balance-first allocation, else per wheel
    ("step_ns", np.int64),  # control period [ns]
    ("n_samples", np.int64),
    ("k", np.int64),  # next sample
    ("fell", np.bool_),
    ("held_psi", np.float64),  # u_{k-1} = (C_psi, C_delta) [N m]
    ("held_delta", np.float64),
    ("plant_state", np.float64, (6,)),  # true state, state order (SI)
    ("motor_torques", np.float64, (2,)),  # (C_L, C_R) of the motors [N m] (their lag)
    ("plant_commands", COMMAND_QUEUE),  # the commands issued (the actuator delay's queue)
    ("adaptive_state", np.float64, (kernels.ADAPTIVE_STATE_SIZE,)),  # z of observer (7)
    ("linear_state", np.float64, (6,)),  # x-hat of the linear observer
    ("disturbance_state", np.float64, (kernels.DOB_STATE_SIZE,)),  # z of the disturbance-aware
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
    noise: np.ndarray  # (n_samples, devices.NOISE_COLUMNS): the noise draws, sample by sample


def _gains_or_zero(part: Any, dtype: np.dtype) -> Any:
    return part.gains if part is not None else np.zeros(1, dtype)


@kernels.jit
def _observe(
    robot: Any,
    interval: float,
    steps: int,
    y_prev: tuple[float, float, float],
    y: tuple[float, float, float],
    u: tuple[float, float],
) -> None:
    """Phase 2's integration over one interval (or piece) with u held, by the robot's observer."""
    if robot["baseline"]:
        kernels.linear_observer_integrate(
            robot["linear_observer"], robot["linear_state"], interval, steps, y_prev, y, u
        )
    elif robot["disturbance_aware"]:
        kernels.disturbance_observer_integrate(
            robot["disturbance_observer"], robot["disturbance_state"], interval, steps,
            y_prev, y, u,
        )  # fmt: skip
    else:
        kernels.adaptive_observer_integrate(
            robot["observer"], robot["adaptive_state"], interval, steps, y_prev, y, u
        )


@kernels.jit
def compiled_step(robot: Any, tables: RobotTables, noise: np.ndarray, row: np.ndarray) -> None:
    """Sample ``robot.k`` of one robot (phases 1-6), its ``row`` of the time series filled.

    ``noise``: this sample's noise draws (:func:`~twsbr_core.kernels.measure`).
    """
    k = robot["k"]
    t_ns = k * robot["step_ns"]
    t = t_ns / NS_PER_S
    state = robot["plant_state"]
    # 1. measure
    y = kernels.measure(robot["plant"], state, noise, robot["step_ns"] / NS_PER_S)
    # 2. estimate, over [t_{k-1}, t_k] with u_{k-1} held (or the queued commands as they act)
    u = (robot["held_psi"], robot["held_delta"])
    sampling = robot["sampling"]
    baseline = robot["baseline"]
    if sampling["delay_ns"] > 0 and k > 0:
        kernels.queue_push(sampling["queue"], t_ns - robot["step_ns"], u[0], u[1], 0.0, 0.0)
    x_hat, z = robot["linear_state"], robot["adaptive_state"]
    t_previous = sampling["time"]
    if baseline:  # three calls: the three states are different numba types
        interval, steps, y_prev = kernels.take_measurement(sampling, x_hat, t, y)
    elif robot["disturbance_aware"]:
        interval, steps, y_prev = kernels.take_measurement(
            sampling, robot["disturbance_state"], t, y
        )
    else:
        interval, steps, y_prev = kernels.take_measurement(sampling, z, t, y)
    if steps > 0 and sampling["delay_ns"] == 0:
        _observe(robot, interval, steps, y_prev, y, u)
    elif steps > 0:
        pieces = np.empty((sampling["queue"]["stamp_ns"].shape[0] + 1, 10))
        n = kernels.observer_pieces(
            sampling["queue"], sampling["delay_ns"], t_previous, interval, y_prev, y,
            sampling["max_substep"], pieces,
        )  # fmt: skip
        for i in range(n):
            piece = pieces[i]  # not ``row``: that is this sample's output
            _observe(
                robot, piece[0], int(piece[1]), (piece[2], piece[3], piece[4]),
                (piece[5], piece[6], piece[7]), (piece[8], piece[9]),
            )  # fmt: skip
    if baseline:
        estimate = (x_hat[0], x_hat[1], x_hat[2], x_hat[3], x_hat[4], x_hat[5])
        alpha_hat, gain = 0.0, math.nan
    elif robot["disturbance_aware"]:
        estimate, alpha_hat, gain = kernels.disturbance_observer_estimate(
            robot["disturbance_state"]
        )
    else:
        estimate, alpha_hat, gain = kernels.adaptive_observer_estimate(z)
    # 3. reference (for the time the command acts: t + the expected delay)
    reference = kernels.reference_sample(
        robot["reference"], tables.x_moves, tables.delta_moves, t, alpha_hat
    )
    # 4. control, on the estimate predicted over the expected delay
    predicting = robot["prediction"]["delay_ns"] > 0
    command_state = estimate
    if predicting:
        command_state = kernels.predict_state(
            robot["prediction"], robot["issued"], estimate, alpha_hat, t,
            tables.slope_changes[:0], tables.disturbance[:0],
        )  # fmt: skip
    if baseline:
        c_psi, c_delta = kernels.lqr_command(robot["lqr"], command_state, reference)
        sliding = (math.nan, math.nan, math.nan)
    else:
        c_psi, c_delta, s0, s1, s2 = kernels.sliding_mode_command(
            robot["controller"], command_state, alpha_hat, reference
        )
        sliding = (s0, s1, s2)
    # 5. limit
    c_psi, c_delta, c_left, c_right, _ = kernels.allocate_torques(
        c_psi, c_delta, robot["torque_limit"], robot["balance_first"]
    )
    if predicting:
        kernels.queue_push(robot["issued"], t_ns, c_psi, c_delta, c_left, c_right)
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
        kernels.actuated_advance(
            robot["plant"], robot["plant_commands"], state, robot["motor_torques"], t_ns, t,
            duration, c_left, c_right, slope_changes, disturbance,
        )  # fmt: skip


@kernels.jit
def run_compiled(
    k_stop: int, robot: Any, tables: RobotTables, noise: np.ndarray, rows: np.ndarray
) -> None:
    """Samples ``robot.k`` up to ``k_stop`` (exclusive), the robot's last one or its fall.

    ``noise`` (n_samples, devices.NOISE_COLUMNS) and ``rows`` (n_samples, len(COLUMNS)) by
    sample index.
    """
    robot = kernels.fields(robot)
    stop = min(k_stop, robot["n_samples"])
    while robot["k"] < stop and not robot["fell"]:
        k = robot["k"]
        compiled_step(robot, tables, noise[k], rows[k])
