"""Sparse assembly with indices computed once.

Global dofs are node-major, six per node: [ux, uy, uz, rx, ry, rz]. Matrices are assembled
directly into the reduced (free-dof) CSC pattern, so each assembly is one ``np.bincount``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")


def element_dofs(elements: np.ndarray) -> np.ndarray:
    """(n_el, 4) node ids -> (n_el, 24) global dof ids, node-major."""
    return (6 * elements[:, :, None] + np.arange(6)).reshape(len(elements), 24)


class ReducedAssembler:
    """Assembles element vectors (n_el, 24) and matrices (n_el, 24, 24) on the free dofs.

    free: (n_dof,) bool. The CSC pattern holds every element entry between free dofs plus
    the full diagonal, so diagonal terms (mass, springs, shifts) can be added in place.
    """

    def __init__(self, elements: np.ndarray, n_nodes: int, free: np.ndarray):
        self.n_dof = 6 * n_nodes
        self.free = np.asarray(free, bool)
        self.free_ids = np.flatnonzero(self.free)
        self.n_free = len(self.free_ids)
        self.edofs = element_dofs(elements)
        self._translation_dofs = self.edofs.reshape(-1, 4, 6)[:, :, :3].ravel()
        reduced = -np.ones(self.n_dof, dtype=np.int64)
        reduced[self.free_ids] = np.arange(self.n_free)
        er = reduced[self.edofs]                                  # (n_el, 24)
        rows = np.broadcast_to(er[:, :, None], er.shape + (24,)).ravel()
        cols = np.broadcast_to(er[:, None, :], er.shape + (24,)).ravel()
        self._entry_mask = (rows >= 0) & (cols >= 0)
        rows, cols = rows[self._entry_mask], cols[self._entry_mask]
        diag = np.arange(self.n_free)
        all_rows = np.concatenate([rows, diag])
        all_cols = np.concatenate([cols, diag])
        # CSC order: by column, then row; unique (col, row) pairs give the pattern
        key = all_cols * self.n_free + all_rows
        unique_keys, position = np.unique(key, return_inverse=True)
        self.nnz = len(unique_keys)
        self._position = position[: len(rows)]
        self._diag_position = position[len(rows):]
        # element entry (flat index into (n_el, 24, 24)) -> pattern slot, as a 0/1 matrix:
        # one sparse product sums all element matrices into the CSC data
        self._scatter = sp.csr_matrix(
            (np.ones(len(rows)), (self._position, np.flatnonzero(self._entry_mask))),
            shape=(self.nnz, self._entry_mask.size))
        self.indices = (unique_keys % self.n_free).astype(np.int32)
        counts = np.bincount(unique_keys // self.n_free, minlength=self.n_free)
        self.indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)

    def vector(self, fe: np.ndarray) -> np.ndarray:
        """Element vectors (n_el, 24) -> full global vector (n_dof,)."""
        return np.bincount(self.edofs.ravel(), weights=fe.ravel(), minlength=self.n_dof)

    def translation_vector(self, fe: np.ndarray) -> np.ndarray:
        """Element nodal forces (n_el, 4, 3), translations only -> full global vector."""
        return np.bincount(self._translation_dofs, weights=fe.ravel(), minlength=self.n_dof)

    def matrix(self, ke: np.ndarray, diagonal: np.ndarray | None = None) -> sp.csc_matrix:
        """Element matrices (n_el, 24, 24) (+ full-length diagonal) -> reduced CSC matrix."""
        data = self._scatter @ ke.reshape(-1)
        if diagonal is not None:
            data[self._diag_position] += diagonal[self.free_ids]
        return sp.csc_matrix((data, self.indices, self.indptr),
                             shape=(self.n_free, self.n_free))
