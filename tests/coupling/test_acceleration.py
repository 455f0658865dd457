"""Interface-update schemes against stand-in participants with known answers.

The linear stand-in: an "aero" solver maps the structure's outputs x = [u_z (m), v_z (m/s)]
to loads p = Ka x + pa (Pa), a "structure" maps the loads back, x_tilde = Ks p + bs. One
Gauss-Seidel pass is x_tilde = A x + b with A = Ks Ka, whose spectrum is chosen; the exact
monolithic solution is x* = (I - A)^-1 b. For a pass converged to a per-field relative
residual tol, x_tilde - x* = A (A - I)^-1 r exactly, which bounds the error (see
``error_bound``). The nonlinear stand-in adds a cubic spring to the structure and is
checked against a monolithic Newton solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from master.coupling.acceleration import (IQNILS, AccelerationError, AccelerationUsageError,
                                 AitkenRelaxation, ConstantRelaxation, field_slices,
                                 make_accelerator, method_options)
from master.coupling.acceleration.iqn_ils import ColumnQR
from master.coupling.convergence import ConvergenceTest, FieldMeasure

N_NODE = 20  # entries per field in the linear stand-in
UNIT = {"uz": 1e-3, "vz": 5.0}  # typical magnitudes: m, m/s
LOAD_UNIT = 2e2  # Pa


# ------------------------------------------------------------------ stand-ins
@dataclass
class LinearStandIn:
    """x_tilde = Ks (Ka x + pa) + bs; Ka: (n_p, n), Ks: (n, n_p)."""

    Ka: np.ndarray
    Ks: np.ndarray
    pa: np.ndarray
    bs: np.ndarray
    n: int  # entries per field

    def aero(self, x):
        return self.Ka @ x + self.pa

    def structure(self, p):
        return self.Ks @ p + self.bs

    def __call__(self, x):
        return self.structure(self.aero(x))

    @property
    def A(self):
        return self.Ks @ self.Ka

    @property
    def b(self):
        return self.Ks @ self.pa + self.bs

    def exact(self):
        return np.linalg.solve(np.eye(2 * self.n) - self.A, self.b)

    @property
    def fields(self):
        return field_slices([("uz", self.n), ("vz", self.n)])

    @property
    def units(self):
        return np.repeat([UNIT["uz"], UNIT["vz"]], self.n)


def linear_stand_in(eigenvalues, n=N_NODE, seed=0) -> LinearStandIn:
    """A = D Q_m diag(eigenvalues) Q_m^T D^-1 (rank m = len(eigenvalues)), D the units.

    The aero has m load modes: Ka = P diag(lam) Q_m^T D^-1, Ks = D Q_m P^-1, so A has the
    given eigenvalues plus 2n - m zeros, and both fields are mixed by the random Q.
    """
    rng = np.random.default_rng(seed)
    lam = np.asarray(eigenvalues, dtype=float)
    m = lam.size
    D = np.repeat([UNIT["uz"], UNIT["vz"]], n)
    Q, _ = np.linalg.qr(rng.standard_normal((2 * n, 2 * n)))
    Qm = Q[:, :m]
    Ka = LOAD_UNIT * lam[:, None] * Qm.T / D[None, :]
    Ks = D[:, None] * Qm / LOAD_UNIT
    return LinearStandIn(Ka, Ks, LOAD_UNIT * rng.standard_normal(m),
                         D * rng.standard_normal(2 * n), n)


DIVERGENT = np.linspace(-1.8, 0.5, 2 * N_NODE)  # spectral radius 1.8: plain GS diverges
CONTRACTING = np.linspace(-0.6, 0.6, 2 * N_NODE)  # spectral radius 0.6: plain GS converges


def residual_test(n_fields_tol, max_iterations=400):
    return ConvergenceTest([FieldMeasure("uz", n_fields_tol, kind="residual"),
                            FieldMeasure("vz", n_fields_tol, kind="residual")],
                           min_iterations=1, max_iterations=max_iterations)


def run_window(acc, passes, x0, n, tol=1e-10, max_iterations=400):
    """One coupled window as the coupling loop runs it; (x_tilde, passes, status)."""
    test = residual_test(tol, max_iterations)
    acc.start_window()
    test.start_window()
    x = x0.copy()
    while True:
        x_tilde = passes(x)
        report = test.check({"uz": x_tilde[:n], "vz": x_tilde[n:]},
                            inputs={"uz": x[:n], "vz": x[n:]})
        x_next = acc.update(x, x_tilde)
        if report.status != "continue":
            acc.end_window(accepted=report.converged)
            return x_tilde, report.iteration, report.status
        x = x_next


def error_bound(J, x_tilde, units, tol):
    """Bound on ||D^-1 (x_tilde - x*)|| for a pass with per-field RMS residual <= tol RMS.

    x_tilde - x* = J (J - I)^-1 r for a linear pass of Jacobian J, and the per-field
    test gives ||D^-1 r|| <= tol ||D^-1 x_tilde|| when D is constant on each field.
    """
    n = J.shape[0]
    M = (J @ np.linalg.inv(J - np.eye(n))) * units[None, :] / units[:, None]
    return np.linalg.norm(M, 2) * tol * np.linalg.norm(x_tilde / units)


SCHEMES = {
    "constant": dict(method="constant", relaxation=0.6),
    "aitken": dict(method="aitken"),
    "iqn-ils": dict(method="iqn-ils"),
}


def build(scheme, fields, **extra):
    options = dict(SCHEMES[scheme])
    method = options.pop("method")
    options.update(extra)
    return make_accelerator(method, fields, **options)


# ------------------------------------------------------------------ the linear problem
def test_plain_gauss_seidel_diverges_on_the_divergent_stand_in():
    problem = linear_stand_in(DIVERGENT)
    assert max(abs(np.linalg.eigvals(problem.A))) == pytest.approx(1.8, rel=1e-9)
    acc = ConstantRelaxation(problem.fields, relaxation=1.0)
    _, passes, status = run_window(acc, problem, np.zeros(2 * N_NODE), N_NODE,
                                   max_iterations=60)
    assert status == "give_up"


@pytest.mark.parametrize("spectrum", ["divergent", "contracting"])
@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_each_scheme_reaches_the_monolithic_solution(scheme, spectrum):
    tol = 1e-10
    problem = linear_stand_in(DIVERGENT if spectrum == "divergent" else CONTRACTING)
    acc = build(scheme, problem.fields)
    x_tilde, passes, status = run_window(acc, problem, np.zeros(2 * N_NODE), N_NODE, tol)
    assert status == "converged"
    error = np.linalg.norm((x_tilde - problem.exact()) / problem.units)
    assert error <= error_bound(problem.A, x_tilde, problem.units, tol) * (1 + 1e-6)
    assert error <= 2 * tol * np.linalg.norm(x_tilde / problem.units)  # bound is O(tol)


def test_iqn_ils_needs_fewer_passes_than_constant_and_aitken():
    problem = linear_stand_in(DIVERGENT)
    counts = {}
    for scheme in SCHEMES:
        _, counts[scheme], status = run_window(build(scheme, problem.fields), problem,
                                               np.zeros(2 * N_NODE), N_NODE)
        assert status == "converged"
    assert counts["iqn-ils"] < counts["aitken"] < counts["constant"], counts
    # constant relaxation at its optimum rate 1 - 0.3 = 0.7 needs ~ log(1e-10)/log(0.7)
    assert counts["constant"] >= 50
    assert counts["iqn-ils"] <= 30  # 26 measured; GMRES-like rate for condition ~5.6


@pytest.mark.parametrize("rank", [1, 2, 4, 8])
def test_iqn_ils_solves_a_rank_m_problem_in_m_plus_one_quasi_newton_steps(rank):
    """Passes: x0, the relaxed x1, then m+1 quasi-Newton iterates; the last one is exact.

    For x_tilde = A x + b the next residual is r_{k+1} = A (r_k + V alpha), and the
    minimised r_k + V alpha is the minimal residual of (I - A) y = b over x_0 plus the
    Krylov space the steps span (GMRES's residual); it vanishes once that space has
    dimension m + 1, the degree of the minimal polynomial of I - A. The limit 1e-8 keeps
    the filter out of the way; the default 1e-2 can cost one pass more.
    """
    problem = linear_stand_in(np.linspace(-1.8, -0.3, rank), seed=rank)
    acc = IQNILS(problem.fields, singularity_limit=1e-8)
    x_tilde, passes, status = run_window(acc, problem, np.zeros(2 * N_NODE), N_NODE, 1e-12)
    assert status == "converged"
    assert passes == rank + 3
    error = np.linalg.norm((x_tilde - problem.exact()) / problem.units)
    assert error <= 1e-12 * np.linalg.norm(x_tilde / problem.units)


def test_scalar_secant_steps_are_exact():
    """x_tilde = lam x + b in one entry: one secant column gives the root exactly."""
    fields = [("u", slice(0, 1))]
    lam, b = -3.0, 2.0
    root = b / (1 - lam)
    for acc in (IQNILS(fields), AitkenRelaxation(fields, max_omega=10.0)):
        acc.start_window()
        x = np.array([0.0])
        x = acc.update(x, lam * x + b)       # relaxation 0.5
        x = acc.update(x, lam * x + b)       # secant
        assert x[0] == pytest.approx(root, rel=1e-14)


@pytest.mark.parametrize("lam,omega", [(3.0, -0.5), (-4.0, 0.2), (0.25, 4.0 / 3.0)])
def test_aitken_finds_the_optimal_factor_with_its_sign(lam, omega):
    """For a scalar pass of slope lam, Aitken's factor is 1/(1 - lam), negative for lam > 1."""
    fields = [("u", slice(0, 1))]
    acc = AitkenRelaxation(fields, max_omega=2.0)
    acc.start_window()
    x = np.array([1.0])
    x = acc.update(x, lam * x + 1.0)
    x = acc.update(x, lam * x + 1.0)
    assert acc.last_relaxation == pytest.approx(omega, rel=1e-13)
    assert x[0] == pytest.approx(1.0 / (1.0 - lam), rel=1e-13)


def test_aitken_bound_clips_the_magnitude_and_keeps_the_sign():
    fields = [("u", slice(0, 1))]
    for lam, expected in [(0.9, 2.0), (1.2, -2.0)]:  # unbounded: 10 and -5
        acc = AitkenRelaxation(fields, max_omega=2.0)
        acc.start_window()
        x = np.array([1.0])
        x = acc.update(x, lam * x + 1.0)
        acc.update(x, lam * x + 1.0)
        assert acc.last_relaxation == expected


def test_aitken_keeps_its_factor_when_two_residuals_are_equal():
    fields = [("u", slice(0, 2))]
    acc = AitkenRelaxation(fields, initial_omega=0.3)
    acc.start_window()
    x, xt = np.array([0.0, 1.0]), np.array([1.0, 1.0])
    acc.update(x, xt)
    x2 = acc.update(x + 5.0, xt + 5.0)  # same residual: dr = 0
    assert acc.last_relaxation == 0.3
    np.testing.assert_array_equal(x2, x + 5.0 + 0.3 * (xt - x))


def test_aitken_starts_a_window_from_the_last_accepted_factor_bounded_by_the_initial():
    problem = linear_stand_in(DIVERGENT)
    acc = AitkenRelaxation(problem.fields, initial_omega=0.9)
    run_window(acc, problem, np.zeros(2 * N_NODE), N_NODE)
    w = acc.last_relaxation
    acc.start_window()
    acc.update(np.zeros(2 * N_NODE), problem(np.zeros(2 * N_NODE)))
    assert acc.last_relaxation == math.copysign(min(0.9, abs(w)), w)


# ------------------------------------------------------------------ reuse across windows
def window_sequence(acc, problem, n_windows=12, drift=0.02, seed=5):
    """Windows with slowly changing b, each started from the last solution; passes."""
    rng = np.random.default_rng(seed)
    db = problem.units * rng.standard_normal(2 * problem.n) * drift
    x0 = np.zeros(2 * problem.n)
    counts = []
    for j in range(n_windows):
        step = LinearStandIn(problem.Ka, problem.Ks, problem.pa, problem.bs + j * db,
                             problem.n)
        x_tilde, passes, status = run_window(acc, step, x0, problem.n, 1e-10)
        assert status == "converged"
        error = np.linalg.norm((x_tilde - step.exact()) / step.units)
        assert error <= error_bound(step.A, x_tilde, step.units, 1e-10) * (1 + 1e-6)
        counts.append(passes)
        x0 = x_tilde
    return counts


def test_reuse_of_past_windows_reduces_the_passes():
    problem = linear_stand_in(DIVERGENT)
    no_reuse = window_sequence(IQNILS(problem.fields, reuse=0, max_columns=40), problem)
    reuse = window_sequence(IQNILS(problem.fields, reuse=8, max_columns=40), problem)
    assert sum(reuse) < 0.6 * sum(no_reuse), (reuse, no_reuse)
    assert max(reuse[6:]) < min(no_reuse[6:])


def test_columns_never_exceed_max_columns_and_old_windows_leave():
    problem = linear_stand_in(DIVERGENT)
    acc = IQNILS(problem.fields, reuse=2, max_columns=7)
    rng = np.random.default_rng(0)
    x0 = np.zeros(2 * N_NODE)
    for j in range(5):
        acc.start_window()
        x = x0 + problem.units * rng.standard_normal(2 * N_NODE) * 0.1
        for k in range(6):
            x = acc.update(x, problem(x))
            assert acc.columns <= 7
        acc.end_window(accepted=True)
        assert np.all(acc.column_windows >= acc._window - 2)
    acc = IQNILS(problem.fields, reuse=0)
    run_window(acc, problem, x0, N_NODE)
    assert acc.columns == 0


# ------------------------------------------------------------------ QR and its filter
def assert_valid_qr(acc):
    """Q orthonormal, R upper triangular, Q R = the kept scaled columns of V."""
    qr = acc._qr
    m = qr.m
    assert acc.V.shape[0] == acc.W.shape[0] == acc.column_windows.size == m
    np.testing.assert_allclose(qr.Q.T @ qr.Q, np.eye(m), atol=1e-13)
    np.testing.assert_array_equal(np.tril(qr.R, -1), 0.0)
    scaled = (acc.V * acc.scaling.weights).T
    np.testing.assert_allclose(qr.Q @ qr.R, scaled, rtol=0, atol=1e-12 * np.abs(scaled).max())


def feed_residuals(acc, residuals, x_tildes=None):
    """Passes with x = 0 and x_tilde = r_k (so that V = W = residual differences)."""
    acc.start_window()
    out = None
    for k, r in enumerate(residuals):
        out = acc.update(np.zeros_like(r), r if x_tildes is None else x_tildes[k])
    return out


@pytest.mark.parametrize("filter_, limit", [("QR1", 1e-6), ("QR2", 1e-2), ("QR2", 1e-8)])
def test_filter_drops_exactly_dependent_columns(filter_, limit):
    n = 6
    fields = [("a", slice(0, 3)), ("b", slice(3, 6))]
    e = np.eye(n)
    r0 = np.full(n, 0.25)
    # differences e0, e1, then e0 + e1: the third column makes the oldest one dependent
    residuals = [r0, r0 + e[0], r0 + e[0] + e[1], r0 + 2 * e[0] + 2 * e[1]]
    acc = IQNILS(fields, filter=filter_, singularity_limit=limit, scaling="none")
    feed_residuals(acc, residuals)
    assert acc.dropped_columns == 1
    assert acc.columns == 2
    assert_valid_qr(acc)
    # newest first: e0 + e1 and e1 are kept; the oldest, e0 = (e0 + e1) - e1, left
    np.testing.assert_array_equal(acc.V[0], e[0] + e[1])
    np.testing.assert_array_equal(acc.V[1], e[1])


def test_filter_keeps_independent_columns_and_drops_a_repeat():
    n = 8
    fields = [("a", slice(0, n))]
    rng = np.random.default_rng(3)
    steps = rng.standard_normal((5, n))
    residuals = np.cumsum(np.vstack([np.zeros(n), steps]), axis=0)
    acc = IQNILS(fields, scaling="none")
    feed_residuals(acc, list(residuals))
    assert acc.dropped_columns == 0 and acc.columns == 5
    assert_valid_qr(acc)
    acc.update(np.zeros(n), residuals[-1] + steps[2])  # the same difference again
    assert acc.dropped_columns == 1 and acc.columns == 5
    assert_valid_qr(acc)


def test_filter_drops_a_near_dependent_column_only_above_the_limit():
    n = 5
    fields = [("a", slice(0, n))]
    e = np.eye(n)
    residuals = [np.zeros(n), e[0], e[0] + e[0] + 1e-4 * e[1]]  # differences e0, e0+1e-4 e1
    for limit, dropped in [(1e-2, 1), (1e-6, 0)]:
        acc = IQNILS(fields, singularity_limit=limit, scaling="none")
        feed_residuals(acc, residuals)
        assert acc.dropped_columns == dropped


def test_newest_of_two_equal_columns_is_used():
    """Same residual difference twice with different x_tilde differences: the newer wins."""
    n = 4
    fields = [("a", slice(0, n))]
    e = np.eye(n)
    r = [np.zeros(n), e[0], 2 * e[0]]
    xt = [np.zeros(n), e[1], e[1] + e[2]]  # W columns e1 (old), e2 (new)
    acc = IQNILS(fields, scaling="none")
    acc.start_window()
    for rk, xk in zip(r, xt):
        x_next = acc.update(xk - rk, xk)
    assert acc.columns == 1 and acc.dropped_columns == 1
    # alpha = argmin ||e0 alpha + 2 e0|| = -2; x_next = x_tilde + alpha * e2
    np.testing.assert_allclose(x_next, xt[2] - 2 * e[2], atol=1e-15)


@pytest.mark.parametrize("n,inserts", [(50, 25), (6, 14)])
def test_column_qr_updates_match_a_factorization_from_scratch(n, inserts):
    """Insertions at the front, deletions anywhere and at the back, up to m = n columns."""
    rng = np.random.default_rng(11)
    qr = ColumnQR(n)
    columns = []
    for k in range(inserts):
        if len(columns) == n:
            qr.delete(n // 2)
            columns.pop(n // 2)
        v = rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 3)
        qr.push_front(v)
        columns.insert(0, v)
        if k % 4 == 3:
            j = int(rng.integers(0, len(columns)))
            qr.delete(j)
            columns.pop(j)
        if k % 7 == 6:
            qr.pop_back(2)
            del columns[-2:]
        V = np.array(columns).T
        np.testing.assert_allclose(qr.Q.T @ qr.Q, np.eye(qr.m), atol=1e-13)
        np.testing.assert_array_equal(np.tril(qr.R, -1), 0.0)
        np.testing.assert_allclose(qr.Q @ qr.R, V, rtol=1e-12, atol=1e-12 * np.abs(V).max())
        _, R_ref = np.linalg.qr(V)
        np.testing.assert_allclose(np.abs(np.diag(qr.R)), np.abs(np.diag(R_ref)), rtol=1e-9)


# ------------------------------------------------------------------ windows
def test_rejected_window_leaves_no_trace():
    """Accepted w1, rejected w2, then w3 == accepted w1, then w3 (to round-off)."""
    problem = linear_stand_in(DIVERGENT)
    rng = np.random.default_rng(2)
    starts = [problem.units * rng.standard_normal(2 * N_NODE) for _ in range(3)]
    with_reject = IQNILS(problem.fields)
    clean = IQNILS(problem.fields)
    for acc in (with_reject, clean):
        run_window(acc, problem, starts[0], N_NODE)
    kept = with_reject.columns
    assert kept > 0
    scales = with_reject.scaling.scales
    with_reject.start_window()
    x = starts[1] * np.repeat([1.0, 1e3], N_NODE)  # v_z far off: its scale is refreshed
    for _ in range(4):
        x = with_reject.update(x, problem(x))
    assert with_reject.columns > kept
    assert with_reject.scaling.scales != scales
    with_reject.end_window(accepted=False)
    assert with_reject.columns == kept
    assert with_reject.scaling.scales == scales
    for acc in (with_reject, clean):
        acc.start_window()
    x = starts[2]
    for _ in range(5):
        a = with_reject.update(x, problem(x))
        b = clean.update(x, problem(x))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * np.abs(b).max())
        x = b
    assert_valid_qr(with_reject)


def test_rejected_first_window_restarts_with_constant_relaxation():
    problem = linear_stand_in(DIVERGENT)
    acc = IQNILS(problem.fields, initial_omega=0.4)
    x = np.zeros(2 * N_NODE)
    acc.start_window()
    for _ in range(3):
        x = acc.update(x, problem(x))
    acc.end_window(accepted=False)
    assert acc.columns == 0
    acc.start_window()
    x0 = problem.units.copy()
    x1 = acc.update(x0, problem(x0))
    assert acc.last_relaxation == 0.4
    np.testing.assert_allclose(x1, x0 + 0.4 * (problem(x0) - x0), rtol=1e-15)


def test_rejected_window_does_not_move_the_aitken_start_factor():
    problem = linear_stand_in(DIVERGENT)
    acc = AitkenRelaxation(problem.fields, initial_omega=0.9)
    run_window(acc, problem, np.zeros(2 * N_NODE), N_NODE)
    w = acc._omega_accepted
    acc.start_window()
    x = problem.units.copy()
    for _ in range(5):
        x = acc.update(x, problem(x))
    acc.end_window(accepted=False)
    assert acc._omega_accepted == w


def test_reset_forgets_everything():
    problem = linear_stand_in(DIVERGENT)
    acc = IQNILS(problem.fields)
    run_window(acc, problem, np.zeros(2 * N_NODE), N_NODE)
    acc.reset()
    fresh = IQNILS(problem.fields)
    for a in (acc, fresh):
        a.start_window()
    x = problem.units.copy()
    np.testing.assert_array_equal(acc.update(x, problem(x)), fresh.update(x, problem(x)))
    assert acc.columns == 0


# ------------------------------------------------------------------ inputs and units
@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_inputs_are_not_modified_nor_kept_by_reference(scheme):
    problem = linear_stand_in(DIVERGENT)
    acc, twin = build(scheme, problem.fields), build(scheme, problem.fields)
    for a in (acc, twin):
        a.start_window()
    x = problem.units.copy()
    for _ in range(4):
        x_tilde = problem(x)
        x_copy, xt_copy = x.copy(), x_tilde.copy()
        out = acc.update(x, x_tilde)
        np.testing.assert_array_equal(x, x_copy)
        np.testing.assert_array_equal(x_tilde, xt_copy)
        assert not np.shares_memory(out, x) and not np.shares_memory(out, x_tilde)
        expected = twin.update(x_copy, xt_copy)
        np.testing.assert_array_equal(out, expected)
        x[:] = 1e9  # the caller reuses its buffers
        x_tilde[:] = -1e9
        out[:] = 7.0
        x = expected.copy()


@pytest.mark.parametrize("scheme", ["aitken", "iqn-ils"])
def test_residual_scaling_makes_iterates_independent_of_units(scheme):
    """Measuring u_z in micrometres instead of metres changes nothing but the numbers."""
    problem = linear_stand_in(DIVERGENT)
    c = np.concatenate([np.full(N_NODE, 1e6), np.ones(N_NODE)])
    micro = LinearStandIn(problem.Ka / c[None, :], c[:, None] * problem.Ks, problem.pa,
                          c * problem.bs, N_NODE)
    deviation = {}
    for scaling in ("residual", "none"):
        a, b = (build(scheme, problem.fields, scaling=scaling) for _ in range(2))
        for acc in (a, b):
            acc.start_window()
        x = problem.units.copy()
        deviation[scaling] = 0.0
        for _ in range(8):
            xa = a.update(x, problem(x))
            xb = b.update(c * x, micro(c * x))
            deviation[scaling] = max(deviation[scaling],
                                     np.max(np.abs(xb / c - xa) / problem.units))
            x = xa
    assert deviation["residual"] <= 1e-13  # round-off only
    assert deviation["none"] > 1e-2  # unscaled, the micrometres dominate


def test_fixed_scaling_is_used_as_given():
    fields = field_slices([("uz", 2), ("vz", 2)])
    acc = IQNILS(fields, scaling={"uz": 1e-3, "vz": 2.0})
    np.testing.assert_array_equal(acc.scaling.weights, [1e3, 1e3, 0.5, 0.5])
    acc.start_window()
    acc.update(np.zeros(4), np.ones(4))
    assert acc.scaling.scales == {"uz": 1e-3, "vz": 2.0}


def test_residual_scaling_keeps_the_previous_scale_of_a_field_at_rest():
    fields = field_slices([("uz", 2), ("vz", 2)])
    acc = IQNILS(fields)
    acc.start_window()
    acc.update(np.zeros(4), np.array([3.0, 4.0, 0.0, 0.0]))
    assert acc.scaling.scales == {"uz": math.sqrt(12.5), "vz": 1.0}


# ------------------------------------------------------------------ nonlinear toy
@dataclass
class CubicStandIn:
    """Structure K u + k3 u^3 = area p with trapezoidal velocity; aero p = -q(ka u + ca v) + p0.

    x = [u (m), v (m/s)], n nodes each. A time window is one step from (u_n, v_n).
    """

    n: int = 15
    k0: float = 1e3  # N/m
    k3: float = 3e9  # N/m^3
    area: float = 1e-3  # m^2
    q: float = 500.0  # Pa
    ka: float = 2e3  # 1/m
    ca: float = 3.0  # s/m
    dt: float = 1e-3  # s

    def __post_init__(self):
        n = self.n
        self.K = self.k0 * (np.diag(np.full(n, 3.0)) - np.diag(np.ones(n - 1), 1)
                            - np.diag(np.ones(n - 1), -1))
        self.p0 = 1e3 * (1.0 + np.linspace(0.0, 1.0, n) ** 2)
        self.u_n = np.zeros(n)
        self.v_n = np.zeros(n)

    def velocity(self, u):
        return (2.0 / self.dt) * (u - self.u_n) - self.v_n

    def aero(self, x):
        u, v = x[: self.n], x[self.n:]
        return -self.q * (self.ka * u + self.ca * v) + self.p0

    def structure(self, p):
        u = np.zeros(self.n)
        for _ in range(50):  # Newton on K u + k3 u^3 = area p
            g = self.K @ u + self.k3 * u ** 3 - self.area * p
            du = np.linalg.solve(self.K + np.diag(3 * self.k3 * u ** 2), -g)
            u += du
            if np.max(np.abs(du)) <= 1e-15 * max(np.max(np.abs(u)), 1e-30):
                break
        return np.concatenate([u, self.velocity(u)])

    def __call__(self, x):
        return self.structure(self.aero(x))

    def monolithic(self):
        """The coupled solution by Newton on u alone (no partitioning)."""
        c = self.area * self.q * (self.ka + self.ca * 2.0 / self.dt)
        u = np.zeros(self.n)
        for _ in range(60):
            p = self.aero(np.concatenate([u, self.velocity(u)]))
            g = self.K @ u + self.k3 * u ** 3 - self.area * p
            du = np.linalg.solve(self.K + np.diag(3 * self.k3 * u ** 2) + c * np.eye(self.n),
                                 -g)
            u += du
            if np.max(np.abs(du)) <= 1e-16 * np.max(np.abs(u)):
                break
        return np.concatenate([u, self.velocity(u)])

    def pass_jacobian(self, x):
        """d x_tilde / d x of one pass at x (for the error bound)."""
        u = self.structure(self.aero(x))[: self.n]
        B = np.linalg.solve(self.K + np.diag(3 * self.k3 * u ** 2), self.area * np.eye(self.n))
        du = np.hstack([-self.q * self.ka * B, -self.q * self.ca * B])
        return np.vstack([du, (2.0 / self.dt) * du])

    @property
    def fields(self):
        return field_slices([("uz", self.n), ("vz", self.n)])

    @property
    def units(self):
        return np.repeat([1e-3, 1.0], self.n)


@pytest.mark.parametrize("scheme,options", [("constant", dict(relaxation=0.25)), ("aitken", {}),
                                            ("iqn-ils", {})])
def test_nonlinear_cubic_stand_in_converges_with_every_scheme(scheme, options):
    toy = CubicStandIn()
    exact = toy.monolithic()
    J = toy.pass_jacobian(exact)
    assert max(abs(np.linalg.eigvals(J))) > 1.5  # plain Gauss-Seidel diverges here
    assert np.max(3 * toy.k3 * exact[: toy.n] ** 2) > 0.5 * toy.k0  # the cubic matters
    acc = make_accelerator(scheme, toy.fields, **options)
    tol = 1e-10
    x_tilde, passes, status = run_window(acc, toy, np.zeros(2 * toy.n), toy.n, tol)
    assert status == "converged"
    error = np.linalg.norm((x_tilde - exact) / toy.units)
    assert error <= error_bound(J, x_tilde, toy.units, tol) * 1.01


def test_nonlinear_time_stepping_with_reuse_converges_faster():
    """Ten steps of the cubic toy: every step matches the monolithic one; reuse pays."""
    counts = {}
    for reuse in (0, 8):
        toy = CubicStandIn()
        acc = IQNILS(toy.fields, reuse=reuse)
        x0 = np.zeros(2 * toy.n)
        counts[reuse] = []
        for step in range(10):
            toy.p0 = toy.p0 * 1.02
            x_tilde, passes, status = run_window(acc, toy, x0, toy.n, 1e-10)
            assert status == "converged"
            exact = toy.monolithic()
            error = np.linalg.norm((x_tilde - exact) / toy.units)
            J = toy.pass_jacobian(exact)
            assert error <= error_bound(J, x_tilde, toy.units, 1e-10) * 1.01
            toy.u_n, toy.v_n = x_tilde[: toy.n].copy(), x_tilde[toy.n:].copy()
            x0 = x_tilde
            counts[reuse].append(passes)
    # measured: 156 passes without reuse (14 per late step), 107 with (7-9 per late step)
    assert sum(counts[8]) < 0.75 * sum(counts[0]), counts
    assert max(counts[8][5:]) < min(counts[0][5:]), counts


# ------------------------------------------------------------------ options and misuse
def test_factory_builds_each_method_with_its_defaults():
    fields = field_slices([("uz", 3), ("vz", 3)])
    assert isinstance(make_accelerator("constant", fields), ConstantRelaxation)
    assert isinstance(make_accelerator("aitken", fields), AitkenRelaxation)
    acc = make_accelerator("iqn-ils", fields, reuse=3, filter="QR1")
    assert isinstance(acc, IQNILS) and acc.reuse == 3 and acc.filter == "QR1"
    assert method_options("iqn-ils")["singularity_limit"] == 1e-2


@pytest.mark.parametrize("method,options,match", [
    ("anderson", {}, "method = 'anderson'.*constant, aitken, iqn-ils"),
    ("explicit", {}, "explicit.*coupling loop"),
    ("IQN-ILS", {}, "must be one of"),
    ("constant", {"omega": 0.5}, "unknown option.*omega.*allowed: relaxation"),
    ("iqn-ils", {"reused": 2}, "unknown option.*reused.*reuse"),
    ("constant", {"relaxation": 0.0}, r"relaxation = 0.0.*\(0.0, 1.0\]"),
    ("constant", {"relaxation": 1.5}, "relaxation = 1.5"),
    ("constant", {"relaxation": float("nan")}, "relaxation = nan"),
    ("constant", {"relaxation": True}, "relaxation = True"),
    ("aitken", {"max_omega": 0.0}, "max_omega = 0.0"),
    ("aitken", {"initial_omega": 0.8, "max_omega": 0.5}, "max_omega = 0.5.*initial_omega"),
    ("iqn-ils", {"reuse": -1}, "reuse = -1.*integer >= 0"),
    ("iqn-ils", {"reuse": 2.0}, "reuse = 2.0"),
    ("iqn-ils", {"max_columns": 0}, "max_columns = 0"),
    ("iqn-ils", {"filter": "QR3"}, "filter = 'QR3'.*'QR1', 'QR2'"),
    ("iqn-ils", {"singularity_limit": 1.0}, r"singularity_limit = 1.0.*\(0.0, 1.0\)"),
    ("iqn-ils", {"scaling": "norm"}, "scaling = 'norm'"),
    ("iqn-ils", {"scaling": {"uz": 1.0}}, r"scaling keys \['uz'\].*\['uz', 'vz'\]"),
    ("iqn-ils", {"scaling": {"uz": 1.0, "vz": -2.0}}, r"scaling\['vz'\] = -2.0"),
])
def test_bad_methods_and_options_are_named(method, options, match):
    fields = field_slices([("uz", 3), ("vz", 3)])
    with pytest.raises(AccelerationError, match=match):
        make_accelerator(method, fields, **options)


@pytest.mark.parametrize("fields,match", [
    ([], "empty"),
    ([("uz", slice(0, 3)), ("uz", slice(3, 6))], "unique"),
    ([("uz", slice(1, 3))], r"slice\(0, stop\)"),
    ([("uz", slice(0, 3)), ("vz", slice(4, 6))], "vz"),
    ([("uz", slice(0, 6, 2))], "uz"),
    ([("", slice(0, 3))], "non-empty"),
    ([("uz", (0, 3))], "not a slice"),
    ("uz", "pairs"),
])
def test_bad_field_layouts_are_named(fields, match):
    with pytest.raises(AccelerationError, match=match):
        make_accelerator("constant", fields)


def test_bad_vectors_and_protocol_misuse():
    fields = field_slices([("uz", 3), ("vz", 3)])
    acc = make_accelerator("iqn-ils", fields)
    with pytest.raises(AccelerationUsageError, match="start_window"):
        acc.update(np.zeros(6), np.ones(6))
    with pytest.raises(AccelerationUsageError):
        acc.end_window(True)
    acc.start_window()
    with pytest.raises(AccelerationUsageError, match="twice"):
        acc.start_window()
    with pytest.raises(AccelerationError, match=r"x has shape \(5,\), expected \(6,\)"):
        acc.update(np.zeros(5), np.ones(6))
    bad = np.ones(6)
    bad[4] = np.nan
    with pytest.raises(AccelerationError, match=r"x_tilde has non-finite.*\['vz'\]"):
        acc.update(np.zeros(6), bad)
    assert acc.iterations == 0  # rejected calls leave no trace


def test_iqn_ils_memory_is_linear_in_the_interface_size():
    """No (n, n) array anywhere: the state is O(n * max_columns)."""
    n = 1200
    fields = field_slices([("uz", n // 2), ("vz", n // 2)])
    acc = IQNILS(fields, max_columns=20, reuse=100)
    rng = np.random.default_rng(0)
    acc.start_window()
    for _ in range(30):
        acc.update(np.zeros(n), rng.standard_normal(n))
    assert acc.columns == 20
    arrays = [v for obj in (acc, acc._qr, acc.scaling) for v in vars(obj).values()
              if isinstance(v, np.ndarray)]
    assert max(a.size for a in arrays) <= n * 20
    assert sum(a.size for a in arrays) <= n * 70
