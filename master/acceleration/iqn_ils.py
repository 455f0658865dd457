"""Interface quasi-Newton with an inverse Jacobian from a least-squares model (IQN-ILS).

Degroote, Bathe & Vierendeels, "Performance of a new partitioned procedure versus a
monolithic procedure in fluid-structure interaction", Computers & Structures 87 (2009);
the filters are those of Haelterman et al., "Improving the performance of the partitioned
QN-ILS procedure for fluid-structure interaction problems: filtering", Computers &
Structures 171 (2016), as used in preCICE.

With residuals ``r = x_tilde - x`` and, from the passes so far (newest first),

    V = [r_k - r_{k-1}, r_{k-1} - r_{k-2}, ...]              (n, m)
    W = [x_tilde_k - x_tilde_{k-1}, ...]                    (n, m)

the update is ``x_next = x_tilde_k + W alpha`` with ``alpha = argmin ||P (V alpha + r_k)||``
and P the diagonal per-field scaling. Columns of the last ``reuse`` accepted windows stay in
V and W. The least-squares problem is solved with a thin QR factorization of P V that is
updated, not recomputed, when a column enters (at the front) or leaves: each update is one
small QR of an (m+1, m+1) matrix plus one (n, m) product, O(n m) work and memory.
"""

from __future__ import annotations

import logging
import math
from typing import Mapping

import numpy as np
from scipy.linalg import solve_triangular

from .base import (AccelerationError, Accelerator, Fields, FieldScaling, check_integer,
                   check_real)

logger = logging.getLogger(__name__)

# |R_ii| at or below this fraction of its column's norm is a numerically dependent column,
# dropped whatever filter and limit are chosen (a zero pivot would make R singular).
_DEPENDENT = 1e-13


class ColumnQR:
    """Thin QR factorization ``P V = Q R`` of a column block kept newest-first.

    Q: (n, m) with orthonormal columns; R: (m, m) upper triangular; m <= n.
    """

    def __init__(self, n: int):
        self.n = n
        self.Q = np.zeros((n, 0))
        self.R = np.zeros((0, 0))

    @property
    def m(self) -> int:
        """Number of columns."""
        return self.R.shape[0]

    def clear(self) -> None:
        self.Q = np.zeros((self.n, 0))
        self.R = np.zeros((0, 0))

    def reset(self, columns: np.ndarray) -> None:
        """Factor ``columns`` (n, m) from scratch (Householder, LAPACK)."""
        if columns.shape[1] == 0:
            self.clear()
            return
        self.Q, self.R = np.linalg.qr(columns, mode="reduced")

    def push_front(self, v: np.ndarray) -> None:
        """Insert column v (n,) before column 0."""
        Q, R, m = self.Q, self.R, self.m
        if m >= self.n:
            raise AccelerationError(f"cannot hold more than n = {self.n} columns")
        # classical Gram-Schmidt twice: orthogonal to working precision
        c = Q.T @ v
        w = v - Q @ c
        c2 = Q.T @ w
        w -= Q @ c2
        c += c2
        rho = float(np.linalg.norm(w))
        if rho > _DEPENDENT * float(np.linalg.norm(v)):
            q = w / rho
        else:
            q, rho = self._orthogonal_unit_vector(), 0.0
        # [v, V] = [Q, q] H with H = [[c, R], [rho, 0]]: re-triangularize H
        H = np.zeros((m + 1, m + 1))
        H[:m, 0] = c
        H[m, 0] = rho
        H[:m, 1:] = R
        Qs, Rs = np.linalg.qr(H)
        self.Q = Q @ Qs[:m] + np.outer(q, Qs[m])
        self.R = Rs

    def delete(self, j: int) -> None:
        """Remove column j."""
        m = self.m
        if j == m - 1:
            self.pop_back(1)
            return
        H = np.delete(self.R, j, axis=1)  # (m, m-1), upper Hessenberg from column j on
        Qs, Rs = np.linalg.qr(H, mode="reduced")
        self.Q = self.Q @ Qs
        self.R = Rs

    def pop_back(self, k: int) -> None:
        """Remove the last k columns (the leading block of a QR is the QR of the block)."""
        keep = self.m - k
        self.Q = self.Q[:, :keep].copy()
        self.R = self.R[:keep, :keep].copy()

    def least_squares(self, rhs: np.ndarray) -> np.ndarray:
        """argmin_a ||Q R a - rhs||, (m,)."""
        return solve_triangular(self.R, self.Q.T @ rhs, lower=False, check_finite=False)

    def _orthogonal_unit_vector(self) -> np.ndarray:
        """A unit vector orthogonal to Q's columns (Q has fewer than n columns)."""
        j = int(np.argmin(np.einsum("ij,ij->i", self.Q, self.Q)))
        w = -self.Q @ self.Q[j]
        w[j] += 1.0
        w -= self.Q @ (self.Q.T @ w)
        return w / np.linalg.norm(w)


