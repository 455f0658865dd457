"""Constant under-relaxation: ``x_next = x + omega (x_tilde - x)``."""

from __future__ import annotations

import numpy as np

from .base import Accelerator, Fields, check_real


class ConstantRelaxation(Accelerator):
    """Fixed relaxation factor ``omega`` in (0, 1]; ``omega = 1`` is plain Gauss-Seidel.

    It converges for a linear pass ``x_tilde = A x + b`` if and only if every eigenvalue
    lambda of A satisfies ``|1 - omega (1 - lambda)| < 1``: under-relaxation tames large
    negative eigenvalues (added-mass-like coupling), never eigenvalues above 1.
    """

    method = "constant"

    def __init__(self, fields: Fields, omega: float = 0.5):
        super().__init__(fields)
        self.omega = check_real("omega", omega, 0.0, 1.0)

    def _update(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        self.last_relaxation = self.omega
        return x + self.omega * (x_tilde - x)
