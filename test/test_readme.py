"""The README's generated section matches what the code computes today."""

from __future__ import annotations

from twsbr_common.recovery import RESTART_BACK_S, RESTART_QUIET_S
from twsbr_core.observer import MAX_INTERVAL_S
from twsbr_offline.metrics import METRICS_BEGIN, METRICS_END, metrics_markdown
from twsbr_testing.paths import README, bench_module


def test_readme_shows_the_two_commands():
    text = README.read_text(encoding="utf-8")
    assert "make demo" in text and "make test" in text


def test_metrics_table_and_bounds_are_current():
    text = README.read_text(encoding="utf-8")
    section = text[text.index(METRICS_BEGIN) : text.index(METRICS_END) + len(METRICS_END)]
    assert section == metrics_markdown()


def test_mpc_bench_block_renders_its_results() -> None:
    """The bench-mpc block is bench/mpc.py's rendering of the committed bench/mpc.json."""
    import json

    bench = bench_module("mpc.py")
    text = README.read_text(encoding="utf-8")
    section = text[text.index(bench.BEGIN) : text.index(bench.END) + len(bench.END)]
    assert section == bench.render(json.loads(bench.RESULTS.read_text(encoding="utf-8")))


def test_lean_scan_block_is_current() -> None:
    """The lean-scan block: the physical limit computed now beside docs/lean_scan.json."""
    import json

    from twsbr_offline.lean_scan import BEGIN, END, RESULTS, render

    text = README.read_text(encoding="utf-8")
    section = text[text.index(BEGIN) : text.index(END) + len(END)]
    assert section == render(json.loads(RESULTS.read_text(encoding="utf-8")))


def test_restart_and_lost_stream_numbers_are_the_codes() -> None:
    """The restart rule and the observer's longest interval, as the README states them."""
    text = " ".join(README.read_text(encoding="utf-8").split())
    assert f"more than {RESTART_BACK_S:g} s behind the last accepted one" in text
    assert f"silent for {RESTART_QUIET_S:g} s of wall time" in text
    assert f"refuses any interval over {MAX_INTERVAL_S:g} s as a lost stream" in text
