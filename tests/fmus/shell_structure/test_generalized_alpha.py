"""The shell's time integrator with numerical damping (``rho_infinity < 1``).

References: Chung & Hulbert, "A time integration algorithm for structural dynamics with
improved numerical dissipation: the generalized-alpha method", J. Appl. Mech. 60 (1993);
the update through the pseudo-acceleration is that of Arnold & Bruls, Multibody Syst.
Dyn. 18 (2007). For a linear system the shell model's modal coordinates must follow the
scalar recurrence of the method, written out here independently of the model's code.
(That rho_infinity = 1 is the default rule bit for bit: test_amplitude_decay.py, with the
decaying Newmark's neutral value.)
"""

from __future__ import annotations

import numpy as np
import pytest

from plate_modes import modal_response
from fmus.shell_structure import (
    ShellInputError,
    delta_wing_model,
    state_from_arrays,
    state_to_arrays,
)


def _coefficients(rho_inf):
    """(alpha_m, alpha_f, beta, gamma), Chung & Hulbert eq. (25) and (17), (20)."""
    alpha_m = (2 * rho_inf - 1) / (rho_inf + 1)
    alpha_f = rho_inf / (rho_inf + 1)
    gamma = 0.5 - alpha_m + alpha_f
    return alpha_m, alpha_f, 0.25 * (1 - alpha_m + alpha_f) ** 2, gamma


def _scalar_steps(omega, dt, rho_inf, q0, n):
    """q_k of q'' + omega^2 q = 0 from rest at q0: the recurrence solved per step for the
    new pseudo-acceleration (everything is linear in it)."""
    am, af, beta, gamma = _coefficients(rho_inf)
    q, v, a = q0, 0.0, -omega**2 * q0
    ah = a
    out = []
    for _ in range(n):
        # q1 = qk + dt^2 beta ah1, a1 = (ca ah1 + cb); a1 + omega^2 q1 = 0
        qk = q + dt * v + dt**2 * (0.5 - beta) * ah
        ca, cb = (1 - am) / (1 - af), (am * ah - af * a) / (1 - af)
        ah1 = -(cb + omega**2 * qk) / (ca + omega**2 * dt**2 * beta)
        q, v, a, ah = (qk + dt**2 * beta * ah1, v + dt * ((1 - gamma) * ah + gamma * ah1),
                       ca * ah1 + cb, ah1)
        out.append(q)
    return np.array(out)


def _amplification(omega_dt, rho_inf):
    """Spectral radius of one step of the scalar recurrence (its 3x3 map on (q, v dt,
    a dt^2, a_hat dt^2) restricted to the states that satisfy equilibrium)."""
    dt, omega = 1.0, omega_dt
    columns = []
    for q0, v0, ah0 in np.eye(3):
        am, af, beta, gamma = _coefficients(rho_inf)
        a0 = -omega**2 * q0
        qk = q0 + dt * v0 + dt**2 * (0.5 - beta) * ah0
        ca, cb = (1 - am) / (1 - af), (am * ah0 - af * a0) / (1 - af)
        ah1 = -(cb + omega**2 * qk) / (ca + omega**2 * dt**2 * beta)
        columns.append([qk + dt**2 * beta * ah1, v0 + dt * ((1 - gamma) * ah0 + gamma * ah1),
                        ah1])
    return np.abs(np.linalg.eigvals(np.array(columns).T)).max()


@pytest.mark.parametrize("rho_inf", [1.0, 0.8, 0.5, 0.0])
def test_spectral_radius_at_infinite_frequency_is_rho_infinity(rho_inf):
    assert _amplification(1e6, rho_inf) == pytest.approx(rho_inf, abs=2e-4)   # O(1/Omega)
    # and no damping of a resolved frequency beyond third order: |lambda| = 1 - O(Omega^3)
    assert 1 - _amplification(0.05, rho_inf) < 0.05**3


@pytest.mark.parametrize("rho_inf", [0.9, 0.5, 0.0])
@pytest.mark.parametrize("mode, dt", [(0, 1e-3), (11, 5e-3)])
def test_linear_plate_modal_coordinate_follows_the_scalar_recurrence(rho_inf, mode, dt):
    """A linear plate started in one of its modes stays in it, and its modal coordinate
    is the scalar method's to 1e-9 (mode 12 at omega dt of about 4: strongly damped)."""
    q0 = 1e-4
    omega, got = modal_response(mode, dt, 30, q0, rho_infinity=rho_inf)
    expected = _scalar_steps(omega, dt, rho_inf, q0, 30)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * q0)
    if mode == 11:
        assert omega * dt > 3 and abs(expected[-1]) < (0.95 if rho_inf else 0.5) * q0


def test_damped_large_free_vibration_loses_energy_and_keeps_its_frequency():
    """Corotational, tip 10 h: with rho_infinity = 0.8 the energy ends below its start
    and the first mode's period matches Newmark's to 1e-3 (the resolved mode is barely
    damped: omega dt = 0.06 here, numerical damping of order (omega dt)^3)."""
    out = {}
    for rho_inf in (1.0, 0.8):
        mesh, model = delta_wing_model(n_chord_elements=10, rho_infinity=rho_inf)
        tip = mesh.node_sets["tip"][0]
        f_hz, shapes = model.modes(1)
        shape = shapes[0] / shapes[0][tip, 2]
        state = model.initial_state(v0=1.6e-2 * 2 * np.pi * f_hz[0] * shape)
        p = np.zeros(model.n_nodes)
        energies, history = [sum(model.energies(state))], []
        for _ in range(600):
            state, _ = model.step(state, p, 1e-3, tol=1e-8)
            energies.append(sum(model.energies(state)))
            history.append(state.u[tip, 2])
        crossings = np.flatnonzero(np.diff(np.sign(history)) != 0)
        out[rho_inf] = (np.array(energies), (crossings[-1] - crossings[0]) / (len(crossings) - 1))
    energy, _ = out[0.8]
    assert 1 - 1e-4 < energy[-1] / energy[0] < 1.0
    assert out[0.8][1] == pytest.approx(out[1.0][1], rel=1e-3)


def test_pseudo_acceleration_survives_a_state_round_trip():
    _, model = delta_wing_model(n_chord_elements=8, rho_infinity=0.7)
    state = model.initial_state()
    state, _ = model.step(state, np.full(model.n_nodes, 40.0), 1e-3)
    assert state.a_hat is not None and not np.array_equal(state.a_hat, state.a)
    back = state_from_arrays(state_to_arrays(state))
    np.testing.assert_array_equal(back.a_hat, state.a_hat)


@pytest.mark.parametrize("bad", [-0.1, 1.01, float("nan")])
def test_rho_infinity_outside_zero_one_is_refused(bad):
    with pytest.raises(ShellInputError, match=r"rho_infinity = .*\[0, 1\]"):
        delta_wing_model(n_chord_elements=8, rho_infinity=bad)
