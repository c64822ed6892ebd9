"""The README's generated section matches what the code computes today."""

from __future__ import annotations

from pathlib import Path

from twsbr_core.metrics import METRICS_BEGIN, METRICS_END, metrics_markdown
from twsbr_core.paper_check import BEGIN, END, render

README = Path(__file__).resolve().parents[1] / "README.md"


def _without_images(text: str) -> list[str]:
    return [line for line in text.splitlines() if line and not line.startswith("![")]


def test_what_the_paper_gets_wrong_section_is_current():
    text = README.read_text(encoding="utf-8")
    section = text[text.index(BEGIN) : text.index(END) + len(END)]
    assert _without_images(section) == _without_images(render(None))


def test_readme_shows_the_two_commands():
    text = README.read_text(encoding="utf-8")
    assert "make demo" in text and "make test" in text


def test_metrics_table_and_bounds_are_current():
    text = README.read_text(encoding="utf-8")
    section = text[text.index(METRICS_BEGIN) : text.index(METRICS_END) + len(METRICS_END)]
    assert section == metrics_markdown()
