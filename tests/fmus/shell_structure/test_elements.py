"""Linear flat-shell element kernels: patch tests, rigid-body modes, analytic benchmarks."""

import numpy as np
import pytest

from fmus.shell_structure.elements import (
    BENDING_DOFS, MEMBRANE_DOFS, bending_gauss_operators, check_element_shapes,
    condensed_membrane_stiffness, drilling_operator, element_areas, local_stiffness,
    lumped_mass, membrane_condensation, membrane_gauss_operators, plane_stress_matrix,
)
from fmus.shell_structure.errors import ShellInputError
from fmus.shell_structure.mesh import rectangle_mesh

E, NU, H = 2.0e11, 0.3, 0.01

# MacNeal & Harder (1985) patch: 0.24 x 0.12 rectangle, four distorted interior nodes.
PATCH_NODES = np.array([[0.0, 0.0], [0.24, 0.0], [0.24, 0.12], [0.0, 0.12],
                        [0.04, 0.02], [0.18, 0.03], [0.16, 0.08], [0.08, 0.08]])
PATCH_QUADS = np.array([[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7], [4, 5, 6, 7]])
PATCH_INTERIOR = np.array([4, 5, 6, 7])


def split_into_triangles(quads, which=None):
    """Split the quads (all, or the boolean mask ``which``) along diagonal 1-3."""
    which = np.ones(len(quads), bool) if which is None else which
    keep = quads[~which]
    q = quads[which]
    tri = np.concatenate([q[:, [0, 1, 2, 2]], q[:, [0, 2, 3, 3]]])
    return np.concatenate([keep, tri])


def patch_elements(kind):
    if kind == "quad":
        return PATCH_QUADS
    if kind == "tri":
        return split_into_triangles(PATCH_QUADS)
    return split_into_triangles(PATCH_QUADS, np.array([1, 0, 1, 0, 0], bool))   # mixed


def is_triangle(elements):
    return elements[:, 3] == elements[:, 2]


def assemble(n_nodes, elements, K_el):
    """Dense global matrix (6 n_nodes)^2; the duplicated node of a triangle adds zeros."""
    dofs = (6 * elements[:, :, None] + np.arange(6)).reshape(len(elements), 24)
    K = np.zeros((6 * n_nodes, 6 * n_nodes))
    np.add.at(K, (dofs[:, :, None], dofs[:, None, :]), K_el)
    return K


def solve(K, fixed, prescribed, f=None):
    """Solve K u = f with u = prescribed on the boolean mask ``fixed`` (all (n_dof,))."""
    free = ~fixed
    f = np.zeros(len(K)) if f is None else f
    u = np.where(fixed, prescribed, 0.0)
    u[free] = np.linalg.solve(K[np.ix_(free, free)], f[free] - K[np.ix_(free, fixed)] @ u[fixed])
    return u


def element_vectors(u_nodes, elements):
    """(n_el, 24) element vectors from nodal (n_nodes, 6)."""
    return u_nodes[elements].reshape(len(elements), 24)


def distorted_elements(n_tri, n_quad, seed=1):
    """Random valid distorted quads (perturbed squares) and triangles, with a rotation."""
    rng = np.random.default_rng(seed)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    xy = square + 0.25 * rng.uniform(-1, 1, (n_quad + n_tri, 4, 2))
    is_tri = np.arange(n_quad + n_tri) >= n_quad
    xy[is_tri, 3] = xy[is_tri, 2]
    scale = rng.uniform(0.05, 3.0, len(xy))[:, None, None]
    angle = rng.uniform(0, 2 * np.pi, len(xy))
    rot = np.stack([np.stack([np.cos(angle), -np.sin(angle)], -1),
                    np.stack([np.sin(angle), np.cos(angle)], -1)], -2)
    return scale * np.einsum("eij,eaj->eai", rot, xy) + rng.normal(size=(len(xy), 1, 2)), is_tri


