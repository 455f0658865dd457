"""Linearised flutter analysis (master/flutter.py): the discrete system against its own
full state matrix, a typical section against Theodorsen, invariance at alpha = 0, modal
truncation, the real cores stepped in time, and the command line."""

import argparse
import json
import math

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import brentq
from scipy.special import hankel2

from fmus.shell_structure import ShellState
from fmus.shell_structure.rotations import rotation_matrix, rotation_vector
from fmus.vlm_aero import AeroState, VortexLattice
from master.flutter import analysis as fl
from master.config import config_from_dict

COARSE = {"structure": {"n_chord_elements": 8}, "aero": {"n_chord": 8, "n_span": 8}}


@pytest.fixture(scope="module")
def coarse():
    return config_from_dict(COARSE)


# -- the z-domain elimination against the full discrete system ----------------------------
@pytest.mark.parametrize("alpha_deg", [0.0, 3.0])
def test_branches_are_the_dominant_eigenvalues_of_the_full_state_matrix(coarse, alpha_deg):
    """The tracked eigenvalues solve the eigenproblem of the full transition matrix
    (3 n_m + n_p + N n_s states, assembled column by column from the step), and no
    eigenvalue of that matrix outside them comes closer to the unit circle."""
    analysis = fl.FlutterAnalysis(coarse, alpha_deg, n_modes=8)
    system, _ = analysis.system(18.0)
    z, _, _, res = fl.initial_branches(system)
    assert res < 1e-10
    full = np.linalg.eigvals(system.dense_matrix())
    gap = np.abs(full[:, None] - z[None, :]).min(axis=0)
    assert np.all(gap < 1e-8 * np.abs(z))
    others = full[np.abs(full[:, None] - np.concatenate([z, z.conj()])[None, :]).min(axis=1)
                  > 1e-8]
    assert np.abs(others).max() < np.abs(z).min()


def test_eigen_motion_is_reproduced_by_the_full_step(coarse):
    analysis = fl.FlutterAnalysis(coarse, 2.0, n_modes=6)
    system, _ = analysis.system(15.0)
    z, x, _, _ = fl.initial_branches(system)
    X = system.eigen_state(z[1], x[1])
    np.testing.assert_allclose(system.step(X.real) + 1j * system.step(X.imag), z[1] * X,
                               atol=1e-10 * np.abs(X).max())


# -- a typical section against Theodorsen ---------------------------------------------------
def theodorsen(k):
    h1, h0 = hankel2(1, k), hankel2(0, k)
    return h1 / (h1 + 1j * h0)


def theodorsen_flutter(mu, r2, x_a, a, sigma):
    """(U_F / (b w_a), w_F / w_a) of the pitch-plunge section, k method (Im X = 0)
    with Theodorsen's 2-D loads; h down, alpha nose up, a and x_a in semichords."""
    def eig(k):
        C = theodorsen(k)
        l_h, l_a = -1 + 2j * C / k, 1j / k + a + 2 * C / k * (1 / k + 1j * (0.5 - a))
        m_h = -a + 2j * C / k * (a + 0.5)
        m_a = (-1j * (0.5 - a) / k + 1 / 8 + a * a
               + 2 * C / k * (a + 0.5) * (1 / k + 1j * (0.5 - a)))
        A0 = np.array([[-mu + l_h, -mu * x_a + l_a], [-mu * x_a - m_h, -mu * r2 - m_a]])
        return np.sort_complex(scipy.linalg.eigvals(A0, -np.diag([mu * sigma ** 2, mu * r2])))

    ks = np.linspace(0.05, 2.0, 200)
    found = []
    for j in range(2):
        im = np.array([eig(k)[j].imag for k in ks])
        for i in np.flatnonzero(np.sign(im[:-1]) != np.sign(im[1:])):
            k = brentq(lambda k: eig(k)[j].imag, ks[i], ks[i + 1], xtol=1e-14)
            X = eig(k)[j].real
            if X > 0:
                found.append((1 / math.sqrt(X) / k, 1 / math.sqrt(X)))
    return min(found)


