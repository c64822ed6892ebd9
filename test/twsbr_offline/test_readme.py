"""twsbr_offline.readme: a generated block replaces exactly the text between its markers."""

from __future__ import annotations

from pathlib import Path

import pytest

from twsbr_offline.readme import replace_section, write_section

BEGIN, END = "<!-- x:begin -->", "<!-- x:end -->"


def test_only_the_marked_block_is_replaced(tmp_path: Path) -> None:
    text = f"intro\n{BEGIN}\nold \\1 $0\n{END}\noutro {BEGIN[:4]}\n"
    block = f"{BEGIN}\nnew \\1 $0 | a |\n{END}"  # backslashes and $ stay literal
    assert replace_section(text, block, BEGIN, END) == f"intro\n{block}\noutro {BEGIN[:4]}\n"
    path = tmp_path / "README.md"
    path.write_text(text, encoding="utf-8")
    write_section(path, block, BEGIN, END)
    assert path.read_text(encoding="utf-8") == f"intro\n{block}\noutro {BEGIN[:4]}\n"


def test_a_file_without_the_markers_is_an_error() -> None:
    with pytest.raises(ValueError, match="README has no <!-- x:begin --> ... <!-- x:end -->"):
        replace_section("no markers here", "block", BEGIN, END)
