"""Linear flat-shell element kernels in each element's local frame, vectorised over elements.

The element is the paper's (sec. II.A): membrane = Q4 with two nodeless incompatible modes
(eqs. 8-9, Taylor-corrected, condensed) or CST for triangles; bending = DKQ / DKT; a small
drilling stiffness tying theta_z to the in-plane rotation of the compatible field.

Conventions
-----------
xy: (n_el, 4, 2) local in-plane node coordinates, counter-clockwise, positive area.
is_tri: (n_el,) bool; a triangle's 4th slot duplicates its 3rd node, is ignored, and gets
zero rows / columns / weights / masses.
Element dof vector (24,): node-major, per node [u, v, w, theta_x, theta_y, theta_z], the
rotations being right-hand rotation-vector components (Kirchhoff: theta_x = w,y,
theta_y = -w,x). Membrane strain [u,x, v,y, u,y + v,x], N = h D eps; curvature
[beta_x,x, beta_y,y, beta_x,y + beta_y,x] with beta_x = theta_y, beta_y = -theta_x,
M = h^3/12 D kappa; D plane stress.
Units: any consistent set (SI in this project).
"""

from __future__ import annotations

import numpy as np

from . import bending as _bending
from . import membrane as _membrane
from .bending import BendingOps
from .errors import ShellInputError
from .membrane import GAUSS_2X2_ST, MembraneOps, bilinear_shape_functions, plane_stress_matrix

__all__ = [
    "MembraneOps", "BendingOps", "plane_stress_matrix",
    "MEMBRANE_DOFS", "BENDING_DOFS", "DRILLING_DOFS",
    "element_areas", "check_element_shapes",
    "membrane_gauss_operators", "bending_gauss_operators", "drilling_operator",
    "membrane_condensation", "condensed_membrane_stiffness", "local_stiffness", "lumped_mass",
]

# Positions in the 24-dof element vector of (u1, v1, ..., u4, v4), of
# (w1, theta_x1, theta_y1, ..., w4, ...) and of (theta_z1, ..., theta_z4).
MEMBRANE_DOFS = np.array([6 * a + k for a in range(4) for k in (0, 1)])
BENDING_DOFS = np.array([6 * a + k for a in range(4) for k in (2, 3, 4)])
DRILLING_DOFS = np.array([6 * a + 5 for a in range(4)])

# Shape-quality limits, relative to the element's longest edge L_max.
_COLLAPSED_EDGE = 1e-8          # edge shorter than this x L_max: coincident nodes
_ZERO_AREA = 1e-12              # |area| below this x L_max^2: degenerate
_TOO_DISTORTED = 1e-6           # corner Jacobian / triangle 2A below this x L_max^2
_MAX_LISTED = 10


# ---------------------------------------------------------------------------- geometry

def _as_inputs(xy, is_tri):
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 3 or xy.shape[1:] != (4, 2):
        raise ShellInputError(f"xy has shape {xy.shape}: expected (n_el, 4, 2)")
    is_tri = np.asarray(is_tri, dtype=bool)
    if is_tri.shape != (len(xy),):
        raise ShellInputError(f"is_tri has shape {is_tri.shape}: expected ({len(xy)},)")
    return xy, is_tri


def element_areas(xy, is_tri) -> np.ndarray:
    """(n_el,) signed areas (positive for counter-clockwise nodes)."""
    xy, is_tri = _as_inputs(xy, is_tri)
    x, y = xy[..., 0], xy[..., 1]
    quad = 0.5 * ((x[:, 2] - x[:, 0]) * (y[:, 3] - y[:, 1])
                  - (x[:, 3] - x[:, 1]) * (y[:, 2] - y[:, 0]))
    tri = 0.5 * ((x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0])
                 - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0]))
    return np.where(is_tri, tri, quad)


