"""The linear structure about the deformed state (master/flutter/structure.py): the Newmark
transition, and the whole linearisation (follower-load and geometric stiffness, deformed
modes, pressure forces on the deformed surface) against the real cores stepped in time."""

import math

import numpy as np
import pytest

from fmus.shell_structure import ShellState
from fmus.shell_structure.rotations import rotation_matrix, rotation_vector
from fmus.vlm_aero import AeroState
from master.config import config_from_dict
from master.flutter.structure import ModalStructure, newmark_transition
from master.flutter.sweep import FlutterAnalysis
from master.flutter.tracking import continuous, initial_branches

COARSE = {"structure": {"n_chord_elements": 8}, "aero": {"n_chord": 8, "n_span": 8}}


@pytest.fixture(scope="module")
def coarse():
    return config_from_dict(COARSE)


# -- the Newmark transition ---------------------------------------------------------------
def _random_structure(n, damping, seed=3):
    """A structure of n coordinates: SPD mass and stiffness, Rayleigh damping."""
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(n, n)), rng.normal(size=(n, n))
    M, K = a @ a.T + n * np.eye(n), 1e4 * (b @ b.T + n * np.eye(n))
    zero = np.zeros((1, n))
    return ModalStructure(M=M, C=damping * K, K=K, force=zero.T, slope=zero, upwash=zero)


def test_newmark_transition_neither_damps_nor_excites():
    """The average-acceleration step without damping keeps every mode on the unit circle
    (the pair of each mode; the acceleration's own eigenvalue is 0), and damping moves
    them inside."""
    for n_sub in (1, 3):
        z = np.linalg.eigvals(newmark_transition(_random_structure(4, 0.0), 5e-3, n_sub)[0])
        moving = z[np.abs(z) > 1e-8]
        assert len(moving) == 8
        np.testing.assert_allclose(np.abs(moving), 1.0, rtol=0, atol=1e-10)
    z = np.linalg.eigvals(newmark_transition(_random_structure(4, 1e-4), 5e-3)[0])
    assert np.abs(z).max() < 1.0 - 1e-6


def test_newmark_substeps_compose_the_single_step():
    """n_sub substeps of dt are n_sub single steps of dt / n_sub with the force held."""
    s, dt = _random_structure(3, 1e-4), 4e-3
    phi, gam = newmark_transition(s, dt, n_sub=2)
    phi1, gam1 = newmark_transition(s, dt / 2)
    np.testing.assert_allclose(phi, phi1 @ phi1, rtol=0, atol=1e-12 * np.abs(phi).max())
    np.testing.assert_allclose(gam, phi1 @ gam1 + gam1, rtol=0,
                               atol=1e-12 * np.abs(gam).max())


# -- the real cores stepped in time ------------------------------------------------------------
def _coupled_run(analysis, system, static, z, x, n_steps, eps):
    """Step VortexLattice.step and ShellModel.step, tightly coupled by fixed-point
    iteration with Aitken relaxation, from the equilibrium plus eps times the eigen-motion
    (z, x); returns the modal coordinates (n_steps+1, n_m) of the response."""
    c = analysis.cores
    model, vl, iface = c.model, c.vl, c.iface
    n, dt, U, rho = system.s.n_modes, system.dt, system.U, c.rho
    alpha = math.radians(analysis.alpha_deg)
    shapes = system.s.shapes.reshape(n, -1)
    free = model.assembler.free_ids
    phi = shapes[:, free].T
    mass = model.mass[free]
    X = system.eigen_state(z, x)
    n_x, n_p = system.n_x, c.vl.n_panels
    q, v, a = (eps * (X[k * n:(k + 1) * n]).real for k in range(3))
    a_hat = eps * X[3 * n:4 * n].real if n_x == 4 * n else None     # damped integrators
    G = eps * X[n_x:n_x + n_p].real
    W = eps * X[n_x + n_p:].real.reshape(system.n_rows, -1)

    def disp(qq):
        return np.tensordot(qq, system.s.shapes, axes=(0, 0))

    u0 = static.u
    R0 = rotation_matrix(u0[:, 3:])
    du = disp(q)
    u = u0.copy()
    u[:, :3] += du[:, :3]
    u[:, 3:] = rotation_vector(rotation_matrix(du[:, 3:]) @ R0)
    zeros = np.zeros_like(u)
    s_state = ShellState(0.0, u, disp(v), disp(a), zeros, zeros, np.zeros(model.n_nodes), 0.0,
                         None if a_hat is None else disp(a_hat))
    edges = c.wake_edges(U)
    steady = vl.steady(alpha, U, rho, slope=iface.E_slope @ static.uz, wake_length=edges[-1])
    g0 = steady.gamma + G
    a_state = AeroState(gamma=g0, gamma_prev=g0.copy(),
                        wake_gamma=steady.gamma[system.ops.te][None, :] + W,
                        wake_edges=edges, U_inf=U, time=0.0, step_count=0)

    def modal(state):
        d = np.zeros_like(state.u)
        d[:, :3] = state.u[:, :3] - u0[:, :3]
        d[:, 3:] = rotation_vector(rotation_matrix(state.u[:, 3:]) @ R0.transpose(0, 2, 1))
        return phi.T @ (mass * d.reshape(-1)[free])

    history = [modal(s_state)]
    for _ in range(n_steps):
        guess = np.concatenate([s_state.u[:, 2] + dt * s_state.v[:, 2], s_state.v[:, 2]])
        previous_residual, omega, new_s = None, 0.5, None
        for it in range(60):
            uz, vz = np.split(guess, 2)
            new_a, out = vl.step(a_state, iface.step_inputs(U, rho, alpha, uz, vz), dt)
            # warm-started from the previous subiteration, as the shell FMU is after a
            # rollback: a cold Newton whose residual hovers at tol on some steps flips
            # its iteration count between guesses, and the map then jumps by more than
            # the coupling tolerance below
            new_s, _ = model.step(s_state, iface.P @ out.dp, dt, tol=1e-7, guess=new_s)
            result = np.concatenate([new_s.u[:, 2], new_s.v[:, 2]])
            residual = result - guess
            scale = np.abs(result[:model.n_nodes] - u0[:, 2]).max() + 1e-30
            if np.abs(residual[:model.n_nodes]).max() < 1e-9 * scale:
                break
            if previous_residual is not None:
                d = residual - previous_residual
                omega = -omega * (previous_residual @ d) / (d @ d)
            guess = guess + omega * residual
            previous_residual = residual
        else:
            raise AssertionError("the coupled step did not converge")
        s_state, a_state = new_s, new_a
        history.append(modal(s_state))
    return np.array(history)


