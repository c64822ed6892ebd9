"""The robustness envelope (issue 11 items 3, 4): cells, the success rule, the default law's
dominance on the quick grid, the CLI's outputs and the README block."""

from __future__ import annotations

import json
import re

import pytest

from twsbr_offline import envelope
from twsbr_offline.simulation import simulate
from twsbr_testing.paths import README


@pytest.fixture(scope="module")
def quick() -> dict[str, list[envelope.Outcome]]:
    """Every law on the whole quick grid (120 cells each): a few seconds per compiled law; the
    MPC (on the classes, one process per core) about a minute of CPU, most cells ending early
    in a fall. The whole grid, not a subset: the README's quick rows are checked for it too."""
    cells = envelope.grid_cells("quick")
    return {law: envelope.run_envelope(law, cells) for law in envelope.LAWS}


#: For the tests on the fixture: whichever runs first builds it, and on a loaded VM the MPC's
#: minute of CPU can take several minutes of wall time (measured: 4 min at load average 11).
QUICK_TIMEOUT = pytest.mark.timeout(900)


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


@QUICK_TIMEOUT
def test_the_default_law_succeeds_wherever_lqr_or_mpc_does_on_the_quick_grid(quick):
    """Issue 11 item 4's floor, cell by cell, and its aim (every cell) on the quick grid."""
    robust, lqr, mpc = quick["robust"], quick["lqr"], quick["mpc"]
    for baseline in (lqr, mpc):
        assert [o.cell for o in baseline] == [o.cell for o in robust]
        for mine, theirs in zip(robust, baseline):
            assert mine.success or not theirs.success, mine.cell
    assert envelope.dominance_failures(robust, [lqr, mpc]) == []
    assert sum(o.success for o in robust) == len(robust)
    for baseline in (lqr, mpc):  # the grid is hard for both baselines
        assert 0 < sum(o.success for o in baseline) < len(baseline)
    assert sum(o.fell for o in quick["coupled"]) > 0  # and the old default falls in it


@QUICK_TIMEOUT
def test_the_mpc_runs_on_the_classes_cell_by_cell_in_order(quick, monkeypatch):
    """In one process and 2 cells per run_scenarios call, the same verdicts as the fixture's
    (one worker process per core, 128 cells per call)."""
    assert "mpc" not in envelope.COMPILED_LAWS  # else this tests the batch engine
    picked = [0, 41, 100, 101, 119]
    monkeypatch.setattr(envelope, "CLASS_CHUNK", 2)
    cells = [envelope.grid_cells("quick")[i] for i in picked]
    assert envelope.run_envelope("mpc", cells, processes=1) == [quick["mpc"][i] for i in picked]


def test_the_table_counts_cells_below_either_baseline():
    def outcome(i: int, ok: bool) -> envelope.Outcome:
        return envelope.Outcome(
            envelope.Cell(0.1 * i, 10.0, 0.0, 1.0, 0.0, 0), not ok, 0.01 if ok else None
        )

    lqr = [outcome(0, True), outcome(1, False), outcome(2, False)]
    mpc = [outcome(0, False), outcome(1, True), outcome(2, False)]
    robust = [outcome(0, False), outcome(1, False), outcome(2, False)]
    lines = envelope.table_lines({"robust": robust, "lqr": lqr, "mpc": mpc})
    assert lines[0].endswith("| fails where LQR or MPC succeeds |")
    assert lines[2].endswith("| 0/3 (0 %) | 3 | 0 | 2 |")
    assert lines[3].endswith("| 1 |") and lines[4].endswith("| 1 |")
    only_lqr = envelope.table_lines({"robust": robust, "lqr": lqr})
    assert only_lqr[0].endswith("| fails where LQR succeeds |")
    assert only_lqr[2].endswith("| 1 |")


@QUICK_TIMEOUT
def test_the_readme_block_shows_the_quick_grid_as_computed_today(quick):
    text = README.read_text(encoding="utf-8")
    block = text[text.index(envelope.BEGIN) : text.index(envelope.END)]
    assert "\n".join(envelope.grid_section("quick", quick)) in block
    # The full grid's rows need every cell (about a minute per law): structure only.
    full = block[block.index("Full grid: ") : block.index("Quick grid: ")]
    assert envelope.grid_description("full") in full
    for law in envelope.LAWS:
        assert f"| {envelope.LAW_TITLES[law]} | " in full
    assert "| fails where LQR or MPC succeeds |" in full
    assert envelope.render({}).splitlines()[-3] in block  # the notes
    assert "![envelope_mpc.png](docs/figures/envelope_mpc.png)" in block
    assert (README.parent / "docs/figures/envelope_mpc.png").stat().st_size > 0