def check_element_shapes(xy, is_tri, ids=None) -> None:
    """Raise ShellInputError naming every element that cannot be integrated.

    Checks: finite coordinates; no collapsed edge (coincident nodes); area > 0 (a negative
    area means clockwise / inverted); quads: the Jacobian of the bilinear map > 0 at all four
    corners (it is affine in (s, t), so this gives detJ > 0 everywhere, Gauss points
    included) -- a non-positive corner means a non-convex or inverted quad; and neither a
    quad corner nor a triangle so flat that the element is numerically degenerate
    (corner cross product or 2A below 1e-6 L_max^2, L_max its longest edge).

    ids: optional (n_el,) labels used in the message instead of the element indices.
    """
    xy, is_tri = _as_inputs(xy, is_tri)
    labels = np.arange(len(xy)) if ids is None else np.asarray(ids)
    if labels.shape != (len(xy),):
        raise ShellInputError(f"ids has shape {labels.shape}: expected ({len(xy)},)")
    problems: dict[int, str] = {}

    def flag(mask, text):
        for e in np.flatnonzero(mask):
            problems.setdefault(int(e), text(e) if callable(text) else text)

    with np.errstate(invalid="ignore", over="ignore"):   # non-finite input is flagged first
        flag(~np.isfinite(xy).all(axis=(1, 2)), "non-finite node coordinates")

        n_corner = np.where(is_tri, 3, 4)
        nxt, prv = np.array([1, 2, 3, 0]), np.array([3, 0, 1, 2])
        edge = xy[:, nxt] - xy                               # edge a -> a+1, (n_el, 4, 2)
        edge[is_tri, 2] = xy[is_tri, 0] - xy[is_tri, 2]      # triangles close 3 -> 1
        edge[is_tri, 3] = edge[is_tri, 2]
        length = np.hypot(edge[..., 0], edge[..., 1])
        l_max = np.where(np.isfinite(length), length, 0.0).max(axis=1)
        collapsed = length <= _COLLAPSED_EDGE * l_max[:, None]

        def collapsed_text(e):
            a = int(np.flatnonzero(collapsed[e])[0])
            return (f"collapsed edge between its nodes {a + 1} and {(a + 1) % n_corner[e] + 1}"
                    f" (coincident nodes, length {length[e, a]:.3g})")

        flag(l_max == 0.0, "all nodes coincident")
        flag(collapsed.any(axis=1), collapsed_text)

        area = element_areas(xy, is_tri)
        scale = l_max ** 2
        flag(np.abs(area) <= _ZERO_AREA * scale,
             lambda e: f"zero area ({area[e]:.3g}): degenerate")
        flag(area < 0.0,
             lambda e: f"negative area ({area[e]:.3g}): inverted (clockwise node order)")

        # detJ of the bilinear map at corner a is (x_(a+1) - x_a) x (x_(a-1) - x_a) / 4
        out, back = xy[:, nxt] - xy, xy[:, prv] - xy
        corner = 0.25 * (out[..., 0] * back[..., 1] - out[..., 1] * back[..., 0])
        quad = ~is_tri
        bad_corner = quad[:, None] & (corner <= 0.0)
        flag(bad_corner.any(axis=1), lambda e: (
            f"Jacobian <= 0 at its corner {int(np.flatnonzero(bad_corner[e])[0]) + 1}: "
            f"non-convex or inverted quadrilateral"))
        # 4 detJ_corner = |e1||e2| sin(corner angle); 2A for triangles
        quality = np.where(quad, 4.0 * corner.min(axis=1), 2.0 * area)
        flag(quality < _TOO_DISTORTED * scale, lambda e: (
            f"too distorted (corner angle near 0 or 180 degrees; quality "
            f"{quality[e] / scale[e]:.2g} < {_TOO_DISTORTED:g})"))

    if problems:
        bad = sorted(problems)
        listed = "; ".join(f"element {labels[e]}: {problems[e]}" for e in bad[:_MAX_LISTED])
        more = f"; and {len(bad) - _MAX_LISTED} more" if len(bad) > _MAX_LISTED else ""
        raise ShellInputError(f"{len(bad)} invalid shell element(s): {listed}{more}")


def _material(n_el, **values) -> dict:
    """Broadcast material / section parameters to (n_el,) and check their ranges."""
    out = {}
    for name, value in values.items():
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n_el,))
        if name == "nu":
            ok = np.isfinite(arr) & (arr > -1.0) & (arr < 0.5)
            allowed = "in (-1, 0.5)"
        elif name == "drill_factor":
            ok = np.isfinite(arr) & (arr >= 0.0)
            allowed = "finite and >= 0"
        else:
            ok = np.isfinite(arr) & (arr > 0.0)
            allowed = "finite and > 0"
        if not ok.all():
            bad = np.flatnonzero(~ok)
            raise ShellInputError(f"{name} = {arr[bad[0]]!r} (element(s) "
                                  f"{bad[:_MAX_LISTED].tolist()}): must be {allowed}")
        out[name] = arr
    return out


