"""Fixtures of the twsbr_offline tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from twsbr_offline import cli


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """6 s of paper_scenario_1 without figures; returns the output folder."""
    out = tmp_path_factory.mktemp("cli") / "run"
    code = cli.main(
        ["--scenario", "paper_scenario_1", "--duration", "6", "--no-figures", "--quiet",
         "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    return out
