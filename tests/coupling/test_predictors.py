"""The interface predictors (master/coupling/predictors.py) against polynomials they must
reproduce exactly, and the Newmark predictor against the Newmark update it stands for."""

from __future__ import annotations

import numpy as np
import pytest

from master.coupling.predictors import PREDICTORS, TaylorPredictor

N = 4
NODES = np.arange(1.0, N + 1.0)          # a different polynomial at each node


def motion(coefficients, t):
    """u, v, a (each (N,)) of u(t) = sum_k c_k NODES t^k at time t."""
    u = sum(c * NODES * t ** k for k, c in enumerate(coefficients))
    v = sum(k * c * NODES * t ** (k - 1) for k, c in enumerate(coefficients) if k >= 1)
    a = sum(k * (k - 1) * c * NODES * t ** (k - 2) for k, c in enumerate(coefficients)
            if k >= 2)
    return u + 0 * NODES, v + 0 * NODES, a + 0 * NODES


def history(kind, coefficients, steps, pressure=lambda t: 5.0 + 2.0 * t * NODES):
    """A predictor that has accepted the motion at the ends of ``steps`` (s, oldest first),
    starting from t = -sum(steps); returns it at t = 0."""
    predictor = TaylorPredictor(N, kind)
    t = -float(sum(steps))
    predictor.reset_motion(*motion(coefficients, t), pressure(t))
    for h in steps:
        t += h
        predictor.accept(h, *motion(coefficients, t), pressure(t))
    assert abs(t) < 1e-15
    return predictor


@pytest.mark.parametrize("kind, degree", [("taylor2", 2), ("taylor3", 3)])
def test_a_taylor_predictor_of_order_k_is_exact_on_polynomials_of_degree_k(kind, degree):
    coefficients = [0.3, -1.2, 2.5, 4.0][:degree + 1]
    predictor = history(kind, coefficients, [2e-3, 1e-3, 1e-3])
    for h in (1e-3, 5e-4, 2e-3):
        uz, vz = predictor.predict(h)
        u, v, _ = motion(coefficients, h)
        np.testing.assert_allclose(uz, u, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(vz, v, rtol=1e-10, atol=1e-13)


def test_one_order_more_is_not_exact():
    """The test above can fail: taylor2 misses a cubic by h^3/6 u'''."""
    cubic = [0.3, -1.2, 2.5, 4.0]
    uz, _ = history("taylor2", cubic, [1e-3, 1e-3]).predict(1e-3)
    u, _, _ = motion(cubic, 1e-3)
    np.testing.assert_allclose(u - uz, 4.0 * NODES * 1e-9, rtol=1e-6)


def test_taylor3_needs_two_accepted_steps_for_its_jerk():
    cubic = [0.0, 0.0, 1.0, 3.0]
    early = history("taylor3", cubic, [1e-3])             # one step: no jerk yet
    uz, vz = early.predict(1e-3)
    u0, v0, a0 = motion(cubic, 0.0)
    np.testing.assert_allclose(uz, u0 + 1e-3 * v0 + 0.5e-6 * a0, rtol=1e-13)
    np.testing.assert_allclose(vz, v0 + 1e-3 * a0, rtol=1e-13)


def newmark_update(u, v, a, a_next, h):
    """The average-acceleration Newmark step (β = 1/4, γ = 1/2)."""
    return u + h * v + 0.25 * h * h * (a + a_next), v + 0.5 * h * (a + a_next)


@pytest.mark.parametrize("steps, degree", [([], 0), ([1e-3], 0), ([1e-3, 2e-3], 1),
                                           ([5e-4, 1e-3, 2e-3], 2)])
def test_the_newmark_predictor_is_the_newmark_update_with_an_extrapolated_acceleration(
        steps, degree):
    """With the acceleration a polynomial the history determines (constant up to one
    accepted step, linear after two, quadratic after three), the extrapolated a(t_n + h)
    is exact and the prediction is the Newmark update to it."""
    # u of degree + 2: a(t) of the given degree
    coefficients = [0.1, 0.7, -3.0, 5.0, -40.0][:degree + 3]
    predictor = history("newmark", coefficients, steps)
    u, v, a = motion(coefficients, 0.0)
    for h in (1e-3, 2.5e-4):
        a_next = motion(coefficients, h)[2]
        uz, vz = predictor.predict(h)
        expected = newmark_update(u, v, a, a_next, h)
        np.testing.assert_allclose(uz, expected[0], rtol=1e-12)
        np.testing.assert_allclose(vz, expected[1], rtol=1e-10)


def test_the_pressure_is_extrapolated_linearly_from_two_accepted_values():
    coefficients = [0.0, 1.0]
    predictor = history("newmark", coefficients, [1e-3, 1e-3])
    np.testing.assert_allclose(predictor.predict_pressure(5e-4), 5.0 + 2.0 * 5e-4 * NODES,
                               rtol=1e-13)
    start = history("newmark", coefficients, [])
    np.testing.assert_array_equal(start.predict_pressure(1e-3), np.full(N, 5.0))


@pytest.mark.parametrize("kind", PREDICTORS)
def test_the_arrays_of_a_history_give_back_the_same_predictions(kind):
    predictor = history(kind, [0.3, -1.2, 2.5, 4.0, 7.0], [1e-3, 5e-4, 1e-3])
    copy = TaylorPredictor(N, kind)
    copy.load_arrays({k: np.array(v) for k, v in predictor.to_arrays().items()})
    for h in (1e-3, 3e-4):
        for a, b in zip(predictor.predict(h), copy.predict(h)):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(predictor.predict_pressure(h), copy.predict_pressure(h))
    with pytest.raises(ValueError, match="shape"):
        TaylorPredictor(N + 1, kind).load_arrays(predictor.to_arrays())


def test_an_unknown_predictor_is_refused():
    with pytest.raises(ValueError, match="predictor = 'taylor4'"):
        TaylorPredictor(N, "taylor4")
    assert TaylorPredictor(N, 2).kind == "taylor2" and TaylorPredictor(N, 3).order == 3
