"""The physical limit (twsbr_offline.physical_limit): linear bound, nonlinear bang-bang limit."""

from __future__ import annotations

import pytest

from twsbr_core.models import make_model
from twsbr_offline.physical_limit import (
    HORIZON_S,
    STEP_S,
    balance_limit,
    linear_limit,
    physical_limits,
    recovers,
)
from twsbr_offline.simulation import simulate
from twsbr_testing.scenarios import at_rest

PLANT = make_model("physical")


def test_linear_bound_of_issue_11() -> None:
    """Unstable mode 6.64 1/s; 0.73 rad at 10 N m per wheel, 0.66 rad with 15 ms delay."""
    bound, mode = linear_limit(PLANT, 10.0, 0.0)
    assert round(mode, 2) == 6.64
    assert round(bound, 2) == 0.73
    assert round(linear_limit(PLANT, 10.0, 0.015)[0], 2) == 0.66
    assert linear_limit(PLANT, 20.0, 0.0)[0] == pytest.approx(2 * bound)  # linear in U


def test_bisection_converges_to_the_edge_of_recovery() -> None:
    mc = PLANT.constants
    edge = balance_limit(PLANT, 10.0, 0.0)
    assert recovers(mc, edge, 10.0, 0.0, STEP_S, HORIZON_S)
    assert not recovers(mc, edge + 1e-4, 10.0, 0.0, STEP_S, HORIZON_S)
    coarse = balance_limit(PLANT, 10.0, 0.0, tolerance=1e-2)
    assert coarse <= edge < coarse + 1e-2


@pytest.mark.parametrize("delay", [0.0, 0.015])
def test_nonlinear_limit_below_the_linear_one_and_above_what_lqr_recovers(delay: float) -> None:
    """10 N m: the nonlinear limit (0.68 rad, 0.62 with 15 ms) is below the linear bound; the
    LQR baseline balances from 0.2 rad but falls from 0.4 rad, well inside the limit."""
    (row,) = physical_limits((10.0,), (delay,))
    assert 0.5 < row.nonlinear < row.linear
    assert not simulate(at_rest("lqr", 0.2, 10.0)).fell
    assert simulate(at_rest("lqr", 0.4, 10.0)).fell
    assert row.nonlinear > 0.4


def test_table_order_delay_and_mass_lower_it_and_the_fall_threshold_caps_it() -> None:
    rows = physical_limits((10.0, 100.0), (0.0, 0.015), (1.0, 1.2))
    assert [(r.mass_factor, r.torque_limit, r.delay) for r in rows[:4]] == [
        (1.0, 10.0, 0.0), (1.0, 10.0, 0.015), (1.0, 100.0, 0.0), (1.0, 100.0, 0.015)
    ]  # fmt: skip
    light, heavy = rows[0], rows[4]
    assert rows[1].nonlinear < light.nonlinear and heavy.nonlinear < light.nonlinear
    assert rows[2].nonlinear == 1.0  # 100 N m: any lean up to the fall threshold
    assert set(light.as_dict()) == {
        "mass_factor", "torque_limit", "delay", "unstable_mode", "linear", "nonlinear"
    }  # fmt: skip