def rigid_body_vectors(xy):
    """(n_el, 24, 6): 3 translations and 3 small rotations about x, y, z at node positions."""
    x, y = xy[..., 0], xy[..., 1]
    R = np.zeros(xy.shape[:1] + (4, 6, 6))
    for k in range(3):
        R[:, :, k, k] = 1.0
    R[:, :, 2, 3], R[:, :, 3, 3] = y, 1.0                 # about x: w = y, theta_x = 1
    R[:, :, 2, 4], R[:, :, 4, 4] = -x, 1.0                # about y: w = -x, theta_y = 1
    R[:, :, 0, 5], R[:, :, 1, 5], R[:, :, 5, 5] = -y, x, 1.0  # about z (drilling)
    return R.reshape(len(xy), 24, 6)


def active_dofs(is_tri_element):
    return np.arange(18) if is_tri_element else np.arange(24)


# ------------------------------------------------------------------------ patch tests

@pytest.mark.parametrize("kind", ["quad", "tri", "mixed"])
def test_membrane_patch_linear_field_is_exact(kind):
    elements = patch_elements(kind)
    is_tri = is_triangle(elements)
    xy = PATCH_NODES[elements]
    x, y = PATCH_NODES.T
    exx, eyy, gxy, omega = 1e-3, -4e-4, 6e-4, 2e-3
    exact = np.zeros((len(PATCH_NODES), 6))
    exact[:, 0] = exx * x + (0.5 * gxy - omega) * y + 1e-3
    exact[:, 1] = (0.5 * gxy + omega) * x + eyy * y - 2e-3
    exact[:, 5] = omega
    fixed = np.ones((len(PATCH_NODES), 6), bool)
    fixed[PATCH_INTERIOR] = False                        # all six dofs free inside

    K = assemble(len(PATCH_NODES), elements, local_stiffness(xy, is_tri, H, E, NU))
    u = solve(K, fixed.ravel(), exact.ravel()).reshape(-1, 6)
    np.testing.assert_allclose(u[:, :5], exact[:, :5], rtol=0, atol=1e-10 * np.abs(exact).max())
    # theta_z is held by the ~1e-3 weaker drilling spring, so round-off is amplified there
    np.testing.assert_allclose(u[:, 5], exact[:, 5], rtol=0, atol=1e-9 * omega)

    # constant strain at every integration point, modes recovered as a = -K_aa^-1 K_ac d
    d = element_vectors(u, elements)[:, MEMBRANE_DOFS]
    _, K_ca, K_aa_inv = membrane_condensation(xy, is_tri, H, E, NU)
    alpha = -np.einsum("eab,eib,ei->ea", K_aa_inv, K_ca, d)
    ops = membrane_gauss_operators(xy, is_tri)
    eps = np.einsum("egki,ei->egk", ops.B, d) + np.einsum("egka,ea->egk", ops.Ba, alpha)
    used = ops.w > 0
    np.testing.assert_allclose(eps[used], np.broadcast_to([exx, eyy, gxy], eps[used].shape),
                               rtol=0, atol=1e-10 * exx)
    np.testing.assert_allclose(alpha, 0.0, atol=1e-12)


