"""Paths of the repository shared by tests, and the bench scripts as modules."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[3]
README = ROOT / "README.md"
BENCH = ROOT / "bench"


def bench_module(file_name: str) -> ModuleType:
    """``bench/<file_name>`` loaded as a module (bench/ is no package)."""
    name = "bench_" + Path(file_name).stem
    spec = importlib.util.spec_from_file_location(name, BENCH / file_name)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module
