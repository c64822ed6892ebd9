"""The compiled per-sample kernels: named records, the wheel limit, the sampled observers'
bookkeeping, the fall rule, and the plain-Python fallback (NUMBA_DISABLE_JIT=1)."""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twsbr_core import kernels
from twsbr_core.models import (
    MODEL_CONSTANTS,
    PaperModel,
    PhysicalModel,
    merge_torques,
    split_torques,
)
from twsbr_core.observer import SAMPLING
from twsbr_offline.simulation import simulate
from twsbr_testing.scenarios import scenario_with_everything

torques = st.floats(-500.0, 500.0)


def test_plain_python_fallback_runs_the_same_logic(tmp_path: Path) -> None:
    """NUMBA_DISABLE_JIT=1 runs kernels.py as Python: the same numbers (no fastmath)."""
    scenario = scenario_with_everything("coupled", duration=0.3)
    compiled = simulate(scenario).data
    (tmp_path / "scenario.pkl").write_bytes(pickle.dumps(scenario))
    code = (
        "import pickle, sys, numpy as np\n"
        "from twsbr_offline.simulation import simulate\n"
        "scenario = pickle.loads(open(sys.argv[1] + '/scenario.pkl', 'rb').read())\n"
        "np.save(sys.argv[1] + '/python.npy', simulate(scenario).data)\n"
    )
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    subprocess.run([sys.executable, "-c", code, str(tmp_path)], env=env, check=True, timeout=300)
    python = np.load(tmp_path / "python.npy")
    assert python.shape == compiled.shape
    np.testing.assert_allclose(python, compiled, rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Records: every field by name, constants read-only.
def test_a_record_needs_every_field_and_no_other() -> None:
    with pytest.raises(ValueError, match=r"missing \['y_delta'\], unknown \['y_z'\]"):
        kernels.record(
            SAMPLING,
            max_substep=1e-3,
            start_at_measurement=False,
            started=False,
            time=0.0,
            y_x=0.0,
            y_psi=0.0,
            y_z=0.0,
        )


def test_model_constants_are_named_read_only_and_what_eq_1_uses() -> None:
    model = PhysicalModel()
    constants = model.constants
    assert constants.dtype.names == MODEL_CONSTANTS.names and constants.shape == (1,)
    mc = constants[0]
    assert mc["g32"] == model.g32 and bool(mc["closed_form"])
    with pytest.raises(ValueError, match="read-only"):
        constants["g32"] = 0.0
    # B-bar from the named constants is the model's B-bar.
    psi, alpha = 0.3, 0.1
    c = math.cos(psi + alpha)
    b_bar = mc["kc2"] * c * c - mc["m_w"] * mc["i_b"]
    assert b_bar == pytest.approx(model.B_bar(psi, alpha), rel=1e-15)


def test_a_table_is_a_structured_array_of_named_rows() -> None:
    from twsbr_core.plant import SLOPE_CHANGE

    rows = kernels.table(SLOPE_CHANGE, [(1.0, 0.1, 0.0), (2.0, -0.2, 0.5)])
    assert rows.shape == (2,) and rows[1]["duration"] == 0.5
    assert rows["value"].tolist() == [0.1, -0.2]
    assert kernels.table(SLOPE_CHANGE, []).shape == (0,)
    assert kernels.slope_at(0.0, rows, 2.25) == pytest.approx(0.1 - 0.3 * 0.5)


def test_records_stack_into_one_array_per_kind():
    first, second = PhysicalModel().constants, PaperModel().constants
    both = kernels.stack([first, second])
    assert both.shape == (2,) and both["sigma"].tolist() == [-1.0, 1.0]
    assert kernels.fields(both)["g21_scale"] == first[0]["g21_scale"]  # the first record
    assert kernels.model_terms(both[1:], 0.2, 0.1, 0.05) == PaperModel().terms(0.2, 0.1, 0.05)


# --------------------------------------------------------------------------------------------
# The wheel limit (phase 5 of the loop).
@settings(max_examples=200, deadline=None)
@given(c_psi=torques, c_delta=torques, limit=st.floats(0.1, 200.0))
def test_wheel_limit_bounds_each_wheel_and_merges_back_exactly(c_psi, c_delta, limit) -> None:
    applied_psi, applied_delta, left, right, saturated = kernels.limit_torques(
        c_psi, c_delta, limit
    )
    assert abs(left) <= limit and abs(right) <= limit
    # The plant merges (C_L, C_R) back: it gets exactly the applied (C_psi, C_delta).
    assert merge_torques(left, right) == (applied_psi, applied_delta)
    wanted = split_torques(c_psi, c_delta)
    assert saturated == ((left, right) != wanted)
    if not saturated:
        assert applied_psi == pytest.approx(c_psi, abs=1e-12)
        assert applied_delta == pytest.approx(c_delta, abs=1e-12)
    else:  # each clipped wheel sits at the limit, on the side it asked for
        for got, asked in ((left, wanted[0]), (right, wanted[1])):
            assert got == asked or got == math.copysign(limit, asked)


# --------------------------------------------------------------------------------------------
# The sampled observers' bookkeeping (phase 2 of the loop).
def _sampling(max_substep: float = 1e-3, start_at_measurement: bool = False) -> np.ndarray:
    return kernels.record(
        SAMPLING,
        max_substep=max_substep,
        start_at_measurement=start_at_measurement,
        started=False,
        time=math.nan,
        y_x=0.0,
        y_psi=0.0,
        y_delta=0.0,
    )


@pytest.mark.parametrize("start_at_measurement", [False, True])
def test_the_first_measurement_only_sets_the_origin(start_at_measurement: bool) -> None:
    sampling = _sampling(start_at_measurement=start_at_measurement)
    estimate = np.arange(1.0, 7.0)
    interval, steps, _ = kernels.take_measurement(sampling, estimate, 0.25, (0.1, 0.2, 0.3))
    assert steps == 0 and interval == 0.0
    assert sampling[0]["started"] and sampling[0]["time"] == 0.25
    expected = [0.1, 0.2, 0.3] if start_at_measurement else [1.0, 2.0, 3.0]
    assert estimate.tolist() == [*expected, 4.0, 5.0, 6.0]  # the rates keep theirs


@settings(max_examples=100, deadline=None)
@given(interval=st.floats(1e-6, 0.5), max_substep=st.floats(1e-4, 1e-2))
def test_later_measurements_integrate_the_interval_in_substeps(interval, max_substep) -> None:
    sampling = _sampling(max_substep)
    estimate = np.zeros(6)
    kernels.take_measurement(sampling, estimate, 1.0, (0.1, 0.2, 0.3))
    got, steps, y_prev = kernels.take_measurement(
        sampling, estimate, 1.0 + interval, (1.0, 2.0, 3.0)
    )
    assert got == (1.0 + interval) - 1.0
    assert y_prev == (0.1, 0.2, 0.3)
    assert steps >= 1 and got / steps <= max_substep * (1 + 1e-8)
    assert steps == 1 or got / (steps - 1) > max_substep * (1 - 1e-8)
    last = sampling[0]
    assert (last["y_x"], last["y_psi"], last["y_delta"]) == (1.0, 2.0, 3.0)
    # A repeated stamp: nothing to integrate, the last measurement is replaced.
    again = kernels.take_measurement(sampling, estimate, 1.0 + interval, (4.0, 5.0, 6.0))
    assert again[1] == 0 and again[2] == (1.0, 2.0, 3.0) and sampling[0]["y_delta"] == 6.0
    assert estimate.tolist() == [0.0] * 6


# --------------------------------------------------------------------------------------------
# The fall rule.
@pytest.mark.parametrize(
    ("pitch", "fell"),
    [
        (0.0, False),
        (kernels.FALL_PITCH, False),
        (-kernels.FALL_PITCH, False),
        (math.nextafter(kernels.FALL_PITCH, 2.0), True),
        (-1.5, True),
        (math.nan, True),
        (math.inf, True),
    ],
)
def test_fall_rule(pitch: float, fell: bool) -> None:
    assert kernels.fallen(pitch) is fell


def test_first_fall_of_a_series() -> None:
    psi = np.array([0.5, 0.9, -1.2, 0.0, math.nan])
    assert kernels.first_fall(psi) == 2
    assert kernels.first_fall(psi[::4]) == 1  # strided columns work too
    assert kernels.first_fall(np.array([0.1, -0.99])) == -1
    assert kernels.first_fall(np.zeros(0)) == -1