@pytest.mark.parametrize("kind", ["quad", "tri", "mixed"])
def test_bending_patch_constant_curvature_is_exact(kind):
    elements = patch_elements(kind)
    is_tri = is_triangle(elements)
    xy = PATCH_NODES[elements]
    x, y = PATCH_NODES.T
    a, b, c = 2.0e-2, -1.0e-2, 3.0e-2                    # w = (a x^2 + b y^2 + c x y) / 2
    exact = np.zeros((len(PATCH_NODES), 6))
    exact[:, 2] = 0.5 * (a * x * x + b * y * y + c * x * y) + 1e-4 * (1 + x - y)
    exact[:, 3] = b * y + 0.5 * c * x - 1e-4             # theta_x = w,y
    exact[:, 4] = -(a * x + 0.5 * c * y) - 1e-4          # theta_y = -w,x
    fixed = np.ones((len(PATCH_NODES), 6), bool)
    fixed[PATCH_INTERIOR] = False

    K = assemble(len(PATCH_NODES), elements, local_stiffness(xy, is_tri, H, E, NU))
    u = solve(K, fixed.ravel(), exact.ravel()).reshape(-1, 6)
    np.testing.assert_allclose(u, exact, rtol=0, atol=1e-12 * np.abs(exact).max())

    ops = bending_gauss_operators(xy, is_tri)
    kappa = np.einsum("egki,ei->egk", ops.Bk, element_vectors(u, elements)[:, BENDING_DOFS])
    expected = np.array([-a, -b, -c])                    # beta_x = -w,x, beta_y = -w,y
    used = ops.w > 0
    np.testing.assert_allclose(kappa[used], np.broadcast_to(expected, kappa[used].shape),
                               rtol=0, atol=1e-10 * np.abs(expected).max())
    moments = H ** 3 / 12 * np.einsum("kl,egl->egk", plane_stress_matrix(E, NU)[0], kappa)
    m_exact = H ** 3 / 12 * plane_stress_matrix(E, NU)[0] @ expected
    np.testing.assert_allclose(moments[used], np.broadcast_to(m_exact, moments[used].shape),
                               rtol=0, atol=1e-10 * np.abs(m_exact).max())


# ------------------------------------------------------------------------ element properties

@pytest.mark.parametrize("n_tri, n_quad", [(0, 6), (6, 0), (3, 3)])
def test_exactly_six_rigid_body_modes(n_tri, n_quad):
    xy, is_tri = distorted_elements(n_tri, n_quad)
    K = local_stiffness(xy, is_tri, H, E, NU)
    np.testing.assert_array_equal(K, np.swapaxes(K, 1, 2))
    rigid = rigid_body_vectors(xy)
    for e in range(len(xy)):
        act = active_dofs(is_tri[e])
        Ke = K[e][np.ix_(act, act)]
        scale = np.abs(Ke).max()
        # the rigid-body motions carry no force, to round-off
        assert np.abs(Ke @ rigid[e][act]).max() < 1e-12 * scale * np.abs(rigid[e]).max()
        eig = np.linalg.eigvalsh(Ke)
        assert eig[0] > -1e-13 * eig[-1]                  # positive semi-definite
        assert np.all(np.abs(eig[:6]) < 1e-12 * eig[-1])
        assert eig[6] > 1e-9 * eig[-1]                    # the 7th is a genuine stiffness
        if is_tri[e]:
            assert not K[e][18:].any() and not K[e][:, 18:].any()


@pytest.mark.parametrize("n_tri, n_quad", [(0, 5), (5, 0)])
def test_stiffness_is_frame_invariant(n_tri, n_quad):
    """Rotating and translating the element's in-plane coordinates rotates K consistently."""
    xy, is_tri = distorted_elements(n_tri, n_quad, seed=3)
    phi = 0.7
    c, s = np.cos(phi), np.sin(phi)
    rot = np.array([[c, -s], [s, c]])
    K0 = local_stiffness(xy, is_tri, H, E, NU)
    K1 = local_stiffness(xy @ rot.T + [3.0, -1.0], is_tri, H, E, NU)
    T_node = np.eye(6)
    T_node[:2, :2] = rot
    T_node[3:5, 3:5] = rot
    T = np.kron(np.eye(4), T_node)
    np.testing.assert_allclose(T @ K0 @ T.T, K1, rtol=0, atol=1e-10 * np.abs(K0).max())


