"""Runs on the classes (twsbr_offline.classloop): the loop itself, run_scenarios, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from twsbr_core.params import ConfigError
from twsbr_offline.batch import simulate_batch
from twsbr_offline.classloop import class_loop, run_scenarios, simulate_classes
from twsbr_offline.montecarlo import main as montecarlo_main
from twsbr_offline.simulation import simulate
from twsbr_testing.scenarios import at_rest, scenario_with_everything


def test_the_class_loop_is_the_compiled_loop_for_a_compiled_law() -> None:
    """Bit for bit with simulate() on a scenario with every input (noise, slope, moves)."""
    scenario = scenario_with_everything("lqr")
    rows, fell = class_loop(scenario)
    compiled = simulate(scenario)
    assert fell == compiled.fell
    assert np.array_equal(rows, compiled.data, equal_nan=True)


def test_simulate_runs_mpc_on_the_classes() -> None:
    scenario = at_rest("mpc", 0.2, 20.0, duration=1.0)
    result = simulate(scenario)
    assert len(result.data) == 201 and not result.fell
    assert np.array_equal(result.data, simulate_classes(scenario).data, equal_nan=True)


def test_run_scenarios_keeps_order_and_equals_the_runs_one_by_one() -> None:
    scenarios = [at_rest("mpc", psi, 20.0, duration=0.5) for psi in (0.1, -0.2, 0.3)]
    scenarios.append(scenarios[0].with_overrides(law="lqr"))  # a compiled law too
    parallel = run_scenarios(scenarios, processes=2)
    assert [r.scenario for r in parallel] == scenarios
    for result, scenario in zip(parallel, scenarios):
        assert np.array_equal(result.data, simulate(scenario).data, equal_nan=True)
    with pytest.raises(ValueError, match="processes"):
        run_scenarios(scenarios, processes=0)


def test_the_batch_engine_refuses_a_law_it_cannot_run(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(ConfigError, match=r"\['mpc'\] cannot run in the compiled batch"):
        next(simulate_batch([at_rest("mpc", 0.1, 20.0)]))
    code = montecarlo_main(["--scenario", "paper_scenario_1", "--control-law", "mpc",
                            "--n", "2", "--out", "/nonexistent/never"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--control-law mpc" in err
