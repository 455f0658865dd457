"""Constant under-relaxation: ``x_next = x + relaxation (x_tilde - x)``."""

from __future__ import annotations

import numpy as np

from .base import Accelerator, Fields, check_real


class ConstantRelaxation(Accelerator):
    """Fixed relaxation factor ``relaxation`` (ω) in (0, 1]; 1 is plain Gauss-Seidel.

    It converges for a linear pass ``x_tilde = A x + b`` if and only if every eigenvalue
    lambda of A satisfies ``|1 - ω (1 - lambda)| < 1``: under-relaxation tames large
    negative eigenvalues (added-mass-like coupling), never eigenvalues above 1.
    """

    method = "constant"

    def __init__(self, fields: Fields, relaxation: float = 0.5):
        super().__init__(fields)
        self.relaxation = check_real("relaxation", relaxation, 0.0, 1.0)

    def _update(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        self.last_relaxation = self.relaxation
        return x + self.relaxation * (x_tilde - x)