def test_the_readme_says_each_full_grid_s_measured_wall_time():
    text = README.read_text(encoding="utf-8")
    block = text[text.index(envelope.BEGIN) : text.index(envelope.END)]
    header = "\n".join(envelope.timing_lines({}))
    assert header in block
    rows = block[block.index(header) + len(header) :].split("\n\n")[0].splitlines()[1:]
    assert [row.split(" | ")[0] for row in rows] == [
        f"| {envelope.LAW_TITLES[law]}" for law in envelope.LAWS
    ]
    for law, row in zip(envelope.LAWS, rows):
        engine, wall, load = row.split(" | ")[1:4]
        assert engine == "batch (compiled)" if law != "mpc" else engine.startswith("classes, ")
        assert re.fullmatch(r"\d+ s \(\d+\.\d min\)", wall)
        assert float(load.rstrip(" |")) >= 0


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


@QUICK_TIMEOUT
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


@pytest.fixture(scope="module")
def paper_quick(tmp_path_factory) -> dict:
    """``--out`` of the paper law on the quick grid (seconds), as summary.json holds it."""
    out = tmp_path_factory.mktemp("paper") / "env"
    argv = ["--law", "paper", "--grid", "quick", "--out", str(out), "--no-figures"]
    assert envelope.main(argv) == 0
    return json.loads((out / "summary.json").read_text())


def test_a_stored_summary_reads_back_as_its_outcomes(paper_quick, tmp_path):
    path = tmp_path / "paper_quick.json"
    path.write_text(json.dumps(paper_quick))
    outcomes, facts = envelope.load_summary(path, "paper", "quick")
    assert outcomes == envelope.run_envelope("paper", envelope.grid_cells("quick"))
    assert facts["wall_time_s"] == paper_quick["wall_time_s"] > 0
    assert facts["processes"] is None and facts["load_average"] >= 0
    stored = envelope.load_results(tmp_path)
    assert list(stored) == [("paper", "quick")] and stored["paper", "quick"][0] == outcomes


def _swap_first_two(data: dict) -> None:
    data["cells"][0], data["cells"][1] = data["cells"][1], data["cells"][0]


@pytest.mark.parametrize(
    ("tamper", "message"),
    [
        (lambda d: d.update(grid="full"), "grid is 'full', expected 'quick'"),
        (lambda d: d.update(law="lqr"), "law is 'lqr', expected 'paper'"),
        (lambda d: d["cells"].pop(), "119 cells, the quick grid has 120"),
        (_swap_first_two, "cell 0 is {"),
        (lambda d: d["cells"][3].update(psi0_rad=0.25), "cell 3 is {"),
        (lambda d: d["cells"][5].update(success=True), "cell 5: success True contradicts"),
        (lambda d: d["cells"][7].update(fell=False), "cell 7: fell False with x_max"),
        (lambda d: d.update(success_count=3), "success_count 3 is not"),
        (lambda d: d.update(wall_time_s=None), "wall_time_s None is not"),
        (lambda d: d.update(load_average="high"), "load_average 'high' is not"),
        (lambda d: d.update(processes=2), "processes 2 is not how paper runs"),
    ],
)
def test_a_bad_results_file_is_a_one_line_error(paper_quick, tmp_path, capsys, tamper, message):
    data = json.loads(json.dumps(paper_quick))
    tamper(data)
    (tmp_path / "paper_quick.json").write_text(json.dumps(data))
    readme = tmp_path / "README.md"
    readme.write_text(f"{envelope.BEGIN}\n{envelope.END}\n")
    argv = ["--readme", str(readme), "--results", str(tmp_path)]
    assert envelope.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("twsbr-envelope: error: ")
    assert f"paper_quick.json: {message}" in err
    assert readme.read_text() == f"{envelope.BEGIN}\n{envelope.END}\n"  # nothing ran


def test_results_must_be_a_directory_of_summaries(tmp_path, capsys):
    readme = tmp_path / "README.md"
    assert envelope.main(["--readme", str(readme), "--results", str(tmp_path / "no")]) == 2
    assert "not a directory" in capsys.readouterr().err
    (tmp_path / "paper_quick.json").write_text("{not json")
    assert envelope.main(["--readme", str(readme), "--results", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "paper_quick.json: not a readable summary.json" in err
    (tmp_path / "paper_quick.json").unlink()
    assert envelope.main(["--readme", str(readme), "--results", str(tmp_path)]) == 2
    assert "holds no <law>_<grid>.json" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        envelope.main(["--out", str(tmp_path / "o"), "--results", str(tmp_path)])
    assert exc.value.code == 2 and "--results needs --readme" in capsys.readouterr().err
