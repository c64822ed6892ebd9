"""The robust coupled law (the default): nested saturations, gain floor, balance-first
allocation, expected delay (issue 11 item 4)."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twsbr_core import kernels
from twsbr_core.baseline import linearize_at_upright
from twsbr_core.control import ControllerConfig, SlidingModeController, lean_per_torque
from twsbr_core.devices import ActuatorConfig
from twsbr_core.loop import ClosedLoop
from twsbr_core.models import PhysicalModel
from twsbr_core.params import ConfigError
from twsbr_core.reference import ReferenceSample
from twsbr_core.scenario import load_scenario, scenario_from_mapping
from twsbr_offline.metrics import result_metrics
from twsbr_offline.simulation import simulate

MODEL = PhysicalModel()
REST = ReferenceSample.at_rest(0.0)


def _law(law: str, **config: float) -> SlidingModeController:
    return SlidingModeController(MODEL, ControllerConfig(law=law, **config))


ROBUST, COUPLED = _law("robust", torque_limit=1e4), _law("coupled", torque_limit=1e4)


def test_robust_is_the_default_law_and_allocates_balance_first():
    config = ControllerConfig()
    assert config.law == "robust" and config.balance_first
    assert not ControllerConfig(law="coupled").balance_first
    assert not ControllerConfig(allocation="per_wheel").balance_first
    assert ControllerConfig(law="lqr", allocation="balance_first").balance_first


@settings(max_examples=200, deadline=None)
@given(
    e_x=st.floats(-0.05, 0.05), e_v=st.floats(-0.1, 0.1), psi=st.floats(-0.05, 0.05),
    w=st.floats(-0.5, 0.5), alpha=st.floats(-0.1, 0.1), delta=st.floats(-0.5, 0.5),
)  # fmt: skip
def test_inside_its_bounds_the_robust_law_is_the_coupled_law(e_x, e_v, psi, w, alpha, delta):
    state = (e_x, psi, delta, e_v, w, 0.3 * delta)
    robust, coupled = ROBUST.request(state, alpha, REST), COUPLED.request(state, alpha, REST)
    assert robust[0] == pytest.approx(coupled[0], rel=1e-12, abs=1e-9)
    assert robust[1] == coupled[1]  # the yaw row is shared
    assert robust[2][:2] == pytest.approx(coupled[2], rel=1e-12, abs=1e-12)


def test_the_lean_bound_follows_the_torque_left():
    """A large x and speed error asks for a lean the torque can hold: 0.4 x 0.0733 rad/N m x
    U at rest on flat ground, capped at 0.3 rad; on a slope the holding torque is taken off."""
    a, b = linearize_at_upright(MODEL)
    assert lean_per_torque(MODEL) == pytest.approx(abs(b[4, 0]) / a[4, 1])
    assert lean_per_torque(MODEL) == pytest.approx(0.0733, abs=5e-5)
    far = (5.0, 0.0, 0.0, 2.0, 0.0, 0.0)
    for limit, bound in ((10.0, 0.4 * lean_per_torque(MODEL) * 10.0), (100.0, 0.3)):
        # The lean asked for (against the error) ends at the bound (the smooth knee's end).
        _, _, sliding = _law("robust", torque_limit=limit).request(far, 0.0, REST)
        assert sliding[2] == pytest.approx(-bound, rel=1e-3)
        _, _, sliding = _law("robust", torque_limit=limit).request(
            tuple(-v for v in far), 0.0, REST
        )
        assert sliding[2] == pytest.approx(bound, rel=1e-3)
    # Unbounded (lean_fraction 0): the coupled law's demand, far beyond what 10 N m holds.
    off = _law("robust", torque_limit=10.0, lean_fraction=0.0, speed_max=0.0)
    assert abs(off.request(far, 0.0, REST)[2][2]) > 1.0


def test_the_gain_floor_keeps_the_torque_restoring_at_large_lean():
    """The coupled input gain c2 g11 + g21 crosses zero near 0.69 rad: the coupled law then
    pushes the robot over; the robust law's torque keeps the sign it has at small lean."""
    small = ROBUST.request((0.0, 0.05, 0.0, 0.0, 0.0, 0.0), 0.0, REST)[0]
    assert COUPLED.request((0.0, 0.6, 0.0, 0.0, 0.0, 0.0), 0.0, REST)[0] * small > 0
    for psi in (0.75, 0.9):
        state = (0.0, psi, 0.0, 0.0, 0.0, 0.0)
        assert ROBUST.request(state, 0.0, REST)[0] * small > 0
        assert COUPLED.request(state, 0.0, REST)[0] * small < 0
    no_floor = _law("robust", torque_limit=1e4, gain_floor=0.0, lean_fraction=0.0)
    assert no_floor.request((0.0, 0.75, 0.0, 0.0, 0.0, 0.0), 0.0, REST)[0] * small < 0