# ---------------------------------------------------------------------------- operators

def membrane_gauss_operators(xy, is_tri) -> MembraneOps:
    """Membrane operators at the 4 integration points (see MembraneOps for shapes).

    B (n_el, 4, 3, 8), Ba (n_el, 4, 3, 4), w (n_el, 4), Gw (n_el, 4, 2, 4). Quads: 2x2 Gauss
    at (s, t) = (-g,-g), (g,-g), (g,g), (-g,g), g = 1/sqrt 3. Triangles: CST, weight in slot 0.
    Strain at point g: eps = B[g] d + Ba[g] a (d = (u1, v1, ..., u4, v4), a the mode
    amplitudes (a_u^s, a_v^s, a_u^t, a_v^t)).
    """
    xy, is_tri = _as_inputs(xy, is_tri)
    check_element_shapes(xy, is_tri)
    return _membrane.gauss_operators(xy, is_tri)


def bending_gauss_operators(xy, is_tri) -> BendingOps:
    """DKQ (2x2 Gauss, same points as the membrane) / DKT (3 points + a zero slot) operators.

    Bk (n_el, 4, 3, 12) on (w1, theta_x1, theta_y1, ..., w4, theta_x4, theta_y4), w (n_el, 4).
    """
    xy, is_tri = _as_inputs(xy, is_tri)
    check_element_shapes(xy, is_tri)
    return _bending.gauss_operators(xy, is_tri)


def _centre_gradients(xy, is_tri) -> np.ndarray:
    """(n_el, 2, 4) gradients of the compatible in-plane shape functions at the centre."""
    grad = np.zeros((len(xy), 2, 4))
    quad, tri = np.flatnonzero(~is_tri), np.flatnonzero(is_tri)
    if quad.size:
        grad[quad] = _membrane.quad_shape_gradients(xy[quad], 0.0, 0.0)[0]
    if tri.size:
        grad[tri] = _membrane.triangle_shape_gradients(xy[tri])[0]
    return grad


def _drilling_operator(xy, is_tri) -> np.ndarray:
    grad = _centre_gradients(xy, is_tri)
    R = np.zeros((len(xy), 4, 24))
    for a in range(4):
        R[:, a, 6 * a + 5] = 1.0
    # omega_c = (v,x - u,y) / 2 at the centre; rows are theta_z_a - omega_c
    R[:, :, 0::6] += 0.5 * grad[:, None, 1, :]
    R[:, :, 1::6] -= 0.5 * grad[:, None, 0, :]
    R[is_tri, 3] = 0.0
    return R


def drilling_operator(xy, is_tri) -> np.ndarray:
    """(n_el, 4, 24): row a maps the element vector to theta_z_a - omega_c.

    omega_c = (dv/dx - du/dy) / 2 at the element centre from the compatible (bilinear /
    linear) membrane field, so a rigid in-plane rotation (u = -phi y, v = phi x,
    theta_z = phi) gives zero. Row 4 is zero for triangles.
    """
    xy, is_tri = _as_inputs(xy, is_tri)
    check_element_shapes(xy, is_tri)
    return _drilling_operator(xy, is_tri)


# ---------------------------------------------------------------------------- stiffness

def membrane_condensation(xy, is_tri, thickness, E, nu):
    """Blocks for the static condensation of the incompatible modes.

    Returns K_cc (n_el, 8, 8) = sum_g w B^T hD B, K_ca (n_el, 8, 4) = sum_g w B^T hD Ba and
    K_aa_inv (n_el, 4, 4) = (sum_g w Ba^T hD Ba)^-1 (the identity for triangles, whose
    K_ca is zero). The modes carry no external load, so in the linear case their amplitudes
    are  a = -K_aa^-1 K_ac d  (K_ac = K_ca^T, d the 8 in-plane nodal displacements) and the
    condensed stiffness is K_cc - K_ca K_aa^-1 K_ac. With an extra (e.g. von Karman)
    membrane strain eps_nl the stationarity of the mode dofs reads
    K_ac d + K_aa a + sum_g w Ba^T hD eps_nl = 0, solved with the same K_aa_inv.
    """
    xy, is_tri = _as_inputs(xy, is_tri)
    check_element_shapes(xy, is_tri)
    m = _material(len(xy), thickness=thickness, E=E, nu=nu)
    ops = _membrane.gauss_operators(xy, is_tri)
    return _membrane.condensation(ops, is_tri, m["thickness"], m["E"], m["nu"])


