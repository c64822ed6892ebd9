"""The constrained MPC baseline (twsbr_mpc): limits, LQR equivalence, balance, warm start."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twsbr_core.baseline import LinearObserver
from twsbr_core.control import ControllerConfig
from twsbr_core.laws import provided_law
from twsbr_core.loop import (
    COLUMNS,
    ClosedLoop,
    build_controller,
    build_observer,
    build_plant,
    build_reference,
)
from twsbr_core.models import make_model
from twsbr_core.params import ConfigError
from twsbr_core.reference import ReferenceSample
from twsbr_core.scenario import Scenario
from twsbr_mpc.controller import BRYSON, M_WHEELS, MpcController, condensed_problem
from twsbr_mpc.qp import REPRODUCIBLE
from twsbr_testing.scenarios import at_rest

PERIOD = 0.005  # 200 Hz, the scenarios' rate
AT_REST = ReferenceSample(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@functools.lru_cache(maxsize=8)
def _mpc(limit: float, horizon: int = 50, eps_abs: float = 1e-6) -> MpcController:
    config = ControllerConfig(law="mpc", torque_limit=limit, mpc_horizon=horizon)
    return MpcController(make_model("physical"), config, PERIOD, eps_abs=eps_abs)


def class_loop(scenario: Scenario, controller: MpcController | None = None) -> tuple:
    """(rows, fell) of ``scenario`` on the classes (twsbr_core.loop.ClosedLoop), with
    ``controller`` instead of the scenario's law if given."""
    loop = ClosedLoop(
        build_plant(scenario), build_observer(scenario), build_reference(scenario),
        controller if controller is not None else build_controller(scenario),
        scenario.control_rate, scenario.duration,
    )  # fmt: skip
    return loop.run(), loop.fell


@functools.lru_cache(maxsize=1)
def _discrete_lqr_gain() -> np.ndarray:
    """K_d of the MPC's (A_d, B_w) and Bryson weights by iterating the Riccati difference
    equation to its fixed point (independent of scipy's DARE, which the MPC's terminal cost
    uses)."""
    problem = _mpc(100.0, eps_abs=1e-10).problem
    a, b = problem.ad, problem.bw
    q = np.diag([1.0 / v**2 for v in BRYSON.state])
    r = M_WHEELS.T @ np.diag([1.0 / v**2 for v in BRYSON.torque]) @ M_WHEELS
    p = q.copy()
    for _ in range(200_000):
        gain = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        nxt = q + a.T @ p @ (a - b @ gain)
        nxt = 0.5 * (nxt + nxt.T)
        if np.max(np.abs(nxt - p)) <= 1e-13 * np.max(np.abs(nxt)):
            return np.linalg.solve(r + b.T @ nxt @ b, b.T @ nxt @ a)
        p = nxt
    raise AssertionError("the Riccati iteration did not converge")


finite = functools.partial(st.floats, allow_nan=False, allow_infinity=False)
states = st.tuples(
    finite(-2.0, 2.0), finite(-1.0, 1.0), finite(-3.0, 3.0),
    finite(-5.0, 5.0), finite(-10.0, 10.0), finite(-10.0, 10.0),
)  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(
    limit=st.sampled_from([0.5, 5.0, 10.0, 20.0, 100.0]),
    sequence=st.lists(states, min_size=1, max_size=5),
    budget=st.sampled_from([None, 0.0]),
)
def test_never_exceeds_its_limits(limit: float, sequence: list, budget: float | None) -> None:
    """Any estimate, any limit, warm-started from whatever came before, and the LQR fallback
    (a zero budget makes every solve an overrun): each wheel within +-U."""
    mpc = _mpc(limit)
    mpc.time_budget = budget
    try:
        for state in sequence:
            command = mpc.compute(state, 0.0, AT_REST)
            assert abs(command.c_left) <= limit and abs(command.c_right) <= limit
            c_psi, c_delta, sliding = mpc.request(state, 0.0, AT_REST)
            assert sliding == ()
            assert max(abs(c_psi - c_delta), abs(c_psi + c_delta)) <= limit * (1 + 1e-12)
    finally:
        mpc.time_budget = None


@settings(max_examples=40, deadline=None)
@given(state=st.tuples(*(finite(-0.003, 0.003) for _ in range(6))))
def test_equals_discrete_lqr_when_no_limit_is_active(state: tuple) -> None:
    """Small errors at 100 N m: the first input is the discrete LQR of the same weights
    (solved to 1e-10, so it agrees to 1e-7 N m: |dw| <= |residual| / lambda_min(H))."""
    mpc = _mpc(100.0, eps_abs=1e-10)
    problem = mpc.problem
    gain = _discrete_lqr_gain()
    wheels = -(gain @ np.array(state))
    assert np.max(np.abs(wheels)) < 100.0  # no limit active
    assert mpc.wheel_torques(np.array(state)) == pytest.approx(tuple(wheels), abs=1e-7)
    assert np.linalg.eigvalsh(problem.hessian).min() > 1e-3  # the bound above holds


