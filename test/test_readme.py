"""The README's generated section matches what the code computes today."""

from __future__ import annotations

from twsbr_offline.metrics import METRICS_BEGIN, METRICS_END, metrics_markdown
from twsbr_testing.paths import README


def test_readme_shows_the_two_commands():
    text = README.read_text(encoding="utf-8")
    assert "make demo" in text and "make test" in text


def test_metrics_table_and_bounds_are_current():
    text = README.read_text(encoding="utf-8")
    section = text[text.index(METRICS_BEGIN) : text.index(METRICS_END) + len(METRICS_END)]
    assert section == metrics_markdown()
