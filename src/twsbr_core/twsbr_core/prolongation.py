"""Lipschitz prolongation of section 3: smooth saturations of the states and of alpha.

F-tilde(x, rho) = F(sigma(x), sigma_rho(rho)) with sigma = identity on the compact set X (and
Theta for rho) and bounded outside, so F-tilde and G-tilde are globally Lipschitz. Only psi,
psi_dot and alpha enter F and G, so only they are saturated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import kernels

#: The bounds the kernels read (:attr:`ProlongationBounds.record`): |psi| [rad],
#: |psi_dot| [rad/s], |alpha| [rad], and the fraction of each over which the saturation bends.
PROLONGATION_BOUNDS = kernels.struct(
    ("psi", np.float64), ("psi_dot", np.float64), ("alpha", np.float64), ("margin", np.float64)
)


def smooth_saturation(value: float, bound: float, margin: float) -> tuple[float, float]:
    """Smooth saturation into the open interval (-bound, bound) and its derivative.

    Identity on ``|value| <= bound - margin``; beyond, ``tanh`` bends it towards ``+-bound``
    with matching first and second derivatives (C^2), so the prolongation stays smooth.

    Returns:
        (sigma(value), d sigma / d value).
    """
    return kernels.smooth_saturation(float(value), float(bound), float(margin))


@dataclass(frozen=True)
class ProlongationBounds:
    """Bounds of the compact sets X and Theta (section 3) for the quantities in F and G.

    Attributes:
        psi: |psi| bound [rad].
        psi_dot: |psi_dot| bound [rad/s].
        alpha: |alpha| bound [rad].
        margin: fraction of each bound over which the saturation bends (0 < margin < 1).
    """

    psi: float = 1.3
    psi_dot: float = 20.0
    alpha: float = 0.6
    margin: float = 0.2

    def __post_init__(self) -> None:
        for name in ("psi", "psi_dot", "alpha"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"prolongation bound '{name}' must be finite and > 0")
        if not 0.0 < self.margin < 1.0:
            raise ValueError("prolongation 'margin' must be in (0, 1)")

    @cached_property
    def record(self) -> np.ndarray:
        """These bounds as the record the kernels take (:data:`PROLONGATION_BOUNDS`), read-only."""
        return kernels.record(
            PROLONGATION_BOUNDS,
            frozen=True,
            psi=self.psi,
            psi_dot=self.psi_dot,
            alpha=self.alpha,
            margin=self.margin,
        )

    def saturate(
        self, psi: float, psi_dot: float, alpha: float
    ) -> tuple[float, float, float, float]:
        """(sigma(psi), sigma(psi_dot), sigma_rho(alpha), d sigma_rho / d alpha)."""
        return kernels.saturate(self.record, float(psi), float(psi_dot), float(alpha))
