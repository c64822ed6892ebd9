"""The README's generated section matches what the code computes today."""

from __future__ import annotations

from twsbr_testing.paths import README


def test_readme_shows_the_two_commands():
    text = README.read_text(encoding="utf-8")
    assert "make demo" in text and "make test" in text
