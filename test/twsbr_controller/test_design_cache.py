"""twsbr_controller.design_cache: a restarted controller reads its design back, exactly, and
does not import scipy.signal."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from twsbr_controller import design_cache
from twsbr_core.control import SURFACE_DESIGNS
from twsbr_core.loop import build_controller
from twsbr_core.scenario import load_scenario

BUILD = (
    "import sys; from twsbr_controller.design_cache import with_designs; "
    "from twsbr_core.loop import build_controller; "
    "from twsbr_core.scenario import load_scenario; "
    "c = with_designs(lambda: build_controller(load_scenario('paper_scenario_1'))); "
    "print(repr(c.surface), 'scipy.signal' in sys.modules)"
)


def build_in_a_new_process(cache: Path) -> tuple[str, bool]:
    env = dict(os.environ, TWSBR_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", BUILD], env=env, capture_output=True,
                         text=True, timeout=120, check=True)  # fmt: skip
    surface, imported = out.stdout.strip().rsplit(" ", 1)
    return surface, imported == "True"


def test_a_restart_reads_the_design_back_exactly_without_scipy_signal(tmp_path: Path) -> None:
    scenario = load_scenario("paper_scenario_1")
    designed = build_controller(scenario).surface
    first, imported_first = build_in_a_new_process(tmp_path)
    assert imported_first and first == repr(designed)
    assert (tmp_path / design_cache.FILE_NAME).exists()
    again, imported_again = build_in_a_new_process(tmp_path)
    assert again == repr(designed) and not imported_again


def test_a_bad_cache_file_means_designing_again(tmp_path: Path) -> None:
    path = tmp_path / design_cache.FILE_NAME
    scenario = load_scenario("paper_scenario_1")
    for text in ("not json", json.dumps({"k": [1.0]}), json.dumps([1, 2])):
        path.write_text(text)
        saved = dict(SURFACE_DESIGNS)
        SURFACE_DESIGNS.clear()
        try:
            assert design_cache.load(path) == 0
            controller = design_cache.with_designs(lambda: build_controller(scenario), path)
        finally:
            SURFACE_DESIGNS.clear()
            SURFACE_DESIGNS.update(saved)
        assert controller.surface == build_controller(scenario).surface
        assert design_cache.load(path) == 1  # rewritten with the design
