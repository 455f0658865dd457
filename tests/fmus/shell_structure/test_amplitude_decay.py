"""Newmark's method with an amplitude decay factor (``amplitude_decay``, ANSYS's ``TINTP``
form: Newmark delta = 1/2 + gamma, alpha = (1 + gamma)^2 / 4).

References: Newmark, J. Eng. Mech. Div. ASCE 85 (1959); the spectral analysis of Hilber,
Hughes & Taylor, Earthquake Eng. Struct. Dyn. 5 (1977) and Hughes, "The Finite Element
Method" (2000), section 9.3: for q'' + omega^2 q = 0 and Omega = omega dt, the amplification
matrix has the characteristic polynomial lambda^2 - 2 A1 lambda + A2 with

    2 A1 = 2 - (gamma + 1/2) Omega^2 / (1 + beta Omega^2),
    A2 = 1 - (gamma - 1/2) Omega^2 / (1 + beta Omega^2),

so that with gamma = 1/2 + g and beta = (1 + g)^2 / 4 the spectral radius tends to
(1 - g) / (1 + g) as Omega -> infinity, and the numerical damping ratio of a resolved mode
is g Omega / 2 + O(Omega^2). The recurrences below are written out independently of the
model's code.
"""

from __future__ import annotations

import numpy as np
import pytest

from plate_modes import modal_response
from fmus.shell_structure import ShellInputError, delta_wing_model
from fmus.shell_structure.time_integration import integrator_coefficients


def _newmark(g):
    return 0.25 * (1 + g) ** 2, 0.5 + g          # (beta, gamma)


def _scalar_steps(omega, dt, g, q0, n):
    """q_k of classical Newmark for q'' + omega^2 q = 0 from rest at q0."""
    beta, gamma = _newmark(g)
    q, v, a = q0, 0.0, -omega**2 * q0
    out = []
    for _ in range(n):
        q_known = q + dt * v + dt**2 * (0.5 - beta) * a
        a1 = -omega**2 * q_known / (1 + beta * omega**2 * dt**2)
        q, v, a = q_known + beta * dt**2 * a1, v + dt * ((1 - gamma) * a + gamma * a1), a1
        out.append(q)
    return np.array(out)


def _characteristic_roots(Omega, g):
    beta, gamma = _newmark(g)
    d = 1 + beta * Omega**2
    two_a1 = 2 - (gamma + 0.5) * Omega**2 / d
    a2 = 1 - (gamma - 0.5) * Omega**2 / d
    return np.roots([1.0, -two_a1, a2])


@pytest.mark.parametrize("g", [0.005, 0.05, 0.1])
def test_spectral_radius_and_period_error_of_the_decaying_newmark(g):
    # at infinite frequency: the double root -(1 - g) / (1 + g)
    lam = _characteristic_roots(1e5, g)
    assert np.abs(lam).max() == pytest.approx((1 - g) / (1 + g), rel=1e-6)
    # a resolved mode: damping ratio g Omega / 2 and the period of the average
    # acceleration, T / T_exact - 1 = Omega^2 / 12, to the next order
    Omega = 0.05
    lam = _characteristic_roots(Omega, g)
    lam = lam[np.argmax(lam.imag)]
    zeta = -np.log(abs(lam)) / np.angle(lam)
    assert zeta == pytest.approx(g * Omega / 2, rel=0.02)
    period_error = Omega / np.angle(lam) - 1
    assert period_error == pytest.approx(Omega**2 / 12, rel=0.05 + 3 * g)
    # the recurrence of _scalar_steps has these roots: its decay per step is |lambda|
    q = _scalar_steps(1.0, Omega, g, 1.0, 4000)
    peaks = q[1:-1][(q[1:-1] > q[:-2]) & (q[1:-1] > q[2:])]
    per_period = (peaks[-1] / peaks[0]) ** (1 / (len(peaks) - 1))
    assert per_period == pytest.approx(abs(lam) ** (2 * np.pi / np.angle(lam)), rel=1e-3)


@pytest.mark.parametrize("g", [0.005, 0.1])
@pytest.mark.parametrize("mode, dt", [(0, 1e-3), (11, 5e-3)])
def test_linear_plate_modal_coordinate_follows_classical_newmark(g, mode, dt):
    """A linear plate started in one of its modes stays in it, and its modal coordinate
    is classical Newmark's to 1e-9 (mode 12 at omega dt of about 4: strongly damped)."""
    q0 = 1e-4
    omega, got = modal_response(mode, dt, 30, q0, amplitude_decay=g)
    expected = _scalar_steps(omega, dt, g, q0, 30)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * q0)
    if mode == 11:
        # the high mode decays at the spectral radius of its Omega, near (1 - g) / (1 + g)
        radius = np.abs(_characteristic_roots(omega * dt, g)).max()
        assert omega * dt > 3 and radius < 1 - g
        assert abs(got[-1]) < 2 * radius**30 * q0


def test_the_average_acceleration_is_bitwise_the_default_rule():
    """rho_infinity = 1 with amplitude_decay = 0 is the rule of the default model, bit for
    bit (the pinned numbers are the tip state after five steps computed by the code before
    the integrators were generalised, commit cad6995; they hold to round-off on any CPU,
    bitwise on the machine that wrote them). Round-off is that of the largest component:
    the smallest ones (1e-10 m, 1e-8 rad) carry the round-off of the others, and moved by
    1e-16 when the rotation updates left numpy's matmul (BLAS) for a compiled loop."""
    pinned_u = ['0x1.64297c03110c8p-32', '-0x1.a696a5b71adc0p-23', '0x1.9de8caa3859bfp-13',
                '-0x1.92fa65e8f09a2p-17', '0x1.ae8d096745d61p-16', '-0x1.85d99b96ec824p-25']
    results = []
    for kwargs in ({}, {"rho_infinity": 1.0, "amplitude_decay": 0.0}):
        mesh, model = delta_wing_model(n_chord_elements=8, **kwargs)
        tip = mesh.node_sets["tip"][0]
        state = model.initial_state()
        p = np.full(model.n_nodes, 40.0)
        for _ in range(5):
            state, _ = model.step(state, p, 1e-3, tol=1e-8)
        assert state.a_hat is None
        results.append(state.u[tip].copy())
    np.testing.assert_array_equal(results[0], results[1])
    pinned = np.array([float.fromhex(x) for x in pinned_u])
    np.testing.assert_allclose(results[0], pinned, rtol=1e-9,
                               atol=1e-12 * np.abs(pinned).max())


@pytest.mark.parametrize("bad", [-0.01, 0.51, float("nan"), float("inf")])
def test_amplitude_decay_outside_zero_half_is_refused(bad):
    with pytest.raises(ShellInputError, match=r"amplitude_decay = .*\[0, 0\.5\]"):
        delta_wing_model(n_chord_elements=8, amplitude_decay=bad)


def test_two_integrators_at_once_are_refused():
    with pytest.raises(ShellInputError, match="choose one integrator"):
        integrator_coefficients(0.9, 0.005)
    with pytest.raises(ShellInputError, match="choose one integrator"):
        delta_wing_model(n_chord_elements=8, rho_infinity=0.9, amplitude_decay=0.005)
