"""ProxQP from proxsuite's baseline (SSE2) build, so that a solve is reproducible to the bit.

Importing ``proxsuite`` loads its AVX-512 or AVX2 build when the CPU has those instructions.
Those builds sum some of their reductions in an order that depends on where their workspace
lands in memory, which differs between processes: the same QP then gives torques that differ
in the last bits (1e-15 N m, measured: 2 of 4 fresh processes disagreed with the first on a
3 s run), and the lockstep graph (the MPC in the controller node's process) cannot equal the
offline run. The baseline build gave the same bits in every process, at the same solve time
for this 100-variable QP (about 150-190 us either way on the development VM).

proxsuite has no switch for its build other than the instruction-set probe its package
import consults, so for that one import the probe answers "no AVX". If another module
imported proxsuite first, its choice stays and :data:`REPRODUCIBLE` says whether it is the
baseline build.
"""

from __future__ import annotations

import sys
import types
from typing import Any


def _load() -> tuple[Any, bool]:
    if "proxsuite" not in sys.modules:
        probe = types.ModuleType("proxsuite.instructionset")
        probe.has_AVX512F = probe.has_AVX2 = lambda: False  # type: ignore[attr-defined]
        sys.modules[probe.__name__] = probe
        try:
            import proxsuite  # noqa: F401 - loads its baseline build now
        finally:
            del sys.modules[probe.__name__]
    package = sys.modules["proxsuite"]
    return package.proxqp, package._submodule.__name__ == "proxsuite.proxsuite_pywrap"


#: proxsuite's ``proxqp`` module; :data:`REPRODUCIBLE`: it is the baseline build.
proxqp, REPRODUCIBLE = _load()
