"""Sliding-mode laws: the paper's (21)+(45) and the coupled surface; limits; linear analysis."""

from __future__ import annotations

import pytest

from twsbr_core.control import (
    ControllerConfig,
)
from twsbr_core.models import PaperModel
from twsbr_offline.analysis import closed_loop_eigenvalues


def test_paper_law_linearized_at_upright_has_an_unstable_eigenvalue_near_12():
    eig = closed_loop_eigenvalues(PaperModel(), ControllerConfig(law="paper"))
    assert eig[0].real > 10.0
    # Gain-independent: other k, beta, lambda leave it there.
    eig2 = closed_loop_eigenvalues(
        PaperModel(), ControllerConfig(law="paper", k=40.0, beta=30.0, lam=3.0)
    )
    assert eig2[0].real == pytest.approx(eig[0].real, rel=1e-3)
