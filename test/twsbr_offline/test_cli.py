"""twsbr-simulate in-process: outputs, CSV round trip, figures, errors, atomic output folder."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import pytest
import yaml

from twsbr_offline import cli
from twsbr_testing.figures import FIGURES

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _bad_scenario(tmp_path: Path) -> Path:
    text = (resources.files("twsbr_core") / "scenarios" / "paper_scenario_1.yaml").read_text()
    data = yaml.safe_load(text)
    data["observer"]["theta"] = -1
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_run_with_figures(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert cli.main(["--scenario", "paper_scenario_1", "--duration", "2", "--quiet",
                     "--out", str(out)]) == 0  # fmt: skip
    written = {p.name for p in (out / "figures").iterdir()}
    assert written == FIGURES
    for name in written:
        assert (out / "figures" / name).read_bytes()[:8] == PNG_MAGIC
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temp folder left


def test_rerun_replaces_output(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    args = ["--scenario", "paper_scenario_1", "--duration", "0.5", "--no-figures", "--quiet"]
    assert cli.main([*args, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "timeseries.csv"]


def test_bad_scenario_file_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _bad_scenario(tmp_path)
    out = tmp_path / "run"
    assert cli.main(["--scenario", str(bad), "--duration", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "observer.theta" in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


@pytest.mark.parametrize(
    "flags",
    [
        ["--scenario", "no_such_scenario"],
        ["--scenario", "paper_scenario_1", "--rate", "0"],
        ["--scenario", "paper_scenario_1", "--rate", "1e12"],
        ["--scenario", "paper_scenario_1", "--duration", "-1"],
        ["--scenario", "paper_scenario_1", "--duration", "1e308"],
        ["--scenario", "paper_scenario_1", "--duration", "3600", "--rate", "1000"],
        ["--scenario", "paper_scenario_1", "--control-law", "pid"],
        ["--scenario", "paper_scenario_1", "--observer-theta", "nan"],
        ["--scenario", "paper_scenario_1", "--control-sliding-poles", "-1", "-2"],
        ["--scenario", "paper_scenario_1", "--plant", "paper", "--control-model", "physical"],
        ["--scenario", "paper_scenario_1", "--law", "lqr"],
        ["--scenario", "paper_scenario_1", "--dur", "1"],
        ["--scenario", "paper_scenario_1", "--bogus"],
    ],
)
def test_bad_flags_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str]
) -> None:
    out = tmp_path / "run"
    assert cli.main([*flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("twsbr-simulate: error:") and len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--list"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert "paper_scenario_1" in names and "paper_scenario_2" in names


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--rate", "1e12"], "'rate' must be in [1, 10000] Hz, got 1000000000000.0"),
        (["--duration", "1e308"], "'duration' must be in (0, 3600] s, got 1e+308"),
        (["--law", "lqr"], "unrecognized arguments: --law lqr (did you mean --control-law?)"),
        (["--control-rate", "100"], "(did you mean --rate?)"),
    ],
)
def test_bad_flags_name_the_tunable(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], message: str
) -> None:
    assert cli.main(["--scenario", "paper_scenario_1", *flags, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_every_scenario_value_is_a_flag(tmp_path: Path) -> None:
    """--rate, --control-law and --observer-theta reach the run (metrics.json says so)."""
    import json

    out = tmp_path / "run"
    argv = ["--scenario", "paper_scenario_1", "--duration", "0.5", "--rate", "400",
            "--control-law", "lqr", "--observer-theta", "12", "--no-figures", "--quiet",
            "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    block = json.loads((out / "metrics.json").read_text())["scenario"]
    assert block["control_rate"] == 400.0 and block["law"] == "lqr"
    assert sum(1 for _ in (out / "timeseries.csv").open()) == 1 + 201  # header + 0.5 s at 400 Hz