def typical_section_flutter(n_chord, mu=20.0, r2=0.25, x_a=0.1, a=-0.2, sigma=0.4):
    """(U_F / (b w_a), w_F / w_a) of the same section in the machinery of master/flutter.py:
    a rigid chord on a 100-chord-span lattice (one strip, mirrored: nearly 2-D), wake 20
    chords, time step one panel chord of travel."""
    c, rho, w_a = 1.0, 1.225, 2 * math.pi * 5.0
    b, span = c / 2, 100.0 * c
    vl = VortexLattice.tapered_wing(c, c, span, 0.0, n_chord=n_chord, n_span=1,
                                    wake_chords=20.0)
    lat = vl.lattice
    x_ea = b * (1 + a)
    m = mu * math.pi * rho * b * b * span
    M = np.array([[m, -m * x_a * b], [-m * x_a * b, m * r2 * b * b]])   # h up, pitch up
    K = np.diag([m * (sigma * w_a) ** 2, m * r2 * b * b * w_a ** 2])
    xf, xc = lat.force_points[:, 0], lat.collocation[:, 0]
    section = fl.ModalStructure(
        M=M, C=np.zeros((2, 2)), K=K, force=np.vstack([lat.area, -lat.area * (xf - x_ea)]),
        slope=np.column_stack([np.zeros(lat.n_panels), -np.ones(lat.n_panels)]),
        upwash=np.column_stack([np.ones(lat.n_panels), -(xc - x_ea)]))
    ops = fl.LatticeOperators(vl)

    def least_stable(U):
        dt = c / n_chord / U
        z = fl.initial_branches(fl.AeroelasticSystem(section, ops, U, rho, dt))[0]
        g, _, f = fl.continuous(z, dt)
        return g.max(), f[np.argmax(g)]

    U = brentq(lambda U: least_stable(U)[0], 0.8 * 2.2 * b * w_a, 1.2 * 2.2 * b * w_a,
               xtol=1e-6)
    return U / (b * w_a), 2 * math.pi * least_stable(U)[1] / w_a


def test_theodorsen_reference_values():
    np.testing.assert_allclose(theodorsen(0.1), 0.8319 - 0.1723j, atol=1e-4)
    np.testing.assert_allclose(theodorsen(0.5), 0.5979 - 0.1507j, atol=1e-4)


def test_typical_section_converges_to_theodorsen_flutter():
    """mu = 20, r^2 = 0.25, x_a = 0.1, a = -0.2, w_h/w_a = 0.4: the discrete lattice's
    flutter speed and frequency approach Theodorsen's at first order in the panel size
    (= the time step), and their Richardson extrapolation agrees to 0.2 %."""
    U_ref, w_ref = theodorsen_flutter(20.0, 0.25, 0.1, -0.2, 0.4)
    coarse_u, coarse_w = typical_section_flutter(16)
    fine_u, fine_w = typical_section_flutter(32)
    assert abs(coarse_u / U_ref - 1) < 0.006 and abs(fine_u / U_ref - 1) < 0.0025
    assert abs(coarse_w / w_ref - 1) < 0.021 and abs(fine_w / w_ref - 1) < 0.011
    assert abs((2 * fine_u - coarse_u) / U_ref - 1) < 0.002
    assert abs((2 * fine_w - coarse_w) / w_ref - 1) < 0.002


# -- the wing ---------------------------------------------------------------------------------
def test_alpha_zero_is_the_same_for_every_theory_and_root_condition(coarse):
    """The linearisation about the flat plate does not depend on the theory, nor on the
    root's in-plane condition (the bending modes do not see ux, uy, rz)."""
    speeds = [14.0, 22.0]
    reference = None
    for theory in ("corotational", "von_karman", "linear"):
        for bc in ("fixed", "springs"):
            r = fl.flutter(coarse, 0.0, bc, theory, speeds, n_modes=6, refine=False)
            z = np.array([p.z for p in r.points])
            if reference is None:
                reference = z
            else:
                np.testing.assert_allclose(z, reference, rtol=1e-9, atol=1e-12)


def test_more_modes_do_not_move_the_flutter_speed(coarse):
    """Coarse wing, alpha = 0: the bending-torsion flutter speed and frequency with 8,
    12 and 16 deformed-state modes agree to 0.1 % (the coarse mesh's weak single-mode
    instability near 55 Hz starts below these speeds and is not a crossing here), and so
    do the two lowest branches' eigenvalues."""
    results = [fl.flutter(coarse, 0.0, speeds=[19.0, 21.5], n_modes=n, refine=False)
               for n in (8, 12, 16)]
    speeds = np.array([r.flutter_speed for r in results])
    freqs = np.array([r.flutter_frequency_hz for r in results])
    assert np.all(np.abs(speeds / speeds[-1] - 1) < 1e-3)
    assert np.all(np.abs(freqs / freqs[-1] - 1) < 1e-3)
    assert all(r.coalescing_modes[0]["mode"] in (1, 2) for r in results)
    for r in results[:-1]:
        for p, ref in zip(r.points, results[-1].points):
            np.testing.assert_allclose(np.log(p.z[:2]), np.log(ref.z[:2]), rtol=2e-3)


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
    q, v, a = (eps * (X[k * n:(k + 1) * n]).real for k in range(3))
    n_p = c.vl.n_panels
    G = eps * X[3 * n:3 * n + n_p].real
    W = eps * X[3 * n + n_p:].real.reshape(system.n_rows, -1)

    def disp(qq):
        return np.tensordot(qq, system.s.shapes, axes=(0, 0))

    u0 = static.u
    R0 = rotation_matrix(u0[:, 3:])
    du = disp(q)
    u = u0.copy()
    u[:, :3] += du[:, :3]
    u[:, 3:] = rotation_vector(rotation_matrix(du[:, 3:]) @ R0)
    zeros = np.zeros_like(u)
    s_state = ShellState(0.0, u, disp(v), disp(a), zeros, zeros, np.zeros(model.n_nodes), 0.0)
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


