"""The closed loop: plant at its fine step, observer and controller sampled with ZOH.

One control sample k at t_k = k / rate does, in this order (the ROS graph does the same)::

    y_k     = plant.measure()                        # noisy positions
    est_k   = observer.update(t_k, y_k, u_{k-1})     # (7) over [t_{k-1}, t_k]
    ref_k   = reference.sample(t_k, est_k.alpha)     # x_r, psi_ref(alpha-hat), delta_r
    u_k     = controller.compute(est_k, ref_k)       # torques, wheel-limited
    plant.advance(1 / rate, u_k)                     # RK4 at the plant step, u held
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .baseline import LinearObserver, LqrController
from .control import LINEAR_OBSERVER_LAWS, Command, SlidingModeController
from .laws import PROVIDERS, provided_law
from .models import make_model
from .observer import AdaptiveObserver, Estimate
from .plant import Disturbance, MeasurementNoise, PlantSimulator
from .reference import ReferenceGenerator, ReferenceSample
from .scenario import Scenario

#: |psi| above this [rad] counts as a fall (the simulation stops there).
FALL_PITCH = 1.0

#: Columns of the time series, in order. Units: SI (m, rad, m/s, rad/s, N m).
COLUMNS = (
    "t",
    "x", "psi", "delta", "x_dot", "psi_dot", "delta_dot",
    "alpha",
    "y_x", "y_psi", "y_delta",
    "x_hat", "psi_hat", "delta_hat", "x_dot_hat", "psi_dot_hat", "delta_dot_hat",
    "alpha_hat", "P",
    "x_r", "x_r_dot", "x_r_ddot", "psi_ref", "delta_r", "delta_r_dot", "delta_r_ddot",
    "c_psi", "c_delta", "c_left", "c_right",
    "s_0", "s_1", "s_2",
)  # fmt: skip


def build_plant(scenario: Scenario) -> PlantSimulator:
    """The true robot of ``scenario`` (true parameters, slope, disturbance, noise)."""
    return PlantSimulator(
        make_model(scenario.plant_model, scenario.true_robot),
        scenario.initial_state,
        slope=scenario.slope,
        disturbance=Disturbance(scenario.disturbance),
        noise=MeasurementNoise(scenario.noise_power, scenario.noise_seed),
        step=scenario.plant_step,
    )


def build_observer(scenario: Scenario) -> AdaptiveObserver | LinearObserver:
    """Observer (7), or the baseline's linear observer when the law is ``lqr`` or ``mpc``."""
    model = make_model(scenario.control_model, scenario.robot)
    if scenario.controller.law in LINEAR_OBSERVER_LAWS:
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
    """The scenario's law: sliding mode (coupled or paper), the LQR baseline, or a law another
    package provides (``mpc``: :mod:`twsbr_core.laws`)."""
    if scenario.controller.law in PROVIDERS:
        return provided_law(scenario.controller.law)(scenario)
    model = make_model(scenario.control_model, scenario.robot)
    if scenario.controller.law == "lqr":
        return LqrController(model, scenario.controller)
    return SlidingModeController(model, scenario.controller)


def sample_row(
    t: float,
    state: Sequence[float],
    alpha: float,
    measurement: Sequence[float],
    estimate: Estimate,
    reference: ReferenceSample,
    command: Command,
) -> tuple[float, ...]:
    """One row of the time series, in :data:`COLUMNS` order (missing sliding values: NaN)."""
    sliding = (*command.sliding, math.nan, math.nan, math.nan)[:3]
    return (
        t, *state, alpha, *measurement, *estimate.state, estimate.alpha,
        estimate.adaptation_gain, *reference.x, reference.psi[0], *reference.delta,
        command.c_psi, command.c_delta, command.c_left, command.c_right, *sliding,
    )  # fmt: skip
