"""The README's generated blocks: the text between a ``<!-- name:begin -->`` and a
``<!-- name:end -->`` marker is replaced by what the code computes (each generator's
``--readme``; a test compares each block with its generator's output)."""

from __future__ import annotations

import re
from pathlib import Path


def replace_section(text: str, section: str, begin: str, end: str) -> str:
    """``text`` with everything from marker ``begin`` to marker ``end`` replaced by ``section``.

    Raises:
        ValueError: if ``text`` lacks the markers.
    """
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.DOTALL)
    if not pattern.search(text):
        raise ValueError(f"README has no {begin} ... {end} markers")
    return pattern.sub(lambda _m: section, text)


def write_section(path: Path, section: str, begin: str, end: str) -> None:
    """Replace the ``begin`` ... ``end`` block of the file at ``path`` with ``section``."""
    text = path.read_text(encoding="utf-8")
    path.write_text(replace_section(text, section, begin, end), encoding="utf-8")