@settings(max_examples=300, deadline=None)
@given(
    c_psi=st.floats(-500, 500), c_delta=st.floats(-500, 500), limit=st.floats(0.5, 200),
)  # fmt: skip
def test_balance_first_keeps_the_pitch_torque_and_stays_within_the_limit(c_psi, c_delta, limit):
    pitch, yaw, left, right, saturated = kernels.allocate_torques(c_psi, c_delta, limit, True)
    assert abs(left) <= limit * (1 + 1e-12) and abs(right) <= limit * (1 + 1e-12)
    assert (left, right) == (pitch - yaw, pitch + yaw)
    if abs(c_psi) <= limit:
        assert pitch == c_psi  # yaw gives way first
    else:
        assert pitch == pytest.approx(limit if c_psi > 0 else -limit) and yaw == 0.0
    assert saturated == (pitch != c_psi or yaw != c_delta)
    assert kernels.allocate_torques(c_psi, c_delta, limit, False) == kernels.limit_torques(
        c_psi, c_delta, limit
    )


def test_per_wheel_clip_drops_the_pitch_torque_balance_first_does_not():
    per_wheel = kernels.allocate_torques(8.0, 6.0, 10.0, False)
    first = kernels.allocate_torques(8.0, 6.0, 10.0, True)
    assert per_wheel[0] < 8.0 and first[0] == 8.0 and first[1] == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("field", "value"),
    [("allocation", "both"), ("expected_delay", -1e-3), ("saturation_margin", 1.0),
     ("gain_floor", 1.0), ("lean_max", 0.0), ("speed_max", float("nan"))],
)  # fmt: skip
def test_bad_robust_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ControllerConfig(**{field: value})


def _paper_1(law: str, delay: float = 0.0, expected: float = 0.0):
    base = load_scenario("paper_scenario_1")
    controller = dataclasses.replace(base.controller, law=law, expected_delay=expected)
    return dataclasses.replace(base, controller=controller, actuator=ActuatorConfig(delay=delay))


def test_paper_scenario_1_with_the_default_law_keeps_the_coupled_results():
    """Issue 11 item 4: max |x - x_r| <= 0.03 m after 5 s and alpha settles within 0.3 s."""
    scenario = load_scenario("paper_scenario_1")
    assert scenario.controller.law == "robust"
    robust = result_metrics(simulate(scenario))
    coupled = result_metrics(simulate(_paper_1("coupled")))
    assert not robust["fell"] and robust["x_max_abs_error_m"] <= 0.03
    assert robust["alpha_settle_s"] <= 0.3
    assert robust["x_max_abs_error_m"] == pytest.approx(coupled["x_max_abs_error_m"], abs=1e-9)
    assert robust["alpha_settle_s"] == coupled["alpha_settle_s"]
    # It never needs the wheels' limit, the coupled law saturates them at the start.
    assert robust["torque_max_abs_Nm"]["c_left"] < 60.0
    assert coupled["torque_max_abs_Nm"]["c_left"] == pytest.approx(100.0)


def test_told_the_loop_delay_the_robust_law_keeps_the_slope_estimate():
    """A 10 ms actuator delay: the coupled law falls from scenario 1's start; the robust law
    holds, and with expected_delay = the delay alpha-hat settles as without delay."""
    assert result_metrics(simulate(_paper_1("coupled", 0.010)))["fell"]
    untold = result_metrics(simulate(_paper_1("robust", 0.010)))
    told = result_metrics(simulate(_paper_1("robust", 0.010, 0.010)))
    assert not untold["fell"] and not told["fell"]
    assert untold["alpha_settle_s"] is None or untold["alpha_settle_s"] > 5.0
    assert told["alpha_settle_s"] <= 0.3 and told["x_max_abs_error_m"] <= 0.031


def test_the_prediction_uses_the_commands_in_flight():
    """With an expected delay the law runs on the estimate predicted over its own queued
    commands: the same estimate after a different recent command gives a different torque."""
    loop = ClosedLoop.from_scenario(_paper_1("robust", 0.010, 0.010))
    controller = loop.controller
    state = (0.0, 0.1, 0.0, 0.0, 0.0, 0.0)
    first = controller.compute(state, 0.0, ReferenceSample.at_rest(0.0))
    controller.compute(state, 0.0, ReferenceSample.at_rest(0.005))
    later = controller.compute(state, 0.0, ReferenceSample.at_rest(0.010))
    assert later.c_psi != first.c_psi
    # Nothing in flight yet: zero torque until the first command acts, so the robot is
    # predicted to lean further and the law pushes harder than on the estimate itself.
    unpredicted = _law("robust").compute(state, 0.0, ReferenceSample.at_rest(0.0))
    assert first.c_psi > unpredicted.c_psi > 0


@pytest.mark.parametrize(
    ("control", "named"),
    [({"allocation": "both"}, "control.allocation"),
     ({"expected_delay": -0.1}, "control.expected_delay"),
     ({"expected_delay": 0.5}, "control.expected_delay"),
     ({"lean_fraction": float("inf")}, "control.lean_fraction"),
     ({"gain_floor": 1.0}, "control.gain_floor")],
)  # fmt: skip
def test_a_bad_robust_key_in_a_scenario_is_named(control, named):
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        scenario_from_mapping({"name": "t", "duration": 1.0, "control": control})