def test_the_limit_shapes_the_answer_where_lqr_would_exceed_it() -> None:
    """At 0.3 rad the discrete LQR asks for about 170 N m per wheel: the MPC answers U."""
    mpc = _mpc(20.0)
    error = np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.0])
    assert np.min(-(mpc.problem.lqr_gain @ error)) > 100.0
    assert mpc.wheel_torques(error) == pytest.approx((20.0, 20.0), abs=1e-5)


def test_balances_from_0_3_rad_at_20_newton_metres() -> None:
    """The closed loop with the plant, offline: no fall, upright and back at x = 0 within 5 s,
    and the limit was active on the way (LQR's unconstrained request is 170 N m)."""
    rows, fell = class_loop(at_rest("mpc", 0.3, 20.0))
    col = {name: rows[:, i] for i, name in enumerate(COLUMNS)}
    assert not fell
    assert np.max(np.abs(col["c_left"])) == pytest.approx(20.0, abs=1e-5)
    assert np.max(np.abs(np.r_[col["c_left"], col["c_right"]])) <= 20.0
    tail = col["t"] > 4.0
    assert np.max(np.abs(col["psi"][tail])) < 0.01
    assert np.max(np.abs(col["x"][tail])) < 0.05


def test_warm_start_reduces_iterations() -> None:
    """The same closed loop twice, warm-started and cold: fewer ProxQP iterations in total."""
    scenario = at_rest("mpc", 0.3, 20.0, duration=1.0)
    totals = {}
    for warm in (True, False):
        mpc = MpcController(make_model("physical"), scenario.controller, PERIOD, warm_start=warm)
        class_loop(scenario, controller=mpc)
        stats = mpc.take_statistics()
        assert stats.solves == 201 and stats.failures == 0
        totals[warm] = int(stats.iterations.sum())
    assert totals[True] < 0.7 * totals[False], totals


def test_a_failed_solve_gives_the_lqr_command_clipped_and_counts() -> None:
    mpc = MpcController(make_model("physical"), ControllerConfig(law="mpc", torque_limit=20.0),
                        PERIOD)
    mpc._qp.settings.max_iter = 1  # no solve from rest converges in one iteration
    error = np.array([0.1, 0.3, 0.0, 0.2, 0.0, 0.0])
    left, right = mpc.wheel_torques(error)
    lqr = np.clip(-(mpc.problem.lqr_gain @ error), -20.0, 20.0)
    assert (left, right) == (lqr[0], lqr[1])
    assert mpc.take_statistics().failures == 1


def test_an_overrun_gives_the_lqr_command_and_counts() -> None:
    mpc = _mpc(20.0)
    mpc.reset()
    error = np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.0])
    before = mpc.take_statistics().overruns
    mpc.time_budget = 0.0
    try:
        assert mpc.wheel_torques(error) == tuple(-(mpc.problem.lqr_gain @ error))
    finally:
        mpc.time_budget = None
    summary = mpc.take_statistics().summary()
    assert summary["mpc.fallback.overrun"] == before + 1
    assert {"mpc.solve_us.p50", "mpc.solve_us.p99", "mpc.solves"} <= set(summary)


def test_the_core_builds_it_for_law_mpc_without_depending_on_it() -> None:
    scenario = at_rest("mpc", 0.1, 20.0).with_overrides(control_rate=400.0)
    controller = build_controller(scenario)
    assert isinstance(controller, MpcController)
    assert controller.period == pytest.approx(1 / 400.0)
    assert controller.horizon == scenario.controller.mpc_horizon == 50
    assert isinstance(build_observer(scenario), LinearObserver)
    with pytest.raises(ConfigError, match="control law 'pid' is provided by a package"):
        provided_law("pid")


def test_horizon_is_a_tunable() -> None:
    scenario = at_rest("mpc", 0.1, 20.0)
    short = dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, mpc_horizon=10)
    )
    assert build_controller(short).problem.hessian.shape == (20, 20)
    with pytest.raises(ValueError, match="mpc_horizon"):
        ControllerConfig(law="mpc", mpc_horizon=0)
    problem = condensed_problem(make_model("physical"), PERIOD, 10)
    assert problem.linear.shape == (20, 6)


def test_the_same_run_twice_gives_the_same_torques_bit_for_bit() -> None:
    """No state leaks between solves or controllers, and ProxQP is its baseline build (whose
    result does not depend on memory addresses: twsbr_mpc.qp), so the graph can equal the
    offline run bit for bit."""
    assert REPRODUCIBLE
    scenario = at_rest("mpc", 0.3, 20.0, duration=1.5)
    first, _ = class_loop(scenario)
    second, _ = class_loop(scenario)
    assert np.array_equal(first, second, equal_nan=True)
