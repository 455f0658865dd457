"""Aitken dynamic relaxation (Irons & Tuck; Kuettler & Wall, Comput. Mech. 2008).

Within a window, with residuals ``r_k = x_tilde_k - x_k`` (scaled per field, see
:class:`~master.coupling.acceleration.base.FieldScaling`) and ``dr = r_k - r_{k-1}``::

    omega_k = -omega_{k-1} * (r_{k-1} . dr) / (dr . dr)
    x_next  = x_k + omega_k r_k

This is the secant estimate of the relaxation that zeroes the residual along the last
step; for a scalar linear pass with slope lambda it gives ``1 / (1 - lambda)`` exactly.
"""

from __future__ import annotations

import logging
import math
from typing import Mapping

import numpy as np

from .base import AccelerationError, Accelerator, Fields, FieldScaling, check_real

logger = logging.getLogger(__name__)


class AitkenRelaxation(Accelerator):
    """Aitken relaxation with a bound on ``|omega|`` that keeps the factor's sign.

    Parameters
    ----------
    fields : the interface layout ``[(name, slice), ...]``.
    initial_omega : factor of a window's first pass, in (0, 1]. From the second window on,
        the first pass uses ``sign(w) * min(initial_omega, |w|)`` with ``w`` the factor the
        last accepted window ended with (as preCICE does).
    max_omega : bound on ``|omega|``, > 0. A factor beyond it is clipped to
        ``sign(omega) * max_omega``: a negative factor is legitimate (a pass whose slope
        exceeds 1) and keeps its sign.
    scaling : per-field weights of the dot products (see ``FieldScaling``).

    Sign-safe: when two successive residuals are equal (``dr = 0``) the factor is kept;
    when the secant formula gives 0 or a non-finite number, the factor restarts at
    ``initial_omega`` (a zero factor would freeze the iteration for good).
    """

    method = "aitken"

    def __init__(self, fields: Fields, initial_omega: float = 0.5, max_omega: float = 2.0,
                 scaling: str | Mapping[str, float] = "residual"):
        super().__init__(fields)
        self.initial_omega = check_real("initial_omega", initial_omega, 0.0, 1.0)
        self.max_omega = check_real("max_omega", max_omega, 0.0, math.inf, hi_open=True)
        if self.max_omega < self.initial_omega:
            raise AccelerationError(f"max_omega = {max_omega!r}: must be >= initial_omega = "
                                    f"{initial_omega!r}")
        self.scaling = FieldScaling(self.fields, scaling)
        self._reset()

    def _reset(self) -> None:
        self._omega = self.initial_omega
        self._omega_accepted: float | None = None
        self._previous: np.ndarray | None = None
        self.scaling.reset()
        self._scales_at_start = self.scaling.save()

    def _start_window(self) -> None:
        self._previous = None
        self._scales_at_start = self.scaling.save()

    def _update(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        r = x_tilde - x
        if self._previous is None:
            self.scaling.from_residual(r)
            w = self._omega_accepted
            self._omega = (self.initial_omega if w is None
                           else math.copysign(min(self.initial_omega, abs(w)), w))
            scaled = r * self.scaling.weights
        else:
            scaled = r * self.scaling.weights
            dr = scaled - self._previous
            denominator = float(np.dot(dr, dr))
            if denominator > 0.0:
                omega = -self._omega * float(np.dot(self._previous, dr)) / denominator
                if omega == 0.0 or not math.isfinite(omega):
                    logger.debug("Aitken factor %r: restarting at %g", omega,
                                 self.initial_omega)
                    omega = self.initial_omega
                self._omega = math.copysign(min(abs(omega), self.max_omega), omega)
        self._previous = scaled
        self.last_relaxation = self._omega
        return x + self._omega * r

    def _end_window(self, accepted: bool) -> None:
        if accepted:
            self._omega_accepted = self._omega
        else:
            self.scaling.restore(self._scales_at_start)
        self._previous = None