def condensed_membrane_stiffness(xy, is_tri, thickness, E, nu) -> np.ndarray:
    """(n_el, 8, 8) membrane stiffness on (u1, v1, ..., u4, v4), modes condensed out."""
    return _membrane.condensed_stiffness(*membrane_condensation(xy, is_tri, thickness, E, nu))


def local_stiffness(xy, is_tri, thickness, E, nu, drill_factor=1e-3) -> np.ndarray:
    """(n_el, 24, 24) linear stiffness in the local frame: membrane + bending + drilling.

    Membrane: Q4 + incompatible modes condensed (CST for triangles). Bending: DKQ / DKT with
    h^3/12 D. Drilling: energy k_d/2 sum_a (theta_z_a - omega_c)^2 with
    k_d = drill_factor E h A per node (A the element area). thickness, E, nu, drill_factor:
    scalars or (n_el,) arrays. Symmetric, positive semi-definite, exactly six zero-energy
    modes (rigid body) for valid elements; triangles have zero rows / columns for node 4.
    """
    xy, is_tri = _as_inputs(xy, is_tri)
    check_element_shapes(xy, is_tri)
    n_el = len(xy)
    m = _material(n_el, thickness=thickness, E=E, nu=nu, drill_factor=drill_factor)
    h, D = m["thickness"], plane_stress_matrix(m["E"], m["nu"])

    K = np.zeros((n_el, 24, 24))
    ops = _membrane.gauss_operators(xy, is_tri)
    K_m = _membrane.condensed_stiffness(*_membrane.condensation(ops, is_tri, h, m["E"], m["nu"]))
    K[:, MEMBRANE_DOFS[:, None], MEMBRANE_DOFS[None, :]] = K_m

    bops = _bending.gauss_operators(xy, is_tri)
    Db = (h ** 3 / 12.0)[:, None, None] * D
    K_b = _membrane.integrate_bilinear(bops.w, bops.Bk, Db, bops.Bk)
    K[:, BENDING_DOFS[:, None], BENDING_DOFS[None, :]] = 0.5 * (K_b + np.swapaxes(K_b, 1, 2))

    R = _drilling_operator(xy, is_tri)
    k_d = m["drill_factor"] * m["E"] * h * element_areas(xy, is_tri)
    K += k_d[:, None, None] * np.matmul(np.swapaxes(R, 1, 2), R)
    return K


# ---------------------------------------------------------------------------- mass

def lumped_mass(xy, is_tri, thickness, rho) -> np.ndarray:
    """(n_el, 4, 6) diagonal nodal masses [m, m, m, J, J, J] per element node.

    m_a = rho h int N_a dA (row sums of the consistent mass of the compatible in-plane
    shape functions, all positive for valid elements) and J_a = rho h^3/12 int N_a dA for
    theta_x, theta_y and theta_z alike: an isotropic nodal rotary inertia, chosen so the
    corotational dynamics needs no gyroscopic terms. Slot 4 is zero for triangles.
    Sums: sum_a m_a = rho h A, sum_a J_a = rho h^3/12 A.
    """
    xy, is_tri = _as_inputs(xy, is_tri)
    check_element_shapes(xy, is_tri)
    m = _material(len(xy), thickness=thickness, rho=rho)
    h = m["thickness"]
    share = np.zeros((len(xy), 4))                       # int N_a dA
    quad, tri = np.flatnonzero(~is_tri), np.flatnonzero(is_tri)
    if quad.size:
        for s, t in GAUSS_2X2_ST:
            det = _membrane.quad_jacobian(xy[quad], s, t)[1]
            share[quad] += det[:, None] * bilinear_shape_functions(s, t)[None, :]
    if tri.size:
        share[tri, :3] = element_areas(xy[tri], is_tri[tri])[:, None] / 3.0
    mass = np.empty((len(xy), 4, 6))
    mass[..., :3] = (m["rho"] * h)[:, None, None] * share[..., None]
    mass[..., 3:] = (m["rho"] * h ** 3 / 12.0)[:, None, None] * share[..., None]
    return mass