def _prony_pair(y):
    """Discrete eigenvalue z of a response y (n_steps, n) made of one mode Re(c z^n):
    least squares for y_(n+1) = 2 Re z y_n - |z|^2 y_(n-1)."""
    A = np.stack([y[1:-1].reshape(-1), -y[:-2].reshape(-1)], axis=1)
    (a1, a2), *_ = np.linalg.lstsq(A, y[2:].reshape(-1), rcond=None)
    return complex(0.5 * a1, math.sqrt(max(a2 - 0.25 * a1 * a1, 0.0)))


@pytest.mark.parametrize("alpha_deg, branch, integrator", [
    pytest.param(0.0, 3, {}, marks=pytest.mark.slow),
    pytest.param(2.0, 1, {}, marks=pytest.mark.slow),
    (2.0, 3, {}), (2.0, 3, {"amplitude_decay": 0.1}),
    pytest.param(2.0, 3, {"rho_infinity": 0.5}, marks=pytest.mark.slow)])
def test_eigenvalue_predicts_the_decay_of_the_coupled_cores(coarse, alpha_deg, branch,
                                                            integrator):
    """Below the bending-torsion flutter speed (coarse wing, U = 11 m/s), the real cores
    (VortexLattice.step and ShellModel.step, tightly coupled), started from the static
    aeroelastic equilibrium plus a small eigen-motion of a branch of the 12-mode
    linearisation, decay at that branch's rate and oscillate at its frequency. At
    alpha = 2 deg this checks the linearisation about the deformed state: follower-load
    and geometric stiffness, deformed modes, the pressure forces on the deformed surface.
    With a damped integrator it checks that the linearisation steps the structure with
    the core's own rule (amplitude_decay = 0.1 adds a numerical damping ratio of about
    0.005 here, several per cent of the branch's)."""
    if integrator:
        coarse = config_from_dict(COARSE | {"structure": COARSE["structure"] | integrator})
    analysis = FlutterAnalysis(coarse, alpha_deg, n_modes=12)
    system, static = analysis.system(11.0)
    z, x, _, _ = initial_branches(system)
    history = _coupled_run(analysis, system, static, z[branch], x[branch], 300,
                           eps=1e-3 * analysis.cores.model.thickness
                           / np.abs(x[branch][:12]).max())
    z_fit = _prony_pair(history[20:])
    g_lin, _, f_lin = continuous(z[branch:branch + 1], system.dt)
    g_fit, _, f_fit = continuous(np.array([z_fit]), system.dt)
    assert abs(f_fit[0] - f_lin[0]) < 1e-4 * f_lin[0]
    assert abs(g_fit[0] - g_lin[0]) < 0.01 * abs(g_lin[0])


if __name__ == "__main__":     # diagnostics of the time-domain cross-check
    import sys
    import time
    cfg = config_from_dict(COARSE)
    analysis = FlutterAnalysis(cfg, float(sys.argv[1]), n_modes=12)
    system, static = analysis.system(float(sys.argv[2]))
    z, x, _, _ = initial_branches(system)
    g, zeta, f = continuous(z, system.dt)
    print("branches", np.round(f, 2), np.round(zeta, 4))
    k = int(np.argmax(np.abs(z[:4])))
    t = time.time()
    h = _coupled_run(analysis, system, static, z[k], x[k], int(sys.argv[3]),
                     eps=1e-3 * analysis.cores.model.thickness / np.abs(x[k][:12]).max())
    print("time", time.time() - t)
    for start in (0, 20, 50, 100):
        zf = _prony_pair(h[start:])
        print(start, continuous(np.array([zf]), system.dt), continuous(z[k:k + 1], system.dt))
