"""Verification of the shell model: tangents, invariance, benchmarks, bad input (its
time steps: test_time_integration.py)."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.shell_structure import (ConvergenceError, ShellInputError, ShellModel,
                                  delta_wing_mesh, delta_wing_model, rectangle_mesh)
from fmus.shell_structure.rotations import rotation_matrix, rotation_vector

PLEXIGLAS = dict(thickness=1.6e-3, E=3.3e9, nu=0.35, rho=1299.0)


def _random_configuration(model, rng, translation=2e-3, rotation=0.3):
    u = np.zeros((model.n_nodes, 6))
    u[:, :3] = translation * rng.standard_normal((model.n_nodes, 3))
    u[:, 3:] = rotation * rng.standard_normal((model.n_nodes, 3))
    return u


def _residual(model, u, R, p):
    f_int, _, _ = model.internal_forces(u, None, R=R)
    f_p, _ = model.pressure_forces(u, p)
    return f_int - f_p


@pytest.mark.parametrize("theory,local_strains", [("corotational", "linear"),
                                                  ("corotational", "von_karman"),
                                                  ("von_karman", "linear"),
                                                  ("linear", "linear")])
def test_tangent_matches_finite_differences_including_pressure(theory, local_strains):
    """Assembled K_t + load stiffness against central differences of the residual.

    Corotational rotations are perturbed multiplicatively (R <- exp(eps e_j) R), the
    parametrisation the Newton updates use; the other theories additively.
    """
    rng = np.random.default_rng(7)
    mesh = delta_wing_mesh(n_chord_elements=4)
    model = ShellModel(mesh.nodes, mesh.elements, theory=theory, local_strains=local_strains,
                       **PLEXIGLAS)
    u = _random_configuration(model, rng)
    if theory != "corotational":
        u[:, :3] *= 0.1
    p = 200.0 * (1.0 + rng.random(model.n_nodes))
    R = rotation_matrix(u[:, 3:]) if theory == "corotational" else None
    K = model.tangent_matrix(u, None, p).toarray()
    eps = 1e-7
    K_fd = np.zeros_like(K)
    for j in range(model.n_dof):
        node, dof = divmod(j, 6)
        cols = []
        for sign in (1.0, -1.0):
            u2, R2 = u.copy(), None if R is None else R.copy()
            if R is not None and dof >= 3:
                e = np.zeros(3)
                e[dof - 3] = sign * eps
                R2[node] = rotation_matrix(e) @ R2[node]
                u2[node, 3:] = rotation_vector(R2[node])
            else:
                u2[node, dof] += sign * eps
            cols.append(_residual(model, u2, R2, p))
        K_fd[:, j] = (cols[0] - cols[1]) / (2 * eps)
    scale = np.abs(K_fd).max()
    assert np.abs(K - K_fd).max() <= 1e-6 * scale


def test_pressure_load_stiffness_alone_matches_finite_differences():
    rng = np.random.default_rng(3)
    mesh = delta_wing_mesh(n_chord_elements=3)
    model = ShellModel(mesh.nodes, mesh.elements, **PLEXIGLAS)
    u = _random_configuration(model, rng, translation=0.02)
    p = 500.0 * rng.random(model.n_nodes)
    _, kp = model.pressure_forces(u, p, tangent=True)
    Kp = model.assembler.matrix(kp).toarray()
    eps = 1e-7
    for j in range(0, model.n_dof, 6):
        for dof in range(3):
            du = np.zeros_like(u)
            du[j // 6, dof] = eps
            f_plus = model.pressure_forces(u + du, p)[0]
            f_minus = model.pressure_forces(u - du, p)[0]
            np.testing.assert_allclose(Kp[:, j + dof], -(f_plus - f_minus) / (2 * eps),
                                       atol=1e-7 * np.abs(Kp).max())


@pytest.mark.parametrize("angle_deg", [30.0, 90.0, 170.0])
def test_rigid_body_motion_gives_zero_internal_force(angle_deg):
    rng = np.random.default_rng(11)
    mesh = delta_wing_mesh(n_chord_elements=6)
    model = ShellModel(mesh.nodes, mesh.elements, **PLEXIGLAS)
    axis = rng.standard_normal(3)
    Q = rotation_matrix(np.deg2rad(angle_deg) * axis / np.linalg.norm(axis))
    u = np.zeros((model.n_nodes, 6))
    u[:, :3] = mesh.nodes @ Q.T - mesh.nodes + np.array([0.3, -0.2, 0.5])
    u[:, 3:] = rotation_vector(np.broadcast_to(Q, (model.n_nodes, 3, 3)))
    f_rigid, _, _ = model.internal_forces(u)
    # membrane force of a unit strain over an element: any lack of objectivity shows up
    # as a fraction of it of the order of the rotation angle; round-off is ~1e-16 of it
    element = 0.381 / 6
    force_scale = PLEXIGLAS["E"] * PLEXIGLAS["thickness"] * element
    assert np.abs(f_rigid).max() < 1e-13 * force_scale
    # while a strain of 1e-6 in the rotated frame is clearly seen
    stretched = u.copy()
    stretched[:, :3] += 1e-6 * (mesh.nodes @ Q.T) * np.array([1.0, 0.0, 0.0])
    f_stretched, _, _ = model.internal_forces(stretched)
    assert np.abs(f_stretched).max() > 1e-8 * force_scale
    assert model.strain_energy(u) < 1e-20


def _strip_under_end_moment(level, n):
    """Tip position error (m) and rotation error (rad) of a cantilever strip, L = 1 m.

    M = level * 2 pi EI / L bends the strip into an arc of angle phi = 2 pi level; exact
    tip x = R sin(phi), z = R (1 - cos(phi)), R = L / phi, tip rotation phi about -y.
    nu = 0, so EI = E b h^3 / 12 holds without anticlastic effects.
    """
    L, b, h, E = 1.0, 0.1, 0.01, 1.0e7
    mesh = rectangle_mesh(L, b, n, 1)
    model = ShellModel(mesh.nodes, mesh.elements, thickness=h, E=E, nu=0.0, rho=1.0)
    model.fix(mesh.node_sets["x_min"], "ux uy uz rx ry rz")
    M = level * 2 * np.pi * E * b * h**3 / 12 / L
    forces = np.zeros((model.n_nodes, 6))
    tip = mesh.node_sets["x_max"]
    forces[tip, 4] = -M / len(tip)                     # -My bends the strip towards +z
    u = model.static(forces=forces, steps=int(np.ceil(16 * level)))
    phi = 2 * np.pi * level
    radius = L / phi
    position = mesh.nodes[tip] + u[tip, :3]
    position_error = max(np.abs(position[:, 0] - radius * np.sin(phi)).max(),
                         np.abs(position[:, 1] - mesh.nodes[tip, 1]).max(),
                         np.abs(position[:, 2] - radius * (1 - np.cos(phi))).max())
    R_error = rotation_matrix(u[tip, 3:]) @ rotation_matrix(np.array([0.0, phi, 0.0]))
    rotation_error = np.abs(rotation_vector(R_error)).max()
    return position_error, rotation_error


@pytest.mark.parametrize("level", [0.25, 0.5, 0.75, 1.0])
def test_cantilever_strip_rolls_into_circle_under_end_moment(level):
    """Second-order convergence to the exact circle, and close to it at 48 elements.

    The element-level error is O(phi_e^2) (phi_e = phi / n the rotation across one
    element: the arc's chord shortening and the rotation measure), hence the ratio 4.
    """
    coarse = _strip_under_end_moment(level, 24)
    fine = _strip_under_end_moment(level, 48)
    assert 3.6 < coarse[0] / fine[0] < 4.4
    assert 3.6 < coarse[1] / fine[1] < 4.4
    assert fine[0] < 3e-3                             # m, on L = 1 m; measured 2.9e-3 at level 1
    assert fine[1] < 3e-3 * 2 * np.pi * level         # measured: 0.29 % at level 1


LEISSA = np.array([3.492, 8.525, 21.43, 27.33, 31.11])


def _square_cantilever_frequencies(n):
    a, h, E, nu, rho = 1.0, 0.01, 2.0e11, 0.3, 7800.0
    mesh = rectangle_mesh(a, a, n, n)
    model = ShellModel(mesh.nodes, mesh.elements, thickness=h, E=E, nu=nu, rho=rho,
                       theory="linear")
    model.fix(mesh.node_sets["x_min"])
    f_hz, shapes = model.modes(8)
    D = E * h**3 / (12 * (1 - nu**2))
    lam = 2 * np.pi * f_hz * a**2 * np.sqrt(rho * h / D)
    bending = np.abs(shapes[:, :, 2]).max(axis=1) > np.abs(shapes[:, :, :2]).max(axis=(1, 2))
    return lam[bending][:5]


def test_cantilever_square_plate_matches_leissa():
    """Leissa's values are Ritz upper bounds: the converged FE values lie just below them.

    Richardson extrapolation (order 2, checked in the next test) of the 16 x 16 and
    32 x 32 meshes gives 3.471, 8.506, 21.28, 27.19, 30.95; Leissa (1969) lists 3.492,
    8.525, 21.43, 27.33, 31.11, 0.2-0.7 % higher, as an upper bound should be.
    """
    lam16 = _square_cantilever_frequencies(16)
    lam32 = _square_cantilever_frequencies(32)
    converged = lam32 + (lam32 - lam16) / 3.0
    deviation = converged / LEISSA - 1
    assert np.all(deviation < 0.0)
    assert np.all(deviation > -0.008)
    np.testing.assert_allclose(lam16, LEISSA, rtol=0.018)


def test_cantilever_square_plate_frequencies_converge_at_second_order():
    lam = [_square_cantilever_frequencies(n) for n in (8, 16, 32)]
    ratio = (lam[1] - lam[0]) / (lam[2] - lam[1])
    assert np.all((ratio > 3.0) & (ratio < 6.0))
    assert np.all(lam[2] > lam[1])                       # lumped mass: from below


def test_delta_wing_frequencies_converge_with_mesh():
    freqs = []
    for n in (10, 20, 40):
        _, model = delta_wing_model(n_chord_elements=n, theory="linear")
        freqs.append(model.modes(4)[0])
    freqs = np.array(freqs)
    change_coarse = np.abs(freqs[1] - freqs[0])
    change_fine = np.abs(freqs[2] - freqs[1])
    assert np.all(change_fine < 0.5 * change_coarse)
    assert np.all(change_fine / freqs[2] < 0.01)


def test_default_delta_wing_mesh_and_sets():
    mesh = delta_wing_mesh()
    assert (mesh.n_nodes, mesh.n_elements) == (595, 561)
    clamp_x = mesh.nodes[mesh.node_sets["root_clamp"], 0] / 0.381
    assert clamp_x.min() == pytest.approx(0.2, abs=1e-12)
    assert clamp_x.max() == pytest.approx(0.8, abs=1e-12)
    np.testing.assert_allclose(mesh.nodes[mesh.node_sets["tip"][0]], [0.381, 0.381, 0.0])


def test_von_karman_and_corotational_agree_small_and_differ_large():
    tips = {}
    for theory in ("corotational", "von_karman"):
        mesh, model = delta_wing_model(n_chord_elements=12, theory=theory)
        tip = mesh.node_sets["tip"][0]
        tips[theory] = [model.static(pressure=np.full(model.n_nodes, p), steps=s)[tip, 2]
                        for p, s in ((0.5, 1), (150.0, 6))]
    small = tips["corotational"][0] / tips["von_karman"][0]
    large = tips["corotational"][1] / tips["von_karman"][1]
    assert small == pytest.approx(1.0, abs=2e-5)
    assert abs(large - 1.0) > 0.01


# ------------------------------------------------------------------------- bad input

def test_bad_parameters_are_named():
    mesh = delta_wing_mesh(n_chord_elements=4)
    for kwargs, word in [(dict(thickness=0.0), "thickness"), (dict(E=-1.0), "E"),
                         (dict(nu=0.5), "nu"), (dict(rho=np.nan), "rho"),
                         (dict(theory="kirchhoff"), "theory"), (dict(beta=-1.0), "beta"),
                         (dict(local_strains="green"), "local_strains"),
                         (dict(theory="linear", local_strains="von_karman"), "corotational")]:
        params = dict(PLEXIGLAS, **kwargs)
        with pytest.raises(ShellInputError, match=word):
            ShellModel(mesh.nodes, mesh.elements, **params)


def test_unknown_dof_names_and_bad_nodes_are_rejected():
    mesh = delta_wing_mesh(n_chord_elements=4)
    model = ShellModel(mesh.nodes, mesh.elements, **PLEXIGLAS)
    with pytest.raises(ShellInputError, match="'uw'"):
        model.fix([0], "ux uw")
    with pytest.raises(ShellInputError, match="node ids"):
        model.fix([model.n_nodes], "ux")
    with pytest.raises(ShellInputError, match="spring"):
        model.add_springs([0], "ux", -5.0)


def test_inverted_and_degenerate_elements_are_rejected():
    mesh = delta_wing_mesh(n_chord_elements=4)
    flipped = mesh.elements.copy()
    flipped[3] = flipped[3][[0, 3, 2, 1]]
    with pytest.raises(ShellInputError, match="inverted"):
        ShellModel(mesh.nodes, flipped, **PLEXIGLAS)
    collapsed = mesh.nodes.copy()
    a, b = mesh.elements[5][:2]
    collapsed[b] = collapsed[a]
    with pytest.raises(ShellInputError):
        ShellModel(collapsed, mesh.elements, **PLEXIGLAS)


def test_static_solve_with_free_rigid_body_modes_is_refused():
    mesh = delta_wing_mesh(n_chord_elements=4)
    model = ShellModel(mesh.nodes, mesh.elements, **PLEXIGLAS)
    model.fix(mesh.node_sets["root_clamp"], "uz rx ry")      # in-plane motion left free
    with pytest.raises(ShellInputError, match="rigid-body"):
        model.static(pressure=np.ones(model.n_nodes))


def test_nan_pressure_is_rejected_not_propagated():
    _, model = delta_wing_model(n_chord_elements=4)
    p = np.zeros(model.n_nodes)
    p[2] = np.nan
    with pytest.raises(ShellInputError, match="node"):
        model.step(model.initial_state(), p, 1e-3)


def test_static_divergence_reports_load_level():
    _, model = delta_wing_model(n_chord_elements=4)
    with pytest.raises(ConvergenceError) as info:
        model.static(pressure=np.full(model.n_nodes, 1e9), steps=1, max_iterations=3)
    assert info.value.load_level is not None


@pytest.mark.parametrize("theory", ["corotational", "von_karman"])
def test_tension_raises_the_bending_frequency_as_for_a_string_beam(theory):
    """Modes about a preloaded state: a simply supported strip under axial tension N.

    Exact (Euler-Bernoulli with tension): omega^2 = (pi/L)^4 EI/m + (pi/L)^2 N/m, m the
    mass per length. The tension comes from a static solve; stress stiffening enters the
    tangent (corotational: frame rotation of the membrane forces; von Karman: the
    initial-stress matrix).
    """
    L, b, h, E, rho = 1.0, 0.05, 0.005, 7.0e10, 2700.0
    mesh = rectangle_mesh(L, b, 40, 2)
    model = ShellModel(mesh.nodes, mesh.elements, thickness=h, E=E, nu=0.0, rho=rho,
                       theory=theory)
    model.fix(mesh.node_sets["x_min"], "ux uy uz rx rz")
    model.fix(mesh.node_sets["x_max"], "uy uz rx rz")
    EI, m = E * b * h**3 / 12, rho * b * h
    omega0 = (np.pi / L) ** 2 * np.sqrt(EI / m)
    N = 2.0 * (np.pi / L) ** 2 * EI                  # doubles omega^2 of mode 1
    forces = np.zeros((model.n_nodes, 6))
    end = mesh.node_sets["x_max"]
    weights = np.where(np.isin(end, mesh.node_sets["corners"]), 0.5, 1.0)
    forces[end, 0] = N * weights / weights.sum()
    u = model.static(forces=forces, steps=1)
    f_free = model.modes(1)[0][0]
    f_tension = model.modes(1, u=u)[0][0]
    np.testing.assert_allclose(2 * np.pi * f_free, omega0, rtol=2e-3)
    np.testing.assert_allclose(2 * np.pi * f_tension, omega0 * np.sqrt(3.0), rtol=2e-3)


def test_local_green_strains_do_not_change_the_corotational_answer():
    """The paper (sec. II.B): the Green-strain terms in the element frame speed Newton up
    but do not affect the final answer. Tip at 20 h under 30 Pa: the two local strain
    measures differ by 3e-4 (8 elements along the root) and 2e-5 (16) of the tip
    deflection, the warp of the quads shrinking with the element size."""
    differences = []
    for n in (8, 16):
        tips = []
        for local in ("linear", "von_karman"):
            mesh, model = delta_wing_model(n_chord_elements=n, local_strains=local)
            tip = mesh.node_sets["tip"][0]
            tips.append(model.static(pressure=np.full(model.n_nodes, 30.0), steps=3)[tip, :3])
        assert tips[0][2] > 19 * 1.6e-3
        differences.append(np.abs(tips[1] - tips[0]).max() / np.abs(tips[0]).max())
    assert differences[1] < 1e-4
    assert differences[1] < 0.2 * differences[0]


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_node_turned_towards_half_a_turn_costs_ever_more_energy(axis):
    """One node of one flat element turned by phi about a local axis, nothing else moved:
    the deformational rotation is 2 tan(phi/2) about that axis (the tangent-scaled
    measure), so the strain energy grows as tan^2(phi/2) and has no second zero at
    phi = pi. (The sine measure, sin(phi), gave a node turned half way round zero energy
    and no stiffness: the apex of a coarse delta wing fell into that state in a large LCO.)
    """
    mesh = rectangle_mesh(0.1, 0.1, 1, 1)
    model = ShellModel(mesh.nodes, mesh.elements, theory="corotational", **PLEXIGLAS)
    node = int(mesh.elements[0, 2])

    def energy(phi):
        u = np.zeros((model.n_nodes, 6))
        u[node, 3 + axis] = phi
        return model.strain_energy(u)

    phis = np.array([0.1, 0.5, 1.0, 2.0, 2.8, 3.1])
    energies = np.array([energy(p) for p in phis])
    expected = energies[0] * np.tan(phis / 2) ** 2 / np.tan(phis[0] / 2) ** 2
    np.testing.assert_allclose(energies, expected, rtol=1e-9)
    assert energies[-1] > 1e3 * energies[0]


def test_mode_shapes_are_the_same_on_every_call_signs_included():
    """eigsh from a fixed start vector, each shape with its largest dof positive and
    mass-normalised: two calls (and a fresh model) give the same shapes."""
    mesh = rectangle_mesh(1.0, 1.0, 8, 8)

    def model():
        m = ShellModel(mesh.nodes, mesh.elements, thickness=0.01, E=2e11, nu=0.3,
                       rho=7800.0, theory="linear")
        m.fix(mesh.node_sets["x_min"])
        return m
    first = model()
    f1, s1 = first.modes(6)
    f2, s2 = first.modes(6)
    f3, s3 = model().modes(6)
    np.testing.assert_array_equal(f1, f2)
    np.testing.assert_allclose(s2, s1, rtol=0, atol=1e-12 * np.abs(s1).max())
    np.testing.assert_allclose(s3, s1, rtol=0, atol=1e-12 * np.abs(s1).max())
    flat = s1.reshape(6, -1)
    assert np.all(flat[np.arange(6), np.argmax(np.abs(flat), axis=1)] > 0)
    mass = first.mass
    np.testing.assert_allclose(np.einsum("kd,d,kd->k", flat, mass, flat), 1.0, rtol=1e-10)