@pytest.mark.parametrize("alpha_deg, branch", [
    pytest.param(0.0, 3, marks=pytest.mark.slow), pytest.param(2.0, 1, marks=pytest.mark.slow),
    (2.0, 3)])
def test_eigenvalue_predicts_the_decay_of_the_coupled_cores(coarse, alpha_deg, branch):
    """Below the bending-torsion flutter speed (coarse wing, U = 11 m/s), the real cores
    (VortexLattice.step and ShellModel.step, tightly coupled), started from the static
    aeroelastic equilibrium plus a small eigen-motion of a branch of the 12-mode
    linearisation, decay at that branch's rate and oscillate at its frequency. At
    alpha = 2 deg this checks the linearisation about the deformed state: follower-load
    and geometric stiffness, deformed modes, the pressure forces on the deformed surface."""
    analysis = fl.FlutterAnalysis(coarse, alpha_deg, n_modes=12)
    system, static = analysis.system(11.0)
    z, x, _, _ = fl.initial_branches(system)
    history = _coupled_run(analysis, system, static, z[branch], x[branch], 300,
                           eps=1e-3 * analysis.cores.model.thickness
                           / np.abs(x[branch][:12]).max())
    z_fit = _prony_pair(history[20:])
    g_lin, _, f_lin = fl.continuous(z[branch:branch + 1], system.dt)
    g_fit, _, f_fit = fl.continuous(np.array([z_fit]), system.dt)
    assert abs(f_fit[0] - f_lin[0]) < 1e-4 * f_lin[0]
    assert abs(g_fit[0] - g_lin[0]) < 0.01 * abs(g_lin[0])


# -- the command line ----------------------------------------------------------------------
def _parse(argv):
    parser = argparse.ArgumentParser()
    fl.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(argv)


