"""The shell's time integration (time_integration.py): Newmark / generalized-alpha steps,
their Newton loop and Anderson mixing.

Energy conservation and its second-order error, frequency and damping of free
vibrations, purity and bitwise repeatability, the tolerance floor, the predictor, and the
pieces: the integrator's parameters, the iteration matrix's reuse, Anderson mixing on a
linear map. Warm starts: test_warm_start.py; numerical damping: test_generalized_alpha.py.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import scipy.sparse.linalg

from fmus.shell_structure import (delta_wing_model, linear_solve, state_from_arrays,
                                  state_to_arrays)
from fmus.shell_structure import time_integration as ti


def _free_vibration(theory, amplitude, n_steps, dt, beta=0.0, n_chord_elements=10, tol=1e-6):
    mesh, model = delta_wing_model(n_chord_elements=n_chord_elements, theory=theory, beta=beta)
    tip = mesh.node_sets["tip"][0]
    f_hz, shapes = model.modes(1)
    shape = shapes[0] / shapes[0][tip, 2]
    state = model.initial_state(v0=amplitude * 2 * np.pi * f_hz[0] * shape)
    pressure = np.zeros(model.n_nodes)
    energy0 = sum(model.energies(state))
    history, energies = [], []
    for _ in range(n_steps):
        state, info = model.step(state, pressure, dt, tol=tol)
        history.append(state.u[tip, 2])
        energies.append(sum(model.energies(state)))
    return f_hz[0], np.array(history), np.array(energies) / energy0


def test_undamped_linear_free_vibration_conserves_energy_exactly():
    f1, _, energy = _free_vibration("linear", 1e-4, n_steps=2000, dt=1e-3)
    assert 2000 * 1e-3 * f1 > 8                           # periods
    assert np.abs(energy - 1).max() < 1e-12              # trapezoidal rule, linear system


def test_undamped_corotational_small_vibration_conserves_energy():
    """At tip 0.1 h the corotational model is nearly linear: with Newton converged to
    1e-8 the energy holds to 1e-7 over 8 periods (measured 2e-8 at dt = 2 ms). At the
    default tolerance 1e-6 the unconverged residual, not the integrator, sets the error
    (measured 9e-6)."""
    _, history, energy = _free_vibration("corotational", 1.6e-4, 800, 2e-3, tol=1e-8)
    assert np.abs(history).max() > 0.9 * 1.6e-4
    assert np.abs(energy - 1).max() < 1e-7


def test_undamped_corotational_large_vibration_energy_error_is_second_order():
    """At tip 10 h Newmark's average acceleration is not exactly conservative for the
    nonlinear model; the energy error over ~8 periods falls as dt^2 (measured 1.3e-5 at
    2 ms and 3.3e-6 at 1 ms)."""
    errors = []
    for dt, n in ((2e-3, 800), (1e-3, 1600)):
        _, history, energy = _free_vibration("corotational", 1.6e-2, n, dt, tol=1e-8)
        errors.append(np.abs(energy - 1).max())
    assert np.abs(history).max() > 0.9 * 1.6e-2
    assert 3.5 < errors[0] / errors[1] < 4.5
    assert errors[1] < 5e-6


def test_free_vibration_frequency_matches_first_mode():
    f1, history, _ = _free_vibration("corotational", 1.6e-5, n_steps=2000, dt=5e-4)
    crossings = np.flatnonzero(np.diff(np.sign(history)) != 0)
    f_measured = (len(crossings) - 1) / 2 / ((crossings[-1] - crossings[0]) * 5e-4)
    # Newmark's period elongation at omega dt = 0.015 is (omega dt)^2 / 12 ~ 2e-5
    assert f_measured == pytest.approx(f1, rel=2e-3)


def test_stiffness_proportional_damping_gives_modal_damping_ratio():
    beta = 2e-3
    f1, history, _ = _free_vibration("linear", 1e-4, n_steps=3000, dt=5e-4, beta=beta)
    zeta = beta * 2 * np.pi * f1 / 2
    peaks = np.flatnonzero((history[1:-1] > history[:-2]) & (history[1:-1] > history[2:])) + 1
    decrement = np.log(history[peaks[0]] / history[peaks[-1]]) / (len(peaks) - 1)
    zeta_measured = decrement / np.sqrt(4 * np.pi**2 + decrement**2)
    assert zeta_measured == pytest.approx(zeta, rel=0.02)


def test_step_is_pure_and_repeatable_bitwise():
    mesh, model = delta_wing_model(n_chord_elements=8)
    p = np.full(model.n_nodes, 30.0)
    state = model.initial_state()
    for _ in range(3):
        state, _ = model.step(state, p, 1e-3)
    saved = copy.deepcopy(state)
    frozen = state_to_arrays(state)
    a, _ = model.step(state, p, 1e-3)
    for name, value in state_to_arrays(state).items():
        np.testing.assert_array_equal(value, frozen[name])      # input untouched
    model._factor_cache.clear()                                 # a fresh process, in effect
    linear_solve._ORDERINGS.clear()
    b, _ = model.step(state_from_arrays(state_to_arrays(saved)), p, 1e-3)
    for name, value in state_to_arrays(a).items():
        np.testing.assert_array_equal(value, state_to_arrays(b)[name])


@pytest.mark.parametrize("n_chord_elements", [8, 16])
def test_a_tolerance_below_round_off_ends_at_the_floor(n_chord_elements):
    """From the static solution under 5 Pa (the tip deflected by 3.4 h: large membrane
    forces), a step of the same load asked for tol = 1e-14 stops at the residual's
    round-off floor, where the correction falls below 16 eps times the element size,
    instead of iterating to its limit and failing; it agrees with the step at the
    default tolerance to round-off."""
    mesh, model = delta_wing_model(n_chord_elements=n_chord_elements)
    p = np.full(model.n_nodes, 5.0)
    state = model.initial_state(u0=model.static(pressure=p, steps=2))
    tight, info = model.step(state, p, 5e-4, tol=1e-14, max_iterations=25)
    assert info.converged and info.newton_iterations <= 8
    assert info.residual > 1e-14                     # the floor, not the tolerance
    default, _ = model.step(state, p, 5e-4)
    scale = np.abs(state.u[:, 2]).max()
    np.testing.assert_allclose(tight.u[:, :3], default.u[:, :3], rtol=0, atol=1e-12 * scale)


def test_constant_pressure_with_damping_settles_to_static_solution():
    mesh, model = delta_wing_model(n_chord_elements=8, beta=2e-2)
    p = np.full(model.n_nodes, 20.0)
    u_static = model.static(pressure=p, steps=2)
    state = model.initial_state()
    for _ in range(1000):
        state, _ = model.step(state, p, 2e-3)
    tip = mesh.node_sets["tip"][0]
    assert state.u[tip, 2] == pytest.approx(u_static[tip, 2], rel=1e-4)


def test_step_converges_after_a_single_node_pressure_pulse():
    """A 2 kPa pulse on the tip node alone, then release, at a coarse dt: the modified
    Newton must rebuild its matrix as often as needed (once failed with a residual of 6e3)."""
    mesh, model = delta_wing_model(n_chord_elements=10)
    tip = mesh.node_sets["tip"][0]
    pulse = np.zeros(model.n_nodes)
    pulse[tip] = 2000.0
    state, _ = model.step(model.initial_state(), pulse, 4e-3)
    state, info = model.step(state, np.zeros(model.n_nodes), 4e-3)
    assert info.converged and info.refactorizations >= 1
    assert np.all(np.isfinite(state.u))


def test_root_springs_act_on_the_rotation_of_the_end_of_the_step():
    """A converged corotational step satisfies the equation of motion evaluated at the
    new state, root springs included (the rz spring on the new rotation, not the start
    of step's)."""
    mesh, model = delta_wing_model(n_chord_elements=8, root_bc="springs",
                                   k_translation=1e6, k_rotation=1e3)
    rng = np.random.default_rng(3)
    pressure = 40.0 + 20.0 * rng.random(mesh.n_nodes)
    state = model.initial_state()
    dt = 5e-4
    for _ in range(6):
        state, info = model.step(state, pressure, dt, tol=1e-10)
        assert info.converged
    free = model.assembler.free_ids
    f_int, _, _ = model.internal_forces(state.u, state.v)   # rotations from state.u
    f_p, _ = model.pressure_forces(state.u, pressure)
    r = (model.mass * state.a.ravel() + f_int - f_p)[free]
    scale = np.abs(f_p[free]).max()
    assert np.abs(r).max() < 1e-7 * scale
    clamp = mesh.node_sets["root_clamp"]
    assert np.abs(state.u[clamp, 5]).max() > 0              # the rz springs are loaded


def test_a_predictor_thrown_off_by_unresolved_modes_is_replaced():
    """A state carrying the kind of acceleration the average-acceleration rule leaves in
    modes far above 1/dt (here 1e4 m/s^2 of in-plane noise at rest): the unchanged-
    acceleration predictor moves the nodes by dt^2/2 a = 1.25 mm in-plane, a membrane
    residual far above the load. The step starts from the unchanged velocity or position
    instead (the smallest residual) and converges in a few iterations, to the state the
    noise's inertia alone produces."""
    mesh, model = delta_wing_model(n_chord_elements=8)
    rng = np.random.default_rng(3)
    state = model.initial_state()
    noise = np.zeros((model.n_nodes, 6))
    noise[:, :2] = 1e4 * rng.standard_normal((model.n_nodes, 2))
    noise.reshape(-1)[model.fixed] = 0.0
    state = dataclasses.replace(state, a=noise)
    new, info = model.step(state, np.zeros(model.n_nodes), 5e-4, tol=1e-8, max_iterations=4)
    assert info.converged and info.newton_iterations <= 4
    # small motion, so the linear answer to first order in the largest rotation:
    # a = c_a u - a_n, (K + c_a M) u = M a_n
    c_a = 4.0 / 5e-4**2
    free = model.assembler.free_ids
    K = model.tangent_matrix(np.zeros((model.n_nodes, 6)), None, np.zeros(model.n_nodes),
                             mass_coef=c_a)
    u_lin = scipy.sparse.linalg.spsolve(K.tocsc(), model.mass[free] * noise.ravel()[free])
    u = new.u.ravel()[free]
    largest_rotation = np.abs(new.u[:, 3:]).max()
    assert largest_rotation < 1e-2
    assert np.abs(u - u_lin).max() <= 2 * largest_rotation * np.abs(u_lin).max()


# ------------------------------------------------------------------------- the pieces

@pytest.mark.parametrize("rho_inf", [1.0, 0.8, 0.5, 0.0])
def test_generalized_alpha_parameters_are_second_order_and_newmark_at_one(rho_inf):
    alpha_m, alpha_f, beta, gamma = ti.generalized_alpha(rho_inf)
    assert gamma == 0.5 + alpha_f - alpha_m                       # second order
    assert beta == pytest.approx(0.25 * (gamma + 0.5) ** 2)       # unconditionally stable
    if rho_inf == 1.0:
        assert (alpha_m, alpha_f, beta, gamma) == (0.5, 0.5, 0.25, 0.5)
        assert ti.newmark_coefficients(ti.generalized_alpha(1.0), 1e-3) == (4.0 / 1e-3**2,
                                                                           2.0 / 1e-3)
        assert ti.integrator_coefficients() == (0.5, 0.5, 0.25, 0.5)


@pytest.mark.parametrize("rho_inf, decay", [(1.0, 0.0), (0.6, 0.0), (1.0, 0.005), (1.0, 0.3)])
def test_newmark_coefficients_are_the_derivatives_of_the_end_state(rho_inf, decay):
    """c_a = d a / d delta and c_v = d v / d delta of the generalized-alpha update
    (Arnold & Bruls; the decaying Newmark is its case alpha_m = alpha_f = 0): the mass and
    damping coefficients of the iteration matrix."""
    dt, delta = 1e-3, 1e-6
    coefficients = ti.integrator_coefficients(rho_inf, decay)
    alpha_m, alpha_f, beta, gamma = coefficients
    if decay:
        assert (alpha_m, alpha_f, beta, gamma) == (0.0, 0.0, 0.25 * (1 + decay)**2, 0.5 + decay)
    v_n, a_n, ah_n = 0.3, -2.0, -1.5
    known = dt * v_n + (0.5 - beta) * dt**2 * ah_n

    def end(d):
        a_hat = (d - known) / (beta * dt**2)
        a = ((1.0 - alpha_m) * a_hat + alpha_m * ah_n - alpha_f * a_n) / (1.0 - alpha_f)
        return a, v_n + (1.0 - gamma) * dt * ah_n + gamma * dt * a_hat

    (a0, v0), (a1, v1) = end(0.0), end(delta)
    c_a, c_v = ti.newmark_coefficients(coefficients, dt)
    assert (a1 - a0) / delta == pytest.approx(c_a, rel=1e-6)
    assert (v1 - v0) / delta == pytest.approx(c_v, rel=1e-6)


def test_the_iteration_matrix_is_factored_once_per_configuration():
    _, model = delta_wing_model(n_chord_elements=4)
    z, p = np.zeros((model.n_nodes, 6)), np.zeros(model.n_nodes)
    lu = ti.iteration_matrix(model, z, z, p, 1e-3)
    assert ti.iteration_matrix(model, z.copy(), z.copy(), p.copy(), 1e-3) is lu
    assert ti.iteration_matrix(model, z, z, p, 2e-3) is not lu
    model.fix([0], "ux")                              # new supports: a new matrix
    assert ti.iteration_matrix(model, z, z, p, 1e-3) is not lu


def test_anderson_mixing_solves_a_linear_map_like_gmres():
    """On a linear fixed-point map with a poor (diagonal) preconditioner, mixing as many
    corrections as there are unknowns solves A x = b in n + 1 corrections, as GMRES does;
    the plain iteration contracts by only about 0.9 per correction."""
    rng = np.random.default_rng(2)
    n = 5
    A = np.diag(np.linspace(1.0, 10.0, n)) + 0.3 * rng.standard_normal((n, n))
    b = rng.standard_normal(n)
    exact = np.linalg.solve(A, b)
    P = np.full(n, A.diagonal().max())              # a stale, poor matrix

    def solve(mixing, iterations):
        x = np.zeros(n)
        for _ in range(iterations):
            x = x + mixing.step((b - A @ x) / P)
        return np.abs(x - exact).max() / np.abs(exact).max()

    assert solve(ti._AndersonMixing(np.ones(n), depth=n), n + 1) < 1e-8

    class Plain:
        def step(self, g):
            return g

    assert solve(Plain(), n + 1) > 1e-2
