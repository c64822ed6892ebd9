"""twsbr_core.compilation: a process that defers compilation runs the kernels as plain Python
(numba not even imported) until twsbr_core.kernels.compile_kernels, which swaps in the
compiled kernels everywhere they are held; the numbers agree."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from twsbr_core import compilation, kernels

#: In a fresh interpreter: defer, run a law's sample as Python, compile, run it again.
DEFERRED = r"""
import json, sys, types
from twsbr_core import compilation
assert compilation.defer()
from twsbr_core import kernels, loop
from twsbr_core.reference import ReferenceSample
from twsbr_core.scenario import load_scenario

def sample():
    law = loop.build_controller(load_scenario('paper_scenario_1'))
    ref = ReferenceSample(0.0, (0.1, 0.0, 0.0), (0.02, 0.0, 0.0), (0.0, 0.0, 0.0))
    c = law.compute((0.05, 0.1, 0.02, 0.3, -0.2, 0.01), 0.03, ref)
    return [c.c_psi, c.c_delta, c.c_left, c.c_right, *c.sliding]

before = {'numba': 'numba' in sys.modules, 'compiled': kernels.compiled(),
          'plain': isinstance(kernels.model_terms, types.FunctionType), 'torques': sample()}
compiled = kernels.compile_kernels()
after = {'numba': 'numba' in sys.modules, 'compiled': compiled,
         'plain': isinstance(kernels.model_terms, types.FunctionType),
         'reexport': loop.fallen is kernels.fallen,
         'torques': sample()}
print(json.dumps({'before': before, 'after': after}))
"""


@pytest.mark.skipif(not kernels.HAVE_NUMBA, reason='numba is not installed')
def test_deferred_kernels_run_as_python_until_compiled_with_the_same_numbers() -> None:
    out = subprocess.run([sys.executable, '-c', DEFERRED], capture_output=True, text=True,
                         timeout=300, check=True)
    runs = json.loads(out.stdout.strip().splitlines()[-1])
    before, after = runs['before'], runs['after']
    assert before['numba'] is False and before['compiled'] is False and before['plain'] is True
    assert after['numba'] is True and after['compiled'] is True and after['plain'] is False
    assert after['reexport'] is True  # loop.fallen, imported from kernels, swapped as well
    assert before['torques'] == pytest.approx(after['torques'], rel=1e-12, abs=1e-12)
    assert any(abs(t) > 0.1 for t in after['torques'])  # a real command, not zeros


def test_deferring_is_refused_once_the_kernels_are_imported() -> None:
    assert 'twsbr_core.kernels' in sys.modules
    assert compilation.defer() is False and compilation.deferred() is False

