"""Monte Carlo runs: the --vary language, seeded sampling, scenarios, the CLI, the README table."""

from __future__ import annotations

import re

from twsbr_offline import montecarlo_table
from twsbr_testing.paths import README


# --------------------------------------------------------------------------------------------
# The README table.
def _table_rows(lines: list[str]) -> list[str]:
    """The law rows of the table (not its header or separator)."""
    return [line for line in lines if line.startswith("| ") and "law |" not in line]


def _readme_block() -> list[str]:
    text = README.read_text(encoding="utf-8")
    begin, end = montecarlo_table.BEGIN, montecarlo_table.END
    return text[text.index(begin) : text.index(end) + len(end)].splitlines()


def test_readme_table_is_current_for_run_0() -> None:
    """The block's fixed text is what the generator writes; its run-0 line is re-simulated.

    The table rows and the failure bullets need all N runs per law (minutes), so they are
    only checked for their form.
    """
    block = _readme_block()
    n = montecarlo_table.N
    rows = _table_rows(block)
    assert [r.split(" | ")[0][2:] for r in rows] == [
        montecarlo_table.LAW_TITLES[law] for law in montecarlo_table.LAWS
    ]
    for row in rows:
        cells = row.strip("|").split(" | ")
        assert len(cells) == 3 + len(montecarlo_table.COLUMNS)
        wins = re.fullmatch(rf"(\d+)/{n} \((\d+) %\)", cells[1].strip())
        assert wins and round(100 * int(wins[1]) / n) == int(wins[2])
        assert re.fullmatch(rf"\d+/{n}", cells[2].strip())
    first = {law: montecarlo_table.run_law(law, 1) for law in montecarlo_table.LAWS}
    header = montecarlo_table.table_lines(first)[:2]
    notes = montecarlo_table.notes(n)
    start = block.index(notes[0])
    assert block[start : start + len(notes)] == notes
    assert block[block.index(header[0]) + 1] == header[1]
    failures = block.index("Failures:")
    bullets = block[failures + 2 : block.index("", failures + 2)]
    assert bullets and all(line.startswith("- ") for line in bullets)
    assert montecarlo_table.check_line({law: r.rows[0] for law, r in first.items()}) in block
