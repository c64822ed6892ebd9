"""The robustness envelope (issue 11 items 3, 4): cells, the success rule, the default law's
dominance on the quick grid, the CLI's outputs and the README block."""

from __future__ import annotations

import json

import pytest

from twsbr_offline import envelope
from twsbr_offline.simulation import simulate
from twsbr_testing.paths import README


@pytest.fixture(scope="module")
def quick() -> dict[str, list[envelope.Outcome]]:
    """Every law on the quick grid (120 cells each; a few seconds per law)."""
    cells = envelope.grid_cells("quick")
    return {law: envelope.run_envelope(law, cells) for law in envelope.LAWS}


def test_the_grids_are_the_issues():
    full, quick = envelope.grid_cells("full"), envelope.grid_cells("quick")
    assert len(full) == 9 * 4 * 4 * 3 * 3 * 2 == 2592 and len(quick) == 120
    assert set(quick) <= set(full)
    assert len({c.seed() for c in full}) == len(full)


def test_each_coordinate_reaches_the_scenario():
    cell = envelope.Cell(-0.3, 20.0, 0.0075, 1.2, 0.2, 1)
    scenario = envelope.cell_scenario(cell, "lqr")
    assert scenario.initial_state == (0.0, -0.3, 0.0, 0.0, 0.0, 0.0)
    assert scenario.controller.law == "lqr" and scenario.controller.expected_delay == 0.0
    assert scenario.controller.torque_limit == scenario.actuator.torque_limit == 20.0
    assert scenario.actuator.delay == 0.0075
    assert dict(scenario.mismatch) == {"M_p": 1.2, "J_p": 1.2}
    assert scenario.slope.changes[0].value == 0.2 and scenario.slope.initial == 0.0
    assert scenario.sensors.pitch_noise_std == envelope.PITCH_NOISE_STD
    assert scenario.observer.start_at_measurement
    assert scenario.noise_seed == envelope.cell_scenario(cell, "robust").noise_seed


def test_the_success_rule_is_no_fall_and_the_x_bound_after_settling():
    cell = envelope.Cell(0.1, 100.0, 0.0, 1.0, 0.0, 0)
    result = simulate(envelope.cell_scenario(cell, "robust").with_overrides(duration=4.0))
    outcome = envelope.judge(cell, result)
    late = result.column("t") > envelope.SETTLE_TIME
    expected = abs(result.column("x")[late] - result.column("x_r")[late]).max()
    assert outcome.x_max_abs_error_m == expected and outcome.success == (expected < 0.1)
    fallen = envelope.judge(cell, simulate(envelope.cell_scenario(cell, "paper")))
    assert fallen.fell and not fallen.success and fallen.x_max_abs_error_m is None


def test_the_default_law_succeeds_wherever_lqr_does_on_the_quick_grid(quick):
    """Issue 11 item 4's floor, cell by cell, and its aim (every cell) on the quick grid."""
    robust, lqr = quick["robust"], quick["lqr"]
    assert envelope.dominance_failures(robust, [lqr]) == []
    assert sum(o.success for o in robust) == len(robust)
    assert sum(o.success for o in lqr) < len(lqr)  # the grid is hard for the baseline
    assert sum(o.fell for o in quick["coupled"]) > 0  # and the old default falls in it


def test_the_readme_block_shows_the_quick_grid_as_computed_today(quick):
    text = README.read_text(encoding="utf-8")
    block = text[text.index(envelope.BEGIN) : text.index(envelope.END)]
    assert "\n".join(envelope.grid_section("quick", quick)) in block
    # The full grid's rows need every cell (about a minute per law): structure only.
    full = block[block.index("Full grid: ") : block.index("Quick grid: ")]
    assert envelope.grid_description("full") in full
    for law in envelope.LAWS:
        assert f"| {envelope.LAW_TITLES[law]} | " in full
    assert envelope.render({}).splitlines()[-3] in block  # the notes


def test_the_cli_writes_summary_and_heatmap(tmp_path, capsys):
    out = tmp_path / "env"
    assert envelope.main(["--law", "paper", "--grid", "quick", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["law"] == "paper" and summary["grid"] == "quick"
    assert summary["cell_count"] == len(summary["cells"]) == 120
    assert summary["success_count"] == sum(c["success"] for c in summary["cells"]) == 0
    first = summary["cells"][0]
    assert set(first) == {
        "psi0_rad", "torque_limit_Nm", "delay_s", "mass_factor", "slope_rad", "noise",
        "success", "fell", "x_max_abs_error_m",
    }  # fmt: skip
    assert first["fell"] and first["x_max_abs_error_m"] is None
    assert (out / "heatmap.png").stat().st_size > 0
    assert "0/120 cells succeed" in capsys.readouterr().err


def test_the_cli_needs_an_output(capsys):
    with pytest.raises(SystemExit) as exc:
        envelope.main(["--law", "lqr"])
    assert exc.value.code == 2 and "--out" in capsys.readouterr().err


def test_the_readme_limit_table_shows_the_physical_limit_computed_today():
    text = README.read_text(encoding="utf-8")
    block = text[text.index(envelope.BEGIN) : text.index(envelope.END)]
    full = envelope.GRIDS["full"]
    for torque_limit in full["torque_limit"]:
        for delay in full["delay"]:
            assert envelope.limit_prefix(torque_limit, delay) + " " in block


def test_largest_lean_needs_every_smaller_lean_to_succeed():
    def outcome(psi0: float, ok: bool) -> envelope.Outcome:
        return envelope.Outcome(
            envelope.Cell(psi0, 10.0, 0.0, 1.0, 0.0, 0), not ok, 0.01 if ok else None
        )

    cells = [outcome(0.0, True), outcome(0.1, True), outcome(-0.2, False), outcome(0.3, True)]
    assert envelope.largest_lean(cells, 10.0, 0.0) == 0.1
    heavy = envelope.Outcome(envelope.Cell(0.1, 10.0, 0.0, 1.2, 0.0, 0), True, None)
    assert envelope.largest_lean([*cells, heavy], 10.0, 0.0) == 0.1  # the nominal body only
    assert envelope.largest_lean(cells[:2], 10.0, 0.0) == 0.1
    assert envelope.largest_lean([outcome(0.0, False)], 10.0, 0.0) is None


def test_told_an_expected_delay_the_default_still_dominates_up_to_twice_that(quick):
    """Issue 11 item 4: configured with d_e = 7.5 ms (1.5 periods), the quick grid's true
    delays 0 and 15 ms (= 2 d_e): no cell where LQR succeeds and the default fails."""
    told = envelope.run_envelope("robust", envelope.grid_cells("quick"), expected_delay=0.0075)
    assert envelope.dominance_failures(told, [quick["lqr"]]) == []
    assert sum(o.success for o in told) == len(told)


def test_the_cli_checks_the_expected_delay(capsys):
    with pytest.raises(SystemExit) as exc:
        envelope.main(["--expected-delay", "-1", "--out", "unused"])
    assert exc.value.code == 2 and "control.expected_delay" in capsys.readouterr().err