class IQNILS(Accelerator):
    """IQN-ILS with reuse of past windows, a QR filter and per-field scaling.

    Parameters
    ----------
    fields : the interface layout ``[(name, slice), ...]``.
    initial_omega : constant relaxation of a pass made with no columns (the first pass of
        the first window, or of any window when nothing is reused), in (0, 1].
    reuse : number of past accepted windows whose columns are kept, >= 0. With 0 every
        window starts from scratch.
    max_columns : most columns kept, >= 1 (capped at n); the oldest leave first.
    filter : ``"QR2"`` drops column i when ``|R_ii| < singularity_limit * ||P v_i||`` (its
        part orthogonal to the newer kept columns is small relative to itself);
        ``"QR1"`` when ``|R_ii| < singularity_limit * ||R||_F`` (small relative to the
        whole block, which also drops the small columns of a nearly converged window).
        The newest column is tested against nothing, so near-dependent older ones go.
    singularity_limit : the filter's epsilon, in (0, 1).
    scaling : ``"residual"`` (default; each field scaled by the RMS of its residual at the
        window's first pass), ``"none"``, or ``{field: typical magnitude}``.

    Diagnostics: ``columns`` (in use at the last update), ``dropped_columns`` (dropped by
    the filter in the current window), ``last_relaxation`` (``initial_omega`` for a
    relaxation pass, None for a quasi-Newton pass).
    """

    method = "iqn-ils"
    FILTERS = ("QR1", "QR2")

    def __init__(self, fields: Fields, initial_omega: float = 0.5, reuse: int = 8,
                 max_columns: int = 40, filter: str = "QR2",  # noqa: A002 (preCICE's name)
                 singularity_limit: float = 1e-2,
                 scaling: str | Mapping[str, float] = "residual"):
        super().__init__(fields)
        self.initial_omega = check_real("initial_omega", initial_omega, 0.0, 1.0)
        self.reuse = check_integer("reuse", reuse, 0)
        # more than n columns cannot be independent
        self.max_columns = min(check_integer("max_columns", max_columns, 1), self.size)
        if filter not in self.FILTERS:
            raise AccelerationError(f"filter = {filter!r}: must be one of "
                                    f"{', '.join(map(repr, self.FILTERS))}")
        self.filter = filter
        self.singularity_limit = check_real("singularity_limit", singularity_limit, 0.0, 1.0,
                                            hi_open=True)
        self.scaling = FieldScaling(self.fields, scaling)
        self.dropped_columns_total = 0
        self._reset()

    # --------------------------------------------------------------- state
    def _reset(self) -> None:
        n = self.size
        self._V = np.zeros((0, n))  # rows are the columns of V, newest first
        self._W = np.zeros((0, n))
        self._tag = np.zeros(0, dtype=int)  # accepted-window index of each column
        self._qr = ColumnQR(n)
        self._window = 0  # index of the current window = accepted windows so far
        self._stale = False  # QR no longer matches scaled V
        self._previous_r: np.ndarray | None = None
        self._previous_x_tilde: np.ndarray | None = None
        self.scaling.reset()
        self.dropped_columns_total = 0

    def _start_window(self) -> None:
        self._previous_r = None
        self._previous_x_tilde = None

    def _end_window(self, accepted: bool) -> None:
        if accepted:
            self._window += 1
            old = self._tag < self._window - self.reuse
            if np.any(old):
                # the oldest windows are at the back
                self._keep(np.flatnonzero(~old).size)
        else:
            fresh = self._tag == self._window
            if np.any(fresh):
                # this window's columns are at the front: drop them, refactor at next use
                self._V, self._W = self._V[~fresh], self._W[~fresh]
                self._tag = self._tag[~fresh]
                self._stale = True
        self.columns = self._V.shape[0]
        self._previous_r = None
        self._previous_x_tilde = None

    def _keep(self, k: int) -> None:
        """Keep the k newest columns."""
        drop = self._V.shape[0] - k
        self._V, self._W, self._tag = self._V[:k], self._W[:k], self._tag[:k]
        if not self._stale:
            self._qr.pop_back(drop)

    # --------------------------------------------------------------- update
    def _update(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        r = x_tilde - x
        if self._previous_r is None:
            if self.scaling.from_residual(r) or self._stale:
                self._refactor()
        else:
            self._insert(r - self._previous_r, x_tilde - self._previous_x_tilde)
        self._previous_r = r
        self._previous_x_tilde = x_tilde.copy()
        self.columns = self._V.shape[0]
        if self.columns == 0:
            self.last_relaxation = self.initial_omega
            return x + self.initial_omega * r
        self.last_relaxation = None
        alpha = -self._qr.least_squares(r * self.scaling.weights)
        return x_tilde + alpha @ self._W

    def _insert(self, dr: np.ndarray, dx_tilde: np.ndarray) -> None:
        """Put the newest secant pair in front; drop the oldest if full; filter."""
        scaled = dr * self.scaling.weights
        if not np.any(scaled):
            logger.debug("iqn-ils: two passes gave the same residual; no column added")
            return
        if self._stale:
            self._refactor()
        if self._V.shape[0] >= self.max_columns:
            self._keep(self.max_columns - 1)
        self._V = np.concatenate([dr[None], self._V])
        self._W = np.concatenate([dx_tilde[None], self._W])
        self._tag = np.concatenate([[self._window], self._tag])
        self._qr.push_front(scaled)
        self._filter()

    def _refactor(self) -> None:
        """QR of the scaled V from scratch (scales changed or columns discarded), filtered."""
        self._qr.reset((self._V * self.scaling.weights).T)
        self._stale = False
        self._filter()

    def _filter(self) -> None:
        """Drop near-dependent columns, scanning from the newest (column 0)."""
        i = 0
        while i < self._qr.m:
            R = self._qr.R
            pivot = abs(R[i, i])
            own = float(np.linalg.norm(R[: i + 1, i]))  # = ||P v_i||
            if self.filter == "QR1":
                bad = pivot < self.singularity_limit * float(np.linalg.norm(R))
            else:
                bad = pivot < self.singularity_limit * own
            if bad or pivot <= _DEPENDENT * own:
                self._qr.delete(i)
                self._V = np.delete(self._V, i, axis=0)
                self._W = np.delete(self._W, i, axis=0)
                self._tag = np.delete(self._tag, i)
                self.dropped_columns += 1
                self.dropped_columns_total += 1
            else:
                i += 1

    def diagnostics(self) -> dict:
        d = super().diagnostics()
        d["dropped_columns_total"] = self.dropped_columns_total
        return d
