"""How close each law comes to the physical limit (twsbr_offline.lean_scan)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from twsbr_offline.lean_scan import (
    DELAYS_S,
    RESULTS,
    STEP_RAD,
    TORQUE_LIMITS_NM,
    at_rest,
    law_limit,
    main,
    render,
)
from twsbr_offline.physical_limit import physical_limits
from twsbr_offline.simulation import simulate

SCANS = json.loads(RESULTS.read_text(encoding="utf-8"))


@pytest.mark.parametrize("law", ["coupled", "lqr"])
def test_the_committed_scans_of_the_compiled_laws_are_current(law: str) -> None:
    """Scanned again (compiled batch, a few seconds): the same grid lean at 10 and 20 N m."""
    for limit in (10.0, 20.0):
        assert law_limit(law, limit) == SCANS["laws"][law][f"{limit:g}"]


def test_the_committed_mpc_scan_is_its_edge_at_10_newton_metres() -> None:
    """The MPC balances from its scanned lean and falls from the next grid lean (the smaller
    leans are not run again here: each MPC run is a Python loop of a QP per sample)."""
    edge = SCANS["laws"]["mpc"]["10"]
    assert 0.0 < edge < 1.0
    assert not simulate(at_rest("mpc", edge, 10.0)).fell
    assert simulate(at_rest("mpc", round(edge + STEP_RAD, 10), 10.0)).fell


def test_no_law_beats_the_physical_limit_and_the_mpc_holds_where_lqr_does() -> None:
    limits = {r.torque_limit: r for r in physical_limits(TORQUE_LIMITS_NM, (0.0,))}
    for law, by_limit in SCANS["laws"].items():
        for limit in TORQUE_LIMITS_NM:
            assert by_limit[f"{limit:g}"] <= limits[limit].nonlinear + STEP_RAD, (law, limit)
    for limit in TORQUE_LIMITS_NM:
        assert SCANS["laws"]["mpc"][f"{limit:g}"] >= SCANS["laws"]["lqr"][f"{limit:g}"]


def test_render_puts_the_laws_on_the_undelayed_rows_only() -> None:
    block = render(SCANS).splitlines()
    rows = [line for line in block if line.startswith("| ") and line[2].isdigit()]
    assert len(rows) == len(TORQUE_LIMITS_NM) * len(DELAYS_S)
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        laws = cells[4:]
        assert len(laws) == len(SCANS["laws"])
        assert all(laws) if cells[1] == "0" else not any(laws)


def test_a_readme_without_the_block_is_one_line_error(tmp_path: Path, capsys) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("no block here\n", encoding="utf-8")
    assert main(["--render-only", "--readme", str(readme)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "lean-scan:begin" in err
    assert readme.read_text(encoding="utf-8") == "no block here\n"