@pytest.mark.parametrize("n_tri, n_quad", [(0, 4), (4, 0)])
def test_operator_partition_weights_and_taylor_correction(n_tri, n_quad):
    xy, is_tri = distorted_elements(n_tri, n_quad, seed=5)
    area = element_areas(xy, is_tri)
    ops = membrane_gauss_operators(xy, is_tri)
    bops = bending_gauss_operators(xy, is_tri)
    np.testing.assert_allclose(ops.w.sum(1), area, rtol=1e-13)
    np.testing.assert_allclose(bops.w.sum(1), area, rtol=1e-13)
    # gradients of a partition of unity sum to 0 and reproduce grad x = I
    np.testing.assert_allclose(ops.Gw.sum(-1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("egia,eaj->egij", ops.Gw, xy),
                               np.broadcast_to(np.eye(2), (len(xy), 4, 2, 2)), atol=1e-12)
    # Taylor's correction: constant stress does no work on the incompatible modes
    np.testing.assert_allclose(np.einsum("eg,egka->eka", ops.w, ops.Ba), 0.0, atol=1e-13)
    assert np.abs(ops.Ba).max() > 0 if n_quad else not ops.Ba.any()


def test_local_stiffness_is_built_from_the_public_operators():
    """The blocks of local_stiffness are what the exposed operators integrate to."""
    xy, is_tri = distorted_elements(3, 3, seed=9)
    h = np.linspace(0.005, 0.02, len(xy))
    K = local_stiffness(xy, is_tri, h, E, NU, drill_factor=0.0)
    D = plane_stress_matrix(E, NU)[0]
    ops = membrane_gauss_operators(xy, is_tri)
    K_cc, K_ca, K_aa_inv = membrane_condensation(xy, is_tri, h, E, NU)
    np.testing.assert_allclose(
        K_cc, np.einsum("eg,egki,kl,eglj,e->eij", ops.w, ops.B, D, ops.B, h), rtol=1e-12)
    np.testing.assert_allclose(
        K_ca, np.einsum("eg,egki,kl,eglj,e->eij", ops.w, ops.B, D, ops.Ba, h),
        rtol=0, atol=1e-12 * np.abs(K_cc).max())
    assert not K_ca[is_tri].any()
    np.testing.assert_array_equal(K_aa_inv[is_tri], np.broadcast_to(np.eye(4), (3, 4, 4)))
    K_m = K_cc - K_ca @ K_aa_inv @ np.swapaxes(K_ca, 1, 2)
    np.testing.assert_allclose(K[:, MEMBRANE_DOFS[:, None], MEMBRANE_DOFS], K_m,
                               rtol=0, atol=1e-12 * np.abs(K_m).max())
    np.testing.assert_allclose(condensed_membrane_stiffness(xy, is_tri, h, E, NU), K_m,
                               rtol=0, atol=1e-12 * np.abs(K_m).max())
    bops = bending_gauss_operators(xy, is_tri)
    K_b = np.einsum("eg,egki,kl,eglj,e->eij", bops.w, bops.Bk, D, bops.Bk, h ** 3 / 12)
    np.testing.assert_allclose(K[:, BENDING_DOFS[:, None], BENDING_DOFS], K_b,
                               rtol=0, atol=1e-12 * np.abs(K_b).max())
    # in the linear flat element membrane and bending are uncoupled
    assert not K[:, MEMBRANE_DOFS[:, None], BENDING_DOFS].any()


def test_drilling_operator_leaves_rigid_rotation_free():
    xy, is_tri = distorted_elements(3, 3, seed=7)
    R = drilling_operator(xy, is_tri)
    np.testing.assert_allclose(np.einsum("eai,eik->eak", R, rigid_body_vectors(xy)), 0.0,
                               atol=1e-13)
    assert not R[is_tri, 3].any()
    # and a pure theta_z of one node is penalised with k_d = drill_factor E h A
    u = np.zeros((len(xy), 24))
    u[:, 5] = 1.0
    K_on = local_stiffness(xy, is_tri, H, E, NU, drill_factor=1e-3)
    K_off = local_stiffness(xy, is_tri, H, E, NU, drill_factor=0.0)
    energy = np.einsum("ei,eij,ej->e", u, K_on - K_off, u)
    np.testing.assert_allclose(energy, 1e-3 * E * H * element_areas(xy, is_tri), rtol=1e-12)


# ------------------------------------------------------------------------ in-plane bending

def strip_mesh(length, depth, n_x, n_y, skew=0.0):
    """Cantilever strip [0, L] x [-depth/2, depth/2]; interior vertical lines skewed by skew*dx."""
    m = rectangle_mesh(length, depth, n_x, n_y, origin=(0.0, -0.5 * depth))
    nodes = m.nodes[:, :2].copy()
    interior = (nodes[:, 0] > 1e-12) & (nodes[:, 0] < length - 1e-12)
    nodes[interior, 0] += skew * (length / n_x) * (2 * nodes[interior, 1] / depth)
    return nodes, m.elements, m.node_sets


@pytest.mark.parametrize("nu", [0.0, 0.3])
@pytest.mark.parametrize("n_x", [1, 4])
def test_incompatible_modes_exact_in_pure_in_plane_bending(nu, n_x):
    """Q4 + modes is exact for rectangles in pure bending (v_tip = M L^2 / 2EI); Q4 locks."""
    length, depth, h, moment = 2.0, 0.5, 0.02, 150.0
    nodes, elements, sets = strip_mesh(length, depth, n_x, 1)
    xy = nodes[elements]
    is_tri = np.zeros(len(elements), bool)
    K_im = condensed_membrane_stiffness(xy, is_tri, h, E, nu)
    K_q4 = membrane_condensation(xy, is_tri, h, E, nu)[0]
    root, tip = sets["x_min"], sets["x_max"]             # each [bottom, top]
    n_dof = 2 * len(nodes)
    fixed = np.zeros(n_dof, bool)
    fixed[2 * root] = True                               # u = 0 on the root
    fixed[2 * root[0] + 1] = True                        # v = 0 at the bottom root node
    f = np.zeros(n_dof)
    f[2 * tip] = [moment / depth, -moment / depth]       # couple = consistent linear traction
    inertia = h * depth ** 3 / 12

    tips = {}
    for name, K_el in (("im", K_im), ("q4", K_q4)):
        K = np.zeros((n_dof, n_dof))
        dofs = (2 * elements[:, :, None] + np.arange(2)).reshape(len(elements), 8)
        np.add.at(K, (dofs[:, :, None], dofs[:, None, :]), K_el)
        u = solve(K, fixed, np.zeros(n_dof), f)
        tips[name] = u[2 * tip + 1].mean()
    exact = moment * length ** 2 / (2 * E * inertia)
    assert tips["im"] == pytest.approx(exact, rel=1e-10)
    assert tips["q4"] < 0.8 * exact                      # shear locking of plain Q4


@pytest.mark.parametrize("nu", [0.0, 0.3])
def test_recovered_mode_amplitudes_match_exact_bending_field(nu):
    """a = -K_aa^-1 K_ac d on the exact pure-bending field gives its quadratic remainders."""
    a_half, b_half, kappa = 0.3, 0.1, 2e-3
    xy = np.array([[[-a_half, -b_half], [a_half, -b_half], [a_half, b_half],
                    [-a_half, b_half]]]) + [0.7, 0.2]
    is_tri = np.array([False])
    x, y = xy[0, :, 0] - 0.7, xy[0, :, 1] - 0.2
    d = np.stack([-kappa * x * y, 0.5 * kappa * (x ** 2 + nu * y ** 2)], axis=1).ravel()
    _, K_ca, K_aa_inv = membrane_condensation(xy, is_tri, H, E, nu)
    alpha = -K_aa_inv[0] @ K_ca[0].T @ d
    # (x^2 - its bilinear interpolant) = -a^2 (1 - s^2), likewise in y
    expected = [0.0, -0.5 * kappa * a_half ** 2, 0.0, -0.5 * kappa * nu * b_half ** 2]
    np.testing.assert_allclose(alpha, expected, rtol=0, atol=1e-12 * kappa * a_half ** 2)


# ------------------------------------------------------------------------ plate bending

def solve_plate(nodes2d, elements, nu, fixed_nodes_dofs, load):
    is_tri = is_triangle(elements)
    K = assemble(len(nodes2d), elements,
                 local_stiffness(nodes2d[elements], is_tri, H, E, nu))
    fixed = np.zeros((len(nodes2d), 6), bool)
    fixed[:, [0, 1, 5]] = True                           # in-plane decoupled in the linear case
    for nodes, dofs in fixed_nodes_dofs:
        fixed[np.ix_(nodes, dofs)] = True
    return solve(K, fixed.ravel(), np.zeros(K.shape[0]), load.ravel()).reshape(-1, 6)


@pytest.mark.parametrize("tri", [False, True])
def test_cantilever_strip_tip_load_matches_euler_bernoulli(tri):
    """nu = 0 makes the free-edged strip a beam: w_tip = P L^3 / 3EI."""
    length, width, load = 1.0, 0.1, 2.0
    inertia = width * H ** 3 / 12
    exact = load * length ** 3 / (3 * E * inertia)
    errors = []
    for n_x in (2, 4, 8, 32):
        m = rectangle_mesh(length, width, n_x, 1)
        elements = split_into_triangles(m.elements) if tri else m.elements
        f = np.zeros((len(m.nodes), 6))
        f[m.node_sets["x_max"], 2] = load / 2
        u = solve_plate(m.nodes[:, :2], elements, 0.0, [(m.node_sets["x_min"], range(6))], f)
        errors.append(abs(u[m.node_sets["x_max"], 2].mean() / exact - 1))
    if tri:
        assert errors[0] < 2e-2 and errors[-1] < 3e-4 and errors[-1] < errors[0] / 50
    else:
        assert max(errors) < 1e-9                        # DKQ reproduces the cubic exactly


@pytest.mark.parametrize("tri", [False, True])
def test_simply_supported_square_plate_converges_to_navier(tri):
    """Uniform load q on a hard simply supported square: w_c = 0.00406235 q a^4 / D."""
    side, q, nu = 1.0, 1.0e3, 0.3
    plate_modulus = E * H ** 3 / (12 * (1 - nu ** 2))
    exact = 0.00406235 * q * side ** 4 / plate_modulus
    errors = []
    for n in (4, 8, 16):
        m = rectangle_mesh(side, side, n, n)
        elements = split_into_triangles(m.elements) if tri else m.elements
        nodes = m.nodes[:, :2]
        nodal_area = lumped_mass(nodes[elements], is_triangle(elements), 1.0, 1.0)[:, :, 0]
        f = np.zeros((len(nodes), 6))
        np.add.at(f[:, 2], elements, q * nodal_area)
        supports = [(m.node_sets["x_min"], [2, 3]), (m.node_sets["x_max"], [2, 3]),
                    (m.node_sets["y_min"], [2, 4]), (m.node_sets["y_max"], [2, 4])]
        u = solve_plate(nodes, elements, nu, supports, f)
        centre = np.argmin(np.hypot(*(nodes - 0.5 * side).T))
        errors.append(abs(u[centre, 2] / exact - 1))
    rates = np.log2(np.array(errors[:-1]) / errors[1:])
    assert errors[-1] < (3e-3 if tri else 2e-4)
    assert np.all(rates > 1.8)                           # second-order convergence


# ------------------------------------------------------------------------ mass

@pytest.mark.parametrize("n_tri, n_quad", [(0, 5), (5, 0), (2, 3)])
def test_lumped_mass_totals(n_tri, n_quad):
    xy, is_tri = distorted_elements(n_tri, n_quad, seed=11)
    rho = 2700.0
    mass = lumped_mass(xy, is_tri, H, rho)
    area = element_areas(xy, is_tri)
    assert mass.shape == (len(xy), 4, 6) and np.all(mass[~is_tri] > 0)
    np.testing.assert_allclose(mass[..., :3].sum(1), (rho * H * area)[:, None] * [1, 1, 1],
                               rtol=1e-13)
    np.testing.assert_allclose(mass[..., 3:].sum(1),
                               (rho * H ** 3 / 12 * area)[:, None] * [1, 1, 1], rtol=1e-13)
    assert not mass[is_tri, 3].any()


def test_lumped_mass_of_a_rectangle_is_quarter_each():
    xy = np.array([[[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]]])
    mass = lumped_mass(xy, np.array([False]), 0.1, 10.0)
    np.testing.assert_allclose(mass[0, :, 0], 0.5, rtol=1e-14)


# ------------------------------------------------------------------------ bad input

GOOD_QUAD = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
BAD_ELEMENTS = {
    "clockwise": ([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]], False, "inverted"),
    "collinear": ([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], False, "zero area"),
    "coincident": ([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]], False, "coincident"),
    "arrowhead": ([[0.0, 0.0], [1.0, 0.0], [0.2, 0.2], [0.0, 1.0]], False, "non-convex"),
    "bow_tie": ([[0.0, 0.0], [2.0, 0.0], [0.5, 1.0], [2.0, 1.5]], False, "Jacobian <= 0"),
    "flat_quad": ([[0.0, 0.0], [1.0, 0.0], [2.0, 1e-8], [-1.0, 1e-8]], False, "distorted"),
    "tri_clockwise": ([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 0.0]], True, "inverted"),
    "tri_coincident": ([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0]], True, "coincident"),
    "tri_sliver": ([[0.0, 0.0], [1.0, 0.0], [0.5, 1e-9], [0.5, 1e-9]], True, "distorted"),
    "nan": ([[0.0, 0.0], [np.nan, 0.0], [1.0, 1.0], [0.0, 1.0]], False, "non-finite"),
}


