"""Static aeroelastic equilibrium (master/equilibrium.py)."""

import math

import numpy as np
import pytest
import scipy.linalg

from fmus.vlm_aero import StepInputs
from master.config import config_from_dict
from master.flutter.equilibrium import CorePieces, StaticDivergenceError, static_aeroelastic
from master.errors import AefmuError

COARSE = {"structure": {"n_chord_elements": 8}, "aero": {"n_chord": 8, "n_span": 8}}
U = 20.0


@pytest.fixture(scope="module")
def coarse():
    return config_from_dict(COARSE)


@pytest.fixture(scope="module")
def cores(coarse):
    return CorePieces(coarse)


def test_alpha_zero_is_the_flat_plate(coarse, cores):
    s = static_aeroelastic(coarse, 0.0, U, cores=cores)
    assert np.abs(s.u).max() < 1e-12 * cores.model.thickness
    assert np.abs(s.p).max() < 1e-9 and abs(s.CL) < 1e-12


def _linear_aeroelastic(cores, alpha, U):
    """Independent reference: the linear flat-plate problem (K - A) u = f_alpha, with K
    and the aero stiffness A assembled densely, one column per free dof."""
    model, iface, vl = cores.model, cores.iface, cores.vl
    free = model.assembler.free_ids
    n = model.n_nodes
    L = cores.wake_edges(U)[-1]
    K = model.tangent_matrix(np.zeros((n, 6))).toarray()
    unit = np.eye(n)
    F = np.array([model.pressure_forces(np.zeros((n, 6)), e)[0] for e in unit]).T[free]
    uz_of_free = np.zeros((n, len(free)))
    is_uz = free % 6 == 2
    uz_of_free[free[is_uz] // 6, np.flatnonzero(is_uz)] = 1.0
    slopes = iface.E_slope @ uz_of_free                       # (n_p, n_free)
    dp = np.array([vl.steady(0.0, U, cores.rho, slope=s, wake_length=L).dp
                   for s in slopes.T]).T                      # (n_p, n_free)
    A = F @ (iface.P @ dp)
    f = F @ (iface.P @ vl.steady(alpha, U, cores.rho, wake_length=L).dp)
    u = np.zeros(6 * n)
    u[free] = scipy.linalg.solve(K - A, f)
    return u.reshape(n, 6)


def test_linear_theory_matches_a_dense_solve(coarse):
    cores = CorePieces(coarse, theory="linear")
    alpha = math.radians(2.0)
    s = static_aeroelastic(coarse, 2.0, U, cores=cores)
    ref = _linear_aeroelastic(cores, alpha, U)
    np.testing.assert_allclose(s.u, ref, atol=1e-9 * np.abs(ref).max())
    assert s.residual < 1e-9


def test_small_alpha_matches_the_linear_theory(coarse, cores):
    """At 0.001 deg (tip deflection ~ 1e-3 h) the corotational and von Karman solutions
    are the linear one to O((w/h)^2)."""
    ref = _linear_aeroelastic(CorePieces(coarse, theory="linear"), math.radians(1e-3), U)
    for theory in ("corotational", "von_karman"):
        c = cores if theory == "corotational" else CorePieces(coarse, theory=theory)
        s = static_aeroelastic(coarse, 1e-3, U, cores=c)
        np.testing.assert_allclose(s.u[:, 2], ref[:, 2], atol=1e-5 * np.abs(ref[:, 2]).max())


def test_nonlinear_solution_is_an_equilibrium_and_the_aero_fixed_point(coarse, cores):
    """At 4 deg the deflection is many thicknesses: the residual of the coupled problem is
    at the tolerance, and one VortexLattice.step from the unsteady model's steady state
    (initial_state with steady_alpha and the equilibrium's slope) gives the same dp."""
    s = static_aeroelastic(coarse, 4.0, U, cores=cores)
    tip = cores.mesh.node_sets["tip"][0]
    assert s.u[tip, 2] > 5 * cores.model.thickness
    assert s.residual < 1e-8 and s.divergence_ratio < 1.0
    vl, iface = cores.vl, cores.iface
    slope = iface.E_slope @ s.uz
    alpha = math.radians(4.0)
    state = vl.initial_state(U, cores.dt, steady_alpha=alpha, slope=slope)
    _, out = vl.step(state, StepInputs(U, cores.rho, alpha=alpha, slope=slope), cores.dt)
    np.testing.assert_allclose(out.dp, s.dp, rtol=1e-9, atol=1e-9 * np.abs(s.dp).max())
    f_int, _, _ = cores.model.internal_forces(s.u)
    f_p, _ = cores.model.pressure_forces(s.u, iface.P @ out.dp)
    free = cores.model.assembler.free_ids
    assert np.abs((f_int - f_p)[free]).max() < 1e-8 * np.abs(f_p[free]).max()


def test_steady_equals_the_converged_unsteady_step(cores):
    """Constant inputs: VortexLattice.step from rest converges to steady() with the wake
    of the unsteady model (a full wake of N rows of length U dt)."""
    vl = cores.vl
    alpha = math.radians(3.0)
    state = vl.initial_state(U, cores.dt)
    inputs = StepInputs(U, cores.rho, alpha=alpha)
    for _ in range(3 * len(state.wake_edges)):
        state, out = vl.step(state, inputs, cores.dt)
    steady = vl.steady(alpha, U, cores.rho, wake_length=cores.wake_edges(U)[-1])
    np.testing.assert_allclose(out.dp, steady.dp, rtol=1e-6, atol=1e-6 * np.abs(steady.dp).max())


def test_solution_scales_with_alpha_in_the_linear_theory(coarse):
    cores = CorePieces(coarse, theory="linear")
    a = static_aeroelastic(coarse, 1.0, U, cores=cores)
    b = static_aeroelastic(coarse, -3.0, U, cores=cores)
    np.testing.assert_allclose(b.u, -3.0 * a.u, atol=1e-9 * np.abs(b.u).max())


def test_divergence_is_reported(coarse):
    """A wing made 1e4 times softer diverges statically at the same speed."""
    soft = config_from_dict({**COARSE, "material": {"E": 3.3e5}})
    with pytest.raises(StaticDivergenceError, match="U = 20.0"):
        static_aeroelastic(soft, 1.0, U, theory="linear")


@pytest.mark.parametrize("alpha, speed, message", [
    (20.0, U, "alpha_deg"), (1.0, -3.0, "U = -3.0"), (1.0, float("nan"), "U = nan")])
def test_bad_input(coarse, cores, alpha, speed, message):
    with pytest.raises(AefmuError, match=message):
        static_aeroelastic(coarse, alpha, speed, cores=cores)
