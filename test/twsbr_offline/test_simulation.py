"""The paper's two scenarios end to end (offline), the scenario schema's validation, and the
laws that run on the classes only (mpc): simulate, run_scenarios and the engines' refusals."""

from __future__ import annotations

import numpy as np
import pytest

from twsbr_core.loop import ClosedLoop
from twsbr_core.params import ConfigError
from twsbr_core.scenario import load_scenario
from twsbr_offline.batch import simulate_batch
from twsbr_offline.metrics import SCENARIO_1_BOUNDS, result_metrics, result_series, run_verdict
from twsbr_offline.montecarlo import main as montecarlo_main
from twsbr_offline.simulation import run_scenarios, simulate
from twsbr_testing.scenarios import at_rest


@pytest.mark.parametrize("plant", ["physical", "paper"])
@pytest.mark.parametrize("rate", [200.0, 1000.0])
def test_default_law_and_observer_meet_scenario_1(plant, rate):
    scenario = load_scenario("paper_scenario_1").with_overrides(plant=plant, control_rate=rate)
    result = simulate(scenario)
    metrics = result_metrics(result)
    bounds = SCENARIO_1_BOUNDS
    assert not metrics["fell"]
    assert metrics["x_max_abs_error_m"] < bounds.x_error_m
    # After the slope change, |alpha-hat - alpha| < 0.005 rad within 2 s and from then on.
    assert metrics["alpha_settle_s"] is not None
    assert metrics["alpha_settle_s"] < bounds.alpha_settle_s
    assert metrics["alpha_final_abs_error_rad"] < bounds.alpha_error_rad
    assert run_verdict(result_series(result), metrics).passed is True  # the report's verdict


@pytest.mark.parametrize("plant", ["physical", "paper"])
def test_default_law_balances_scenario_2_within_its_disturbance_limits(plant):
    """Scenario 2's disturbances are ten times larger on the pitch; see README for the limits.

    d2 = -0.2 cos(2t) rad/s^2 on psi'' is, to observer (7), indistinguishable from a slope
    oscillation of about +-0.008 rad (inside its adaptation bandwidth ~theta), and the unmatched
    d1 moves x by a few cm: measured bounds, not the scenario-1 ones.
    """
    metrics = result_metrics(
        simulate(load_scenario("paper_scenario_2").with_overrides(plant=plant))
    )
    assert not metrics["fell"]
    assert metrics["x_max_abs_error_m"] < 0.08
    assert metrics["alpha_final_abs_error_rad"] < 0.012
    assert metrics["delta_max_abs_error_rad"] < 0.05


@pytest.mark.parametrize("plant", ["physical", "paper"])
def test_paper_law_falls_in_scenario_1(plant):
    scenario = load_scenario("paper_scenario_1").with_overrides(plant=plant, law="paper")
    result = simulate(scenario)
    assert result.fell
    assert result.sim_seconds < 5.0


def test_simulate_runs_mpc_on_the_classes() -> None:
    """The MPC (not a kernel) runs through ClosedLoop: the same rows as that loop, with
    progress reported."""
    scenario = at_rest("mpc", 0.2, 20.0, duration=1.0)
    fractions: list[float] = []
    result = simulate(scenario, fractions.append)
    assert len(result.data) == 201 and not result.fell
    assert np.array_equal(result.data, ClosedLoop.from_scenario(scenario).run(), equal_nan=True)
    assert 90 <= len(fractions) <= 110 and fractions == sorted(fractions) and fractions[-1] == 1.0


def test_run_scenarios_keeps_order_and_equals_the_runs_one_by_one() -> None:
    scenarios = [at_rest("mpc", psi, 20.0, duration=0.5) for psi in (0.1, -0.2, 0.3)]
    scenarios.append(scenarios[0].with_overrides(law="lqr"))  # a compiled law too
    parallel = run_scenarios(scenarios, processes=2)
    assert [r.scenario for r in parallel] == scenarios
    for result, scenario in zip(parallel, scenarios):
        assert np.array_equal(result.data, simulate(scenario).data, equal_nan=True)
    assert not np.array_equal(parallel[0].data, parallel[3].data, equal_nan=True)
    with pytest.raises(ValueError, match="processes"):
        run_scenarios(scenarios, processes=0)


def test_the_compiled_engines_refuse_a_law_they_cannot_run(capsys: pytest.CaptureFixture) -> None:
    scenario = at_rest("mpc", 0.1, 20.0)
    with pytest.raises(ConfigError, match=r"\['mpc'\] cannot run in the compiled batch"):
        next(simulate_batch([scenario]))
    with pytest.raises(ValueError, match="MpcController has no compiled coding"):
        ClosedLoop.from_scenario(scenario).compiled()
    code = montecarlo_main(["--scenario", "paper_scenario_1", "--control-law", "mpc",
                            "--n", "2", "--out", "/nonexistent/never"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--control-law mpc" in err
