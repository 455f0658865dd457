"""The linear solve of the shell's Newton iterations: LU factors and their reuse.

- :func:`factorize` the LU of an iteration matrix: SuperLU's symmetric mode first, a
  pivoting fallback, and with ``single`` a float32 factor where one step of iterative
  refinement finds it accurate enough;
- the fill-reducing ordering of a sparsity pattern found once and kept
  (:class:`_PatternOrdering`), so that every factor of a pattern is formed alike;
- :class:`FactorCache` the last few factors, by the exact arguments their matrices were
  formed at, so that a repeated or restored step reuses (not rebuilds) its matrix.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable, Hashable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


class _SinglePrecisionLU:
    """A float32 SuperLU factor that solves float64 right-hand sides (n,) -> (n,); with
    ``order`` the factor is of the symmetrically permuted K[order][:, order]."""

    def __init__(self, lu, order: np.ndarray | None = None):
        self.lu, self.order = lu, order

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        if self.order is None:
            return self.lu.solve(rhs.astype(np.float32)).astype(np.float64)
        x = np.empty(len(rhs))
        x[self.order] = self.lu.solve(rhs[self.order].astype(np.float32))
        return x


class _PatternOrdering:
    """The fill-reducing ordering of one sparsity pattern, found once.

    SuperLU computes its minimum-degree ordering on A + A^T at every factorization: about
    a sixth of the 12 ms a float32 factor of the paper's wing takes. The iteration matrix
    keeps one pattern for the whole run, so the ordering SuperLU chose the first time is
    kept, K is permuted with it (a gather of its data through a precomputed index) and
    factored in its natural order: the same fill, 2 ms less per factorization.
    """

    def __init__(self, K: sp.csc_matrix, lu) -> None:
        n = K.shape[0]
        self.order = np.argsort(lu.perm_c)
        # where each entry of the permuted matrix comes from in K.data
        tagged = sp.csc_matrix((np.arange(1, K.nnz + 1, dtype=np.float64), K.indices,
                                K.indptr), shape=(n, n))
        permuted = tagged[self.order][:, self.order].tocsc()
        permuted.sort_indices()
        self.indices, self.indptr = permuted.indices, permuted.indptr
        self.source = permuted.data.astype(np.int64) - 1

    def permute(self, K: sp.csc_matrix) -> sp.csc_matrix:
        n = K.shape[0]
        return sp.csc_matrix((K.data[self.source].astype(np.float32), self.indices,
                              self.indptr), shape=(n, n))


#: orderings of the patterns seen (a model's iteration matrices share one): key -> ordering
_ORDERINGS: OrderedDict = OrderedDict()


def _pattern_key(K: sp.csc_matrix) -> tuple:
    return (K.shape, K.nnz, hash(K.indptr.tobytes()), hash(K.indices.tobytes()))


#: largest relative error (max norm) of a single-precision solve, estimated by one step of
#: iterative refinement, for which the float32 factor is kept
SINGLE_PRECISION_ERROR = 1e-4


def _single_precision_factor(K: sp.csc_matrix) -> _SinglePrecisionLU | None:
    """Float32 LU of K (symmetric mode), or None where it is too inaccurate or fails."""
    probe = np.cos(0.7 * np.arange(K.shape[0])) + 1.5     # deterministic, of one sign
    options = dict(diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    key = _pattern_key(K) if K.has_sorted_indices else None
    ordering = _ORDERINGS.get(key) if key is not None else None
    try:
        if ordering is None:
            lu = _SinglePrecisionLU(spla.splu(K.astype(np.float32),
                                              permc_spec="MMD_AT_PLUS_A", **options))
            if key is not None:
                # the first factor of a pattern only finds its ordering: every factor is
                # then formed alike, so a step gives the same bits whether or not the
                # process has factored this pattern before (a resumed run repeats)
                ordering = _ORDERINGS[key] = _PatternOrdering(K, lu.lu)
                while len(_ORDERINGS) > 4:
                    _ORDERINGS.popitem(last=False)
        if ordering is not None:
            lu = _SinglePrecisionLU(spla.splu(ordering.permute(K), permc_spec="NATURAL",
                                              **options), ordering.order)
    except RuntimeError:
        return None
    x = lu.solve(probe)
    error = np.abs(lu.solve(probe - K @ x)).max() / np.abs(x).max()
    return lu if np.isfinite(error) and error < SINGLE_PRECISION_ERROR else None


#: largest error of the symmetric-mode factor's solve of a probe of ones (K x = 1) that
#: is taken for round-off rather than a breakdown of its diagonal pivots
SYMMETRIC_MODE_ERROR = 1e-6


def factorize(K: sp.csc_matrix, single: bool = False):
    """LU of an iteration matrix; with ``single``, in single precision where that is
    accurate enough.

    The Newmark iteration matrix is symmetric up to the small follower-load and
    geometric asymmetries and has a strong diagonal, so SuperLU's symmetric mode (minimum
    degree on A + A^T, diagonal pivots) is tried first: about half the fill of the default
    COLAMD ordering and a 40 % faster solve on the wing. A factor that breaks down
    (its solve of a probe errs by more than SYMMETRIC_MODE_ERROR, or SuperLU fails)
    falls back to the default, pivoting factorization. That bound catches a failed
    diagonal pivot, not round-off: on the static tangent of the wing at 4 deg and 25 m/s
    (no mass term, condition number of order 1e9) the symmetric factor errs by 4.5e-8
    and the pivoting one by 9.0e-8, with 70 % more fill (a bound of 1e-8 used to reject
    the better factor there).

    The factor only drives the modified Newton iteration (convergence is judged on the
    float64 residual), and a stale matrix already errs by far more than single precision
    does on a well-conditioned Newmark matrix (K + 4/dt^2 M). So with ``single`` the float32
    factor, about 40 % cheaper to form and 25 % cheaper to apply (half the memory
    traffic), is used where one step of iterative refinement estimates its solve error
    below SINGLE_PRECISION_ERROR; otherwise (ill-conditioned matrices, e.g. a long dt)
    float64. Not for a linear theory, whose exact matrix ends a step in one solve.
    """
    if single:
        lu = _single_precision_factor(K)
        if lu is not None:
            return lu
    try:
        lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options=dict(SymmetricMode=True))
        probe = np.ones(K.shape[0])
        error = np.abs(K @ lu.solve(probe) - probe).max()
        if np.isfinite(error) and error < SYMMETRIC_MODE_ERROR:
            return lu
    except RuntimeError:
        pass
    return spla.splu(K, permc_spec="COLAMD")


class FactorCache:
    """The LU factors of the last ``size`` matrices, by a key naming exactly what each was
    formed from (the time integration keys an iteration matrix by the bytes of u, v, p
    and dt); the least recently used is dropped first."""

    def __init__(self, size: int = 4) -> None:
        self.size = size
        self._factors: OrderedDict = OrderedDict()

    def factor(self, key: Hashable, matrix: Callable[[], sp.csc_matrix], single: bool):
        """The factor stored under ``key``, else :func:`factorize` of ``matrix()`` (called
        only then), stored under ``key``."""
        lu = self._factors.get(key)
        if lu is not None:
            self._factors.move_to_end(key)
            return lu
        lu = factorize(matrix(), single=single)
        self._factors[key] = lu
        while len(self._factors) > self.size:
            self._factors.popitem(last=False)
        return lu

    def clear(self) -> None:
        """Forget every factor (the model's supports changed, or a fresh process)."""
        self._factors.clear()

    def __len__(self) -> int:
        return len(self._factors)
