"""The controller's designs kept across processes, so that a restarted controller commands
sooner.

Designing the coupled sliding surface (:func:`twsbr_core.control.coupled_surface_coefficients`)
imports scipy.signal, about 0.9 s of an idle machine and 2 s of a loaded one: most of a
controller process's own start-up. The designs are a pure function of the model, the poles and
the slope, so the node keeps them in a small JSON file (``$TWSBR_CACHE_DIR``, default
``~/.cache/twsbr``, ``surface_designs.json``): the first start designs and writes, every later
start (a restart after a crash) reads them back, exactly (JSON floats round-trip), and never
imports scipy.signal. A missing, unreadable or malformed file only means designing again.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from twsbr_core.control import SURFACE_DESIGNS

T = TypeVar('T')

FILE_NAME = 'surface_designs.json'


def cache_path() -> Path:
    """Where the designs are kept."""
    root = os.environ.get('TWSBR_CACHE_DIR') or Path.home() / '.cache' / 'twsbr'
    return Path(root) / FILE_NAME


def load(path: Path) -> int:
    """Add the designs stored at ``path`` to :data:`SURFACE_DESIGNS`; how many were read."""
    try:
        stored = json.loads(path.read_text())
        designs = {str(k): (float(v[0]), float(v[1]), float(v[2])) for k, v in stored.items()}
    except (OSError, ValueError, TypeError, KeyError, IndexError, AttributeError):
        return 0
    SURFACE_DESIGNS.update(designs)
    return len(designs)


def save(path: Path) -> bool:
    """Write :data:`SURFACE_DESIGNS` to ``path`` (atomically); False if it could not."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(f'{path.name}.{os.getpid()}.tmp')
        partial.write_text(json.dumps({k: list(v) for k, v in SURFACE_DESIGNS.items()}))
        partial.replace(path)
    except OSError:
        return False
    return True


def with_designs(build: Callable[[], T], path: Path | None = None) -> T:
    """``build()`` (the controller's construction) with the stored designs; stores new ones."""
    path = path or cache_path()
    load(path)
    known = set(SURFACE_DESIGNS)
    result = build()
    if set(SURFACE_DESIGNS) != known:
        save(path)
    return result