def test_json_output_has_exactly_the_contract_keys(tmp_path, capsys):
    cfg = tmp_path / "coarse.toml"
    cfg.write_text("[structure]\nn_chord_elements = 8\n[aero]\nn_chord = 8\nn_span = 8\n")
    args = _parse(["flutter", "--config", str(cfg), "--speeds", "14,18,22", "--modes", "4",
                   "--json", "--out", str(tmp_path / "out")])
    assert fl.run(args) == 0
    out = capsys.readouterr().out
    data = json.loads(out)
    assert set(data) == {"alpha_deg", "bc", "theory", "flutter_speed",
                         "flutter_frequency_hz", "modes", "points"}
    assert data["modes"] == 4 and [p["U"] for p in data["points"]] == [14.0, 18.0, 22.0]
    assert all(set(p) == {"U", "damping_ratios", "frequencies_hz"} for p in data["points"])
    assert all(len(p["damping_ratios"]) == 4 for p in data["points"])
    for name in ("flutter.json", "damping_frequency.png", "root_locus.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    stored = json.loads((tmp_path / "out" / "flutter.json").read_text())
    assert {k: stored[k] for k in data} == data      # plus every crossing and the primary one
    assert set(stored) - set(data) == {"crossings", "primary"}


@pytest.mark.parametrize("argv, message", [
    (["--speeds", "10,-5"], "positive"),
    (["--speeds", "0:10:1"], "positive"),
    (["--speeds", "20:10:1"], "not below start"),
    (["--speeds", "10:20:0"], "step"),
    (["--speeds", "fast"], "expected a list like 20,22,24"),
    (["--alpha", "20"], "[-15, 15]"),
    (["--modes", "0"], ">= 1"),
])
def test_bad_input_gives_a_clear_error(argv, message, capsys):
    with pytest.raises(SystemExit):
        _parse(["flutter"] + argv)
    assert message in capsys.readouterr().err


def test_speed_ranges():
    assert fl.parse_speeds("10:12:0.5") == [10.0, 10.5, 11.0, 11.5, 12.0]
    assert fl.parse_speeds("20, 25,30") == [20.0, 25.0, 30.0]
    with pytest.raises(fl.FlutterError, match="increase"):
        fl.check_speeds([20.0, 10.0])


def test_no_crossing_gives_null(coarse):
    r = fl.flutter(coarse, 0.0, speeds=[5.0, 6.0], n_modes=4)
    assert r.flutter_speed is None and r.crossings == []
    data = json.loads(json.dumps(r.summary()))
    assert data["flutter_speed"] is None and data["flutter_frequency_hz"] is None


def test_crossings_are_interpolated_growth_rate_zeros():
    pts = [fl.SpeedPoint(U=U, z=np.exp(np.array([g, -1.0]) * 1e-3 + 1j * 0.1), vectors=None,
                         shapes=None, structure=None, residual=0.0, dt=1e-3)
           for U, g in ((10.0, -2.0), (12.0, 2.0), (14.0, -1.0))]
    c = fl.all_crossings(pts)
    assert [(x["branch"], x["direction"]) for x in c] == [(1, 1), (1, -1)]
    np.testing.assert_allclose([x["U"] for x in c], [11.0, 12.0 + 2 * 2 / 3])
    np.testing.assert_allclose(c[0]["frequency_hz"], 0.1 / (2 * np.pi * 1e-3))



def test_primary_branch_is_the_one_that_becomes_most_unstable():
    # branch 1: a near-neutral 90 Hz branch that crosses first (growth +-0.5 1/s); branch
    # 2: a 15 Hz branch that crosses later and becomes strongly unstable (growth 30 1/s)
    dt = 5e-4
    rows = ((10.0, -0.5, -20.0), (12.0, 0.5, -10.0), (14.0, 0.4, 10.0), (16.0, 0.3, 30.0))
    w = 2 * np.pi * np.array([90.0, 15.0])
    pts = [fl.SpeedPoint(U=U, z=np.exp((np.array([g1, g2]) + 1j * w) * dt), vectors=None,
                         shapes=None, structure=None, residual=0.0, dt=dt)
           for U, g1, g2 in rows]
    c = fl.all_crossings(pts)
    assert [x["branch"] for x in c] == [1, 2]           # the weak branch crosses first
    assert fl.primary_branch(pts, c) == 1                # index 1: the 15 Hz branch
    np.testing.assert_allclose(c[1]["U"], 13.0)


if __name__ == "__main__":     # diagnostics of the time-domain cross-check
    import sys
    import time
    cfg = config_from_dict(COARSE)
    analysis = fl.FlutterAnalysis(cfg, float(sys.argv[1]), n_modes=12)
    system, static = analysis.system(float(sys.argv[2]))
    z, x, _, _ = fl.initial_branches(system)
    g, zeta, f = fl.continuous(z, system.dt)
    print("branches", np.round(f, 2), np.round(zeta, 4))
    k = int(np.argmax(np.abs(z[:4])))
    t = time.time()
    h = _coupled_run(analysis, system, static, z[k], x[k], int(sys.argv[3]),
                     eps=1e-3 * analysis.cores.model.thickness / np.abs(x[k][:12]).max())
    print("time", time.time() - t)
    for start in (0, 20, 50, 100):
        zf = _prony_pair(h[start:])
        print(start, fl.continuous(np.array([zf]), system.dt), fl.continuous(z[k:k + 1], system.dt))


class _StandInSystem:
    """What _solve_branches asks of an AeroelasticSystem: solve_eigen and s.physical."""

    def __init__(self, solutions):
        self.solutions, self.failure = solutions, ""
        self.s = type("S", (), {"n_modes": 4, "physical": staticmethod(lambda q: q)})()

    def solve_eigen(self, z0, aero_scale=1.0):
        z, x = self.solutions[complex(z0)]
        return z, np.asarray(x, complex), 0.0


def test_branch_tracking_accepts_an_isolated_branch_whose_shape_changed():
    from master.flutter.analysis import _solve_branches
    guesses = [0.99 + 0.05j, 0.9 + 0.4j, 0.5 + 0.8j, 0.1 + 0.99j]
    previous = np.eye(4, dtype=complex)
    # branch 1 keeps its shape; branch 2's shape turns away (MAC 0) but its eigenvalue
    # moves by 1e-5, far less than 0.1 of its 0.5 distance to the nearest other guess
    solutions = {complex(guesses[0]): (guesses[0] + 1e-6, previous[0]),
                 complex(guesses[1]): (guesses[1] + 1e-5, previous[3]),
                 complex(guesses[2]): (guesses[2], previous[2]),
                 complex(guesses[3]): (guesses[3], previous[3])}
    out = _solve_branches(_StandInSystem(solutions), guesses, previous)
    assert out is not None and out[0][1] == guesses[1] + 1e-5
    # the same shape change with a neighbour close by (a possible swap) is refused
    close = [guesses[0], guesses[0] + 2e-4, guesses[2], guesses[3]]
    solutions = {complex(close[0]): (close[0], previous[0]),
                 complex(close[1]): (close[1] + 1e-4, previous[3]),
                 complex(close[2]): (close[2], previous[2]),
                 complex(close[3]): (close[3], previous[3])}
    system = _StandInSystem(solutions)
    assert _solve_branches(system, close, previous) is None
    assert system.failure == "branch 2 changed shape (MAC 0.000 < 0.6)"


def test_a_retried_speed_follows_the_basis_of_the_point_it_starts_from(coarse, monkeypatch):
    """After a speed step too large for the branches, the step is halved and the far speed
    retried from the point halfway. Its deformed-state basis must follow that point's
    basis, not the basis of the failed attempt at the same speed (which would make the
    retry repeat the failure: the soft-spring wing at 14.66 m/s did)."""
    analysis = fl.FlutterAnalysis(coarse, 3.0, n_modes=6)
    start = analysis.point(10.0, None)
    failed_attempt, _ = analysis.system(14.0)            # solved, then given up on
    halfway = analysis.point(12.0, start)
    references = []
    real = fl.wing_structure

    def spy(cores, static, n_modes, reference=None, **kwargs):
        references.append(reference)
        return real(cores, static, n_modes, reference=reference, **kwargs)

    monkeypatch.setattr(fl, "wing_structure", spy)
    retry = analysis.point(14.0, halfway)
    assert references[0] is halfway.structure.shapes
    assert references[0] is not failed_attempt.s.shapes
    # the retry's static equilibrium equals the cold one to its tolerance
    np.testing.assert_allclose(retry.static.u, analysis.system(14.0)[1].u, rtol=0,
                               atol=1e-6 * np.abs(retry.static.u).max())


def test_a_retried_speed_reuses_its_equilibrium_and_modes(coarse, monkeypatch):
    """The equilibrium and the deformed-state modes at a speed do not depend on the path
    that reached it: a retried speed takes them from the failed attempt instead of
    solving again, and only its basis follows the new starting point."""
    analysis = fl.FlutterAnalysis(coarse, 3.0, n_modes=6)
    start = analysis.point(10.0, None)
    failed_attempt, static = analysis.system(14.0)
    halfway = analysis.point(12.0, start)
    solved = []
    real = fl.static_aeroelastic
    monkeypatch.setattr(fl, "static_aeroelastic",
                        lambda *a, **k: solved.append(a[2]) or real(*a, **k))
    retry = analysis.point(14.0, halfway)
    assert solved == []
    assert retry.static is static
    assert failed_attempt.s.shapes is not retry.structure.shapes
    # the same point solved cold, by an analysis that never saw 14 m/s
    fresh = fl.FlutterAnalysis(coarse, 3.0, n_modes=6)
    monkeypatch.setattr(fl, "static_aeroelastic", real)
    cold = fresh.point(14.0, halfway)
    np.testing.assert_allclose(retry.structure.frequencies_hz, cold.structure.frequencies_hz,
                               rtol=1e-9)
    np.testing.assert_allclose(retry.z, cold.z, rtol=0, atol=1e-9)


def test_refined_onset_is_a_root_of_the_growth_rate(coarse):
    """The refinement stops once the next regula-falsi estimate moves the speed by less
    than a tenth of its tolerance: the reported onset's growth rate is then that small
    against the rates of the bracketing grid points."""
    result = fl.flutter(coarse, 2.0, speeds=[18.0, 20.0, 22.0, 24.0], n_modes=6)
    k = result.flutter_branch
    a = [p for p in result.points if p.U <= result.flutter_speed][-1]
    b = next(p for p in result.points if p.U > result.flutter_speed)
    analysis = fl.FlutterAnalysis(coarse, 2.0, n_modes=6)
    near = analysis.point(a.U, None)
    at = analysis._advance(near, result.flutter_speed)
    slope = (b.growth[k] - a.growth[k]) / (b.U - a.U)
    assert abs(at.growth[k] / slope) < 1e-4            # m/s from the root
