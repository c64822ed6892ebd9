"""The README's generated section matches what the code computes today."""

from __future__ import annotations

from twsbr_offline.paper_check import BEGIN, END, render
from twsbr_testing.paths import README


def _without_images(text: str) -> list[str]:
    return [line for line in text.splitlines() if line and not line.startswith("![")]


def test_what_the_paper_gets_wrong_section_is_current():
    text = README.read_text(encoding="utf-8")
    section = text[text.index(BEGIN) : text.index(END) + len(END)]
    assert _without_images(section) == _without_images(render(None))
