"""When :mod:`twsbr_core.kernels` is compiled: at its import (the default), or on request.

numba's import and its first dispatch (which loads numba's registries before a kernel comes
from the disk cache) take about 0.6 s of a process's start: most of the 1 s in which a
restarted controller must command again (issue 15, ``bench/controller_startup.py``). A
process that must start fast calls :func:`defer` before anything imports the kernels; they
then run as plain Python, the very same code (``NUMBA_DISABLE_JIT`` semantics, results equal
to about 1e-12), until :func:`twsbr_core.kernels.compile_kernels` compiles them.

This module imports nothing heavy (no numpy, numba or rclpy), so asking costs nothing.
"""

from __future__ import annotations

import sys

_deferred = False


def defer() -> bool:
    """Leave the kernels uncompiled at their import; False if they are imported already."""
    global _deferred
    if 'twsbr_core.kernels' in sys.modules:
        return False
    _deferred = True
    return True


def deferred() -> bool:
    """Whether :func:`defer` was called (read once, by :mod:`twsbr_core.kernels`'s import)."""
    return _deferred

