"""The shell's linear solve (linear_solve.py): factors, their precision and their reuse."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from fmus.shell_structure import delta_wing_model
from fmus.shell_structure import linear_solve as ls

DT = 5e-4


@pytest.fixture(scope="module")
def matrices():
    """(Newmark iteration matrix K + 4/dt^2 M, static tangent K) of the wing preloaded by
    20 Pa: well conditioned (about 5e7) and ill conditioned (about 4e8, no mass term)."""
    _, model = delta_wing_model(n_chord_elements=8)
    p = np.full(model.n_nodes, 20.0)
    u = model.static(pressure=p, steps=2)
    return (model.tangent_matrix(u, None, p, mass_coef=4.0 / DT**2),
            model.tangent_matrix(u, None, p))


def _relative_residual(K, lu, b):
    return np.abs(K @ lu.solve(b) - b).max() / np.abs(b).max()


def test_the_double_precision_factor_solves_to_round_off(matrices):
    for K in matrices:
        b = np.cos(np.arange(K.shape[0]))
        assert _relative_residual(K, ls.factorize(K), b) < 1e-9


def test_single_precision_is_used_where_accurate_enough_only(matrices):
    newmark, static = matrices
    b = np.cos(np.arange(newmark.shape[0]))
    lu = ls.factorize(newmark, single=True)
    assert isinstance(lu, ls._SinglePrecisionLU)
    assert lu.solve(b).dtype == np.float64
    assert _relative_residual(newmark, lu, b) < ls.SINGLE_PRECISION_ERROR
    # the static tangent errs by more in float32: the float64 factor instead
    lu = ls.factorize(static, single=True)
    assert not isinstance(lu, ls._SinglePrecisionLU)
    assert _relative_residual(static, lu, b) < 1e-9


def test_a_pattern_is_factored_alike_whether_or_not_its_ordering_is_known(matrices):
    """The first float32 factor of a pattern finds the ordering and is then formed like
    every later one: the same bits in a fresh process as in one that has seen it."""
    newmark, _ = matrices
    b = np.cos(np.arange(newmark.shape[0]))
    ls._ORDERINGS.clear()
    first = ls.factorize(newmark, single=True).solve(b)
    assert len(ls._ORDERINGS) == 1
    again = ls.factorize(newmark, single=True).solve(b)
    np.testing.assert_array_equal(first, again)


def test_orderings_of_at_most_four_patterns_are_kept():
    ls._ORDERINGS.clear()
    for n in range(20, 26):
        K = sp.csc_matrix(sp.diags([-1.0, 4.0, -1.0], [-1, 0, 1], shape=(n, n)))
        ls.factorize(K, single=True)
    assert len(ls._ORDERINGS) == 4


def test_a_failed_symmetric_factor_falls_back_to_pivoting(matrices, monkeypatch):
    newmark, _ = matrices
    splu = ls.spla.splu
    calls = []

    def no_symmetric_mode(K, permc_spec=None, **options):
        calls.append(permc_spec)
        if permc_spec == "MMD_AT_PLUS_A":
            raise RuntimeError("Factor is exactly singular")
        return splu(K, permc_spec=permc_spec, **options)

    monkeypatch.setattr(ls.spla, "splu", no_symmetric_mode)
    lu = ls.factorize(newmark)
    assert calls == ["MMD_AT_PLUS_A", "COLAMD"]
    b = np.cos(np.arange(newmark.shape[0]))
    assert _relative_residual(newmark, lu, b) < 1e-9


def test_the_factor_cache_reuses_by_key_and_drops_the_least_recently_used(matrices):
    newmark, _ = matrices
    cache = ls.FactorCache(size=2)
    built = []

    def matrix():
        built.append(1)
        return newmark

    a = cache.factor("a", matrix, single=False)
    assert cache.factor("a", matrix, single=False) is a and len(built) == 1
    b = cache.factor("b", matrix, single=True)
    cache.factor("a", matrix, single=False)             # "a" used last: "b" goes first
    cache.factor("c", matrix, single=False)
    assert len(cache) == 2 and len(built) == 3
    assert cache.factor("a", matrix, single=False) is a
    assert cache.factor("b", matrix, single=True) is not b and len(built) == 4
    cache.clear()
    assert len(cache) == 0
