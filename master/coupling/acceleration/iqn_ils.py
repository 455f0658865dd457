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
updated, not recomputed, when a column enters (at the front) or leaves, by Givens rotations
(``scipy.linalg.qr_insert`` / ``qr_delete``): O(n m) work and memory per update.
"""

from __future__ import annotations

import logging
import math
from typing import Mapping

import numpy as np
from scipy.linalg import qr_delete, qr_insert, solve_triangular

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
        """Insert column v (n,) before column 0 (Givens update, O(n m))."""
        if self.m >= self.n:
            raise AccelerationError(f"cannot hold more than n = {self.n} columns")
        if self.m == 0:
            self.reset(v[:, None])
            return
        try:
            self.Q, self.R = qr_insert(self.Q, self.R, v, 0, which="col", rcond=_DEPENDENT,
                                       check_finite=False)
        except np.linalg.LinAlgError:
            self._push_front_dependent(v)

    def _push_front_dependent(self, v: np.ndarray) -> None:
        """Insert a column lying in span(Q): extend Q by any unit vector orthogonal to it.

        [v, V] = [Q, q] H with H = [[c, R], [0, 0]], c = Q^T v; re-triangularizing H leaves
        a zero pivot that the filter removes.
        """
        Q, R, m = self.Q, self.R, self.m
        c = Q.T @ v
        c += Q.T @ (v - Q @ c)  # second Gram-Schmidt pass
        H = np.zeros((m + 1, m + 1))
        H[:m, 0] = c
        H[:m, 1:] = R
        Qs, Rs = np.linalg.qr(H)
        q = self._orthogonal_unit_vector()
        self.Q = Q @ Qs[:m] + np.outer(q, Qs[m])
        self.R = Rs

    def delete(self, j: int) -> None:
        """Remove column j (Givens update, O(n m))."""
        if self.m == 1:
            self.clear()
            return
        Q, R = qr_delete(self.Q, self.R, j, 1, which="col", check_finite=False)
        # a square Q is taken as a full factorization: R comes back (n, n-1); keep it thin
        self.Q, self.R = Q[:, : self.m - 1], R[: self.m - 1]

    def pop_back(self, k: int) -> None:
        """Remove the last k columns (the leading block of a QR is the QR of the block)."""
        keep = self.m - k
        self.Q = self.Q[:, :keep]
        self.R = self.R[:keep, :keep]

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
    scaling : ``"residual"`` (default; each field scaled by the RMS of its residual at a
        window's first pass, refreshed when the ratios between fields move by more than
        ``FieldScaling.REFRESH_RATIO``), ``"none"``, or ``{field: typical magnitude}``.

    Diagnostics: ``columns`` (in use at the last update), ``dropped_columns`` (dropped by
    the filter in the current window), ``last_relaxation`` (``initial_omega`` for a
    relaxation pass, None for a quasi-Newton pass).
    """

    method = "iqn-ils"
    FILTERS = ("QR1", "QR2")

    def __init__(self, fields: Fields, initial_omega: float = 0.5, reuse: int = 8,
                 max_columns: int = 40, filter: str = "QR2",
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
    # Columns live in fixed rows ("slots") of preallocated (max_columns, n) buffers; the
    # order newest-first is the slot list, so that inserting or dropping a column never
    # moves the (n,) rows.
    def _reset(self) -> None:
        n, cap = self.size, self.max_columns
        self._V_rows = np.zeros((cap, n))  # residual differences, unscaled
        self._W_rows = np.zeros((cap, n))  # x_tilde differences
        self._tag_of_row = np.zeros(cap, dtype=int)  # accepted-window index of each row
        self._slots = np.zeros(0, dtype=np.intp)  # rows in use, newest first
        self._coefficients = np.zeros(cap)
        self._qr = ColumnQR(n)
        self._window = 0  # index of the current window = accepted windows so far
        self._stale = False  # QR no longer matches the scaled columns
        self._previous_r: np.ndarray | None = None
        self._previous_x_tilde: np.ndarray | None = None
        self.scaling.reset()
        self._scales_at_start = self.scaling.save()
        self.dropped_columns_total = 0

    @property
    def V(self) -> np.ndarray:
        """(m, n) copy: row j is column j of V (residual differences), newest first."""
        return self._V_rows[self._slots]

    @property
    def W(self) -> np.ndarray:
        """(m, n) copy: row j is column j of W (x_tilde differences), newest first."""
        return self._W_rows[self._slots]

    @property
    def column_windows(self) -> np.ndarray:
        """(m,) index of the accepted window each column comes from (0 = first)."""
        return self._tag_of_row[self._slots]

    def _start_window(self) -> None:
        self._previous_r = None
        self._previous_x_tilde = None
        self._scales_at_start = self.scaling.save()

    def _end_window(self, accepted: bool) -> None:
        if not accepted and self.scaling.restore(self._scales_at_start):
            self._stale = True
        if accepted:
            self._window += 1
            old = self.column_windows < self._window - self.reuse
            if np.any(old):
                # the oldest windows are at the back
                self._keep(int(np.count_nonzero(~old)))
        else:
            fresh = self.column_windows == self._window
            if np.any(fresh):
                # this window's columns are at the front: drop them, refactor at next use
                self._slots = self._slots[~fresh]
                self._stale = True
        self.columns = self._slots.size
        self._previous_r = None
        self._previous_x_tilde = None

    def _keep(self, k: int) -> None:
        """Keep the k newest columns."""
        drop = self._slots.size - k
        self._slots = self._slots[:k]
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
        self.columns = self._slots.size
        if self.columns == 0:
            self.last_relaxation = self.initial_omega
            return x + self.initial_omega * r
        self.last_relaxation = None
        alpha = self._qr.least_squares(r * self.scaling.weights)
        # x_tilde + W alpha with alpha = -argmin; unused rows get a zero coefficient
        c = self._coefficients
        c[:] = 0.0
        c[self._slots] = -alpha
        return x_tilde + c @ self._W_rows

    def _insert(self, dr: np.ndarray, dx_tilde: np.ndarray) -> None:
        """Put the newest secant pair in front; drop the oldest if full; filter."""
        scaled = dr * self.scaling.weights
        if not np.any(scaled):
            logger.debug("iqn-ils: two passes gave the same residual; no column added")
            return
        if self._stale:
            self._refactor()
        if self._slots.size >= self.max_columns:
            self._keep(self.max_columns - 1)
        used = np.zeros(self.max_columns, dtype=bool)
        used[self._slots] = True
        row = int(np.argmin(used))
        self._V_rows[row] = dr
        self._W_rows[row] = dx_tilde
        self._tag_of_row[row] = self._window
        self._slots = np.concatenate([[row], self._slots])
        self._qr.push_front(scaled)
        self._filter()

    def _refactor(self) -> None:
        """QR of the scaled V from scratch (scales changed or columns discarded), filtered."""
        self._qr.reset((self.V * self.scaling.weights).T)
        self._stale = False
        self._filter()

    def _filter(self) -> None:
        """Drop near-dependent columns, the first (newest) offending one at a time."""
        while self._qr.m:
            R = self._qr.R
            pivot = np.abs(np.diag(R))
            own = np.sqrt(np.einsum("ij,ij->j", R, R))  # ||P v_i||
            if self.filter == "QR1":
                limit = self.singularity_limit * math.sqrt(float(np.dot(own, own)))
            else:
                limit = self.singularity_limit * own
            bad = (pivot < limit) | (pivot <= _DEPENDENT * own)
            if not np.any(bad):
                return
            # deleting column i leaves columns < i untouched: rescanning is exact
            i = int(np.argmax(bad))
            self._qr.delete(i)
            self._slots = np.delete(self._slots, i)
            self.dropped_columns += 1
            self.dropped_columns_total += 1

    def diagnostics(self) -> dict:
        d = super().diagnostics()
        d["dropped_columns_total"] = self.dropped_columns_total
        return d
