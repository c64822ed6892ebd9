"""Estimating the disturbance frequencies from a run with observer (7)."""

from __future__ import annotations

import numpy as np
import pytest

from twsbr_core.models import make_model
from twsbr_core.scenario import load_scenario
from twsbr_offline import frequencies
from twsbr_offline.frequencies import estimate_model, find_peaks, overrides, spectrum
from twsbr_offline.io import write_timeseries_csv
from twsbr_offline.metrics import result_series
from twsbr_offline.simulation import simulate


def test_the_spectrum_of_a_sinusoid_is_its_amplitude_at_its_frequency():
    t = np.arange(0.0, 40.0, 0.005)
    omega, amplitude = spectrum(t, 0.3 * np.sin(2.7 * t + 0.4) + 0.1)
    i = int(np.argmax(amplitude))
    assert omega[i] == pytest.approx(2.7, abs=0.01)
    assert amplitude[i] == pytest.approx(0.3, rel=0.02)


def test_it_finds_scenario_2s_frequencies_in_an_observer_7_run():
    run = simulate(load_scenario("paper_scenario_2"))
    peaks = find_peaks(result_series(run), make_model("physical"))
    assert [p.channel for p in peaks] == [0, 1, 2]
    for peak, true in zip(peaks, (3.0, 2.0, 5.0), strict=True):
        assert peak.frequency == pytest.approx(true, abs=0.05)
    assert overrides(estimate_model(peaks)) == {
        "observer.disturbance_model.x": [round(peaks[0].frequency, 2)],
        "observer.disturbance_model.psi": [round(peaks[1].frequency, 2)],
        "observer.disturbance_model.delta": [round(peaks[2].frequency, 2)],
    }


def test_no_disturbance_no_frequency():
    quiet = load_scenario("paper_scenario_2", {"disturbance": []})
    assert find_peaks(result_series(simulate(quiet)), make_model("physical")) == []


def test_the_cli_prints_the_flags_and_refuses_a_bad_run(tmp_path, capsys):
    run = simulate(load_scenario("paper_scenario_2").with_overrides(duration=30.0))
    write_timeseries_csv(tmp_path / "timeseries.csv", result_series(run))
    assert frequencies.main([str(tmp_path)]) == 0
    words = capsys.readouterr().out.splitlines()[-1].split()
    flags = dict(zip(words[::2], map(float, words[1::2]), strict=True))
    assert list(flags) == [f"--observer-disturbance-model-{ch}" for ch in ("x", "psi", "delta")]
    # 25 s with the slope change inside: coarser than the whole run, still near 3, 2, 5
    np.testing.assert_allclose(list(flags.values()), [3.0, 2.0, 5.0], atol=0.15)
    assert frequencies.main([str(tmp_path / "missing.csv")]) == 2
    assert "error" in capsys.readouterr().err
    no_estimate = {k: v for k, v in result_series(run).items() if k != "alpha_hat"}
    write_timeseries_csv(tmp_path / "bad.csv", no_estimate, [*no_estimate])
    assert frequencies.main([str(tmp_path / "bad.csv")]) == 2
    assert "missing columns ['alpha_hat']" in capsys.readouterr().err