@pytest.mark.parametrize("case", sorted(BAD_ELEMENTS))
def test_bad_elements_are_named(case):
    coords, tri, reason = BAD_ELEMENTS[case]
    xy = np.array([GOOD_QUAD, GOOD_QUAD, coords, GOOD_QUAD])
    is_tri = np.array([False, False, tri, False])
    with pytest.raises(ShellInputError, match=f"element 2: .*{reason}"):
        check_element_shapes(xy, is_tri)
    with pytest.raises(ShellInputError, match=f"element 17: .*{reason}"):
        check_element_shapes(xy, is_tri, ids=[5, 9, 17, 21])
    for kernel in (lambda: local_stiffness(xy, is_tri, H, E, NU),
                   lambda: lumped_mass(xy, is_tri, H, 1000.0),
                   lambda: membrane_gauss_operators(xy, is_tri)):
        with pytest.raises(ShellInputError, match="element 2"):
            kernel()


def test_all_bad_elements_are_listed_in_one_message():
    xy = np.array([GOOD_QUAD] + [BAD_ELEMENTS[c][0] for c in ("clockwise", "collinear")])
    with pytest.raises(ShellInputError, match=r"2 invalid .*element 1: .*element 2: "):
        check_element_shapes(xy, np.zeros(3, bool))


@pytest.mark.parametrize("name, kwargs", [
    ("thickness", dict(thickness=0.0)), ("E", dict(E=-1.0)), ("nu", dict(nu=0.5)),
    ("nu", dict(nu=-1.0)), ("drill_factor", dict(drill_factor=-1e-3)),
    ("thickness", dict(thickness=np.array([0.01, np.nan]))),
])
def test_bad_material_parameters_are_named(name, kwargs):
    xy = np.array([GOOD_QUAD, GOOD_QUAD], float)
    args = dict(thickness=H, E=E, nu=NU) | kwargs
    with pytest.raises(ShellInputError, match=name):
        local_stiffness(xy, np.zeros(2, bool), **args)


def test_valid_distorted_elements_pass_the_checks():
    xy, is_tri = distorted_elements(20, 20, seed=13)
    check_element_shapes(xy, is_tri)
