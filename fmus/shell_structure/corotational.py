"""Element-independent corotational kinematics for 4-node flat shells (triangles included).

Each element carries a frame R = [e1 e2 e3] fitted to its current nodes x_a:
e3 along the cross product of the diagonals n = (x3 - x1) x (x4 - x2), e1 along the
in-plane part of g = x2 + x3 - x1 - x4 (for a triangle, x4 = x3, so n is its normal and g
its first edge). The deformational displacements in that frame are

    u_a = R^T (x_a - c) - X_a,      theta_a = 4 vee(skew(Rd_a)) / (1 + tr Rd_a),

with Rd_a = R^T R_a R0, c the centroid, X_a the initial local coordinates, R_a the nodal
rotation and R0 the initial frame. theta is the "tangent-scaled" rotation measure,
2 tan(phi/2) n for a rotation by phi about n (Felippa & Haugen 2005, sec. 5): phi to
second order, like the "sine" measure vee(skew(Rd)) = sin(phi) n, but without its
spurious zero-energy states: the sine measure vanishes at phi = pi about any axis, so a
node flipped by pi relative to its element costs no energy and has no bending stiffness
left there. A weakly held node (the apex of the delta wing, tied by one triangle, whose
drilling spring is 1e-3 of the membrane) fell into that state in large limit cycles on a
16-element mesh; the tangent-scaled measure grows without bound towards pi.

The local element is linear, f_loc = K_loc d_loc,
and the global force is its pull-back f = J^T f_loc with J = d(d_loc)/d(q), where the
global increments q are nodal translations and nodal spins (delta R_a = spin(w_a) R_a).

The consistent tangent (Nour-Omid & Rankin 1991, CMAME 93; Felippa & Haugen 2005, CMAME
194) is K = J^T K_loc J + K_geo, where K_geo, the derivative of J^T at fixed f_loc, holds
the rotation of the nodal forces and moments with the frame (the paper's third integral of
eq. 27), the derivative of the frame's spin matrix G and of the rotation measure. Every
piece is written out below and checked against finite differences in the tests.

Shapes: n_el elements, 4 slots (triangles repeat node 3 in slot 4 with zero weight and
zero stiffness), 24 element dofs node-major [x, y, z, rx, ry, rz].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ShellError
# optional: a compiled residual (see linear_residual); numba is None without it
from .kernel_cache import compile_loop, numba
from .rotations import cross, dot, spin

_SIGN_G = np.array([-1.0, 1.0, 1.0, -1.0])        # g = x2 + x3 - x1 - x4
_C13 = np.array([-1.0, 0.0, 1.0, 0.0])            # d13 = x3 - x1
_C24 = np.array([0.0, -1.0, 0.0, 1.0])            # d24 = x4 - x2


def _node_sum(a: np.ndarray) -> np.ndarray:
    """Sum over the 4 node slots of (n_el, 4, ...); faster than a.sum(axis=1) there."""
    return a[:, 0] + a[:, 1] + a[:, 2] + a[:, 3]


@dataclass
class Frames:
    """Current element frames and what their derivatives need; all arrays per element."""

    R: np.ndarray          # (n_el, 3, 3) columns e1, e2, e3
    Rt: np.ndarray         # (n_el, 3, 3) R^T, rows e1, e2, e3, contiguous (batched matmuls
                           # with a transposed view are about 2.5 times slower)
    centroid: np.ndarray   # (n_el, 3)
    d13: np.ndarray        # (n_el, 3) diagonals x3 - x1 and x4 - x2
    d24: np.ndarray
    n_norm: np.ndarray     # (n_el,) |d13 x d24|
    g_vec: np.ndarray      # (n_el, 3)
    pg_norm: np.ndarray    # (n_el,) |g projected on the element plane|
    e3g: np.ndarray        # (n_el,) e3 . g
    Dn: np.ndarray | None = None   # (n_el, 3, 12) d n / d x (node-major translations)
    G: np.ndarray | None = None    # (n_el, 3, 12) frame spin: delta phi = G @ delta x


def frames(x: np.ndarray, weights: np.ndarray, derivatives: bool = True) -> Frames:
    """Frames of elements with current node positions x (n_el, 4, 3).

    ``derivatives`` also forms the matrices Dn and G (for tangents); residuals do without
    them through :func:`frame_spin` and the element-frame sums of :func:`apply_JT`.
    """
    n_el = x.shape[0]
    centroid = (weights[:, None, :] @ x)[:, 0]
    d13 = x[:, 2] - x[:, 0]
    d24 = x[:, 3] - x[:, 1]
    n_vec = cross(d13, d24)
    n_norm = np.sqrt(dot(n_vec, n_vec))
    e3 = n_vec / n_norm[:, None]
    g_vec = x[:, 1] + x[:, 2] - x[:, 0] - x[:, 3]
    e3g = dot(e3, g_vec)
    pg = g_vec - e3g[:, None] * e3
    pg_norm = np.sqrt(dot(pg, pg))
    e1 = pg / pg_norm[:, None]
    e2 = cross(e3, e1)
    R = np.stack([e1, e2, e3], axis=2)
    fr = Frames(R, np.stack([e1, e2, e3], axis=1), centroid, d13, d24, n_norm, g_vec, pg_norm,
                e3g)
    if not derivatives:
        return fr

    # d n / d x_a = c13_a * (-spin(d24)) + c24_a * spin(d13)
    s13, s24 = spin(d13), spin(d24)
    Dn = (-_C13[None, :, None, None] * s24[:, None] + _C24[None, :, None, None] * s13[:, None])
    fr.Dn = Dn.transpose(0, 2, 1, 3).reshape(n_el, 3, 12)
    Dg = np.kron(_SIGN_G, np.eye(3))[None]                      # (1, 3, 12)
    A = ((np.einsum("ei,ej->eij", e2, e1) - np.einsum("ei,ej->eij", e1, e2)) / n_norm[:, None, None]
         - (e3g / (n_norm * pg_norm))[:, None, None] * np.einsum("ei,ej->eij", e3, e2))
    B = np.einsum("ei,ej->eij", e3, e2) / pg_norm[:, None, None]
    fr.G = A @ fr.Dn + B @ Dg
    return fr


def frame_spin(fr: Frames, dx: np.ndarray) -> np.ndarray:
    """Frame spin G @ dx for node translations dx (n_el, 4, 3) -> (n_el, 3)."""
    e1, e2, e3 = fr.R[:, :, 0], fr.R[:, :, 1], fr.R[:, :, 2]
    dn = cross(dx[:, 2] - dx[:, 0], fr.d24) + cross(fr.d13, dx[:, 3] - dx[:, 1])
    dg = dx[:, 1] + dx[:, 2] - dx[:, 0] - dx[:, 3]
    n1, n2 = dot(e1, dn), dot(e2, dn)
    gamma = fr.e3g / (fr.n_norm * fr.pg_norm)
    e2dg = dot(e2, dg) / fr.pg_norm
    return ((e2 * n1[:, None] - e1 * n2[:, None]) / fr.n_norm[:, None]
            + e3 * (e2dg - gamma * n2)[:, None])


def rotation_gather_index(conn: np.ndarray) -> np.ndarray:
    """Index (n_el, 3, 4, 3) into nodal rotations (n_nodes, 3, 3), flattened, for
    :func:`gather_rotations`."""
    return (9 * conn[:, None, :, None] + 3 * np.arange(3)[None, :, None, None]
            + np.arange(3)[None, None, None, :])


def gather_rotations(R_nodes: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Element nodal rotations (n_el, 4, 3, 3) = R_nodes[conn], stored in the memory layout
    (e, i, a, j) that :func:`kinematics` multiplies without copying; index from
    :func:`rotation_gather_index`."""
    return np.take(R_nodes, index).transpose(0, 2, 1, 3)


@dataclass
class Kinematics:
    frames: Frames
    d_loc: np.ndarray      # (n_el, 24) deformational displacements in the element frame
    J: np.ndarray          # (n_el, 24, 24) d d_loc / d q
    r: np.ndarray          # (n_el, 4, 3) x_a - c (global components)
    Rd: np.ndarray         # (n_el, 4, 3, 3) deformational nodal rotations
    theta: np.ndarray      # (n_el, 4, 3) rotation measure (tangent-scaled)
    H: np.ndarray          # (n_el, 4, 3, 3) d theta / d psi
    r_loc: np.ndarray      # (n_el, 4, 3) R^T (x_a - c), element-frame components
    scale: np.ndarray      # (n_el, 4) c = 4 / (1 + tr Rd): theta = c vee(skew(Rd))


def kinematics(x: np.ndarray, Rn: np.ndarray, X_loc: np.ndarray, R0: np.ndarray,
               weights: np.ndarray, jacobian: bool = True) -> Kinematics:
    """Deformational displacements and (if ``jacobian``) their Jacobian J.

    x (n_el, 4, 3) current positions, Rn (n_el, 4, 3, 3) nodal rotations, X_loc (n_el, 4, 3)
    initial local coordinates, R0 (n_el, 3, 3) initial frames, weights (n_el, 4) centroid.
    Residual evaluations do without J: :func:`apply_J` and :func:`apply_JT` act with it.
    """
    n_el = x.shape[0]
    fr = frames(x, weights, derivatives=jacobian)
    R = fr.R
    Rt = fr.Rt
    r = x - fr.centroid[:, None, :]
    # Rd_a = R^T Rn_a R0 as two products and no transposing copies, in the memory layout
    # (e, i, a, k): R^T on the four Rn_a side by side, (3, 3) @ (3, 12), then R0 on the
    # rows (i, a) of that, (12, 3) @ (3, 3). Rn_cols is a view if Rn was gathered in the
    # memory layout (e, i, a, j) (:func:`gather_rotations`), a copy otherwise.
    Rn_cols = Rn.transpose(0, 2, 1, 3).reshape(n_el, 3, 12)
    Rd = ((Rt @ Rn_cols).reshape(n_el, 12, 3) @ R0).reshape(n_el, 3, 4, 3)
    Rd = np.ascontiguousarray(Rd.transpose(0, 2, 1, 3))
    # the sine measure s = vee(skew(Rd)) and its derivative ds/dpsi = (tr(Rd) I - Rd) / 2
    # (delta Rd = spin(delta psi) Rd, so that d tr(Rd) = -2 s . delta psi); the measure
    # theta = c s, c = 4 / (1 + tr Rd), has d theta = (c ds/dpsi + theta theta^T / 2) dpsi
    sine = 0.5 * np.stack([Rd[..., 2, 1] - Rd[..., 1, 2], Rd[..., 0, 2] - Rd[..., 2, 0],
                           Rd[..., 1, 0] - Rd[..., 0, 1]], axis=-1)
    half_trace = 0.5 * (Rd[..., 0, 0] + Rd[..., 1, 1] + Rd[..., 2, 2])
    scale = 2.0 / (0.5 + half_trace)
    theta = scale[..., None] * sine
    H = (-0.5 * scale)[..., None, None] * Rd
    for i in range(3):
        H[..., i, i] += scale * half_trace
    H += 0.5 * theta[..., :, None] * theta[..., None, :]
    r_loc = r @ R
    # subtracted apart from d_loc: on the strided d_loc[..., :3] it is 5 x slower
    d_loc = np.concatenate([r_loc - X_loc, theta], axis=2).reshape(n_el, 24)
    if not jacobian:
        return Kinematics(fr, d_loc, None, r, Rd, theta, H, r_loc, scale)

    # translation rows: R^T [ (delta_ab - w_b) I + spin(r_a) G_b ]
    # rotation rows: H_a R^T (delta w_a - G delta x)
    HRt = H @ Rt[:, None]                                  # (e, a, 3, 3)
    spin_rows = np.empty((n_el, 4, 6, 3))                  # what multiplies G, per row
    spin_rows[:, :, :3] = Rt[:, None] @ spin(r)
    spin_rows[:, :, 3:] = -HRt
    J = np.zeros((n_el, 24, 4, 6))
    J[:, :, :, :3] = (spin_rows.reshape(n_el, 24, 3) @ fr.G).reshape(n_el, 24, 4, 3)
    J5 = J.reshape(n_el, 4, 6, 4, 6)
    eye_minus_w = np.eye(4)[None] - weights[:, None, :]  # (e, a, b)
    J5[:, :, :3, :, :3] += eye_minus_w[:, :, None, :, None] * Rt[:, None, :, None, :]
    idx = np.arange(4)
    J5[:, idx, 3:, idx, 3:] = HRt.transpose(1, 0, 2, 3)
    return Kinematics(fr, d_loc, J.reshape(n_el, 24, 24), r, Rd, theta, H, r_loc, scale)


def apply_J(kin: Kinematics, q: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """J @ q for element vectors q (n_el, 24) [translations, spins], without forming J."""
    n_el = q.shape[0]
    q = q.reshape(n_el, 4, 6)
    R = kin.frames.R
    dx = q[:, :, :3]
    phi = frame_spin(kin.frames, dx)
    dc = (weights[:, None, :] @ dx)[:, 0]
    du = dx - dc[:, None] + cross(kin.r, phi[:, None])
    du_loc = du @ R
    dpsi = (q[:, :, 3:] - phi[:, None]) @ R
    dtheta = (kin.H @ dpsi[..., None])[..., 0]
    return np.concatenate([du_loc, dtheta], axis=2).reshape(n_el, 24)


def apply_JT(kin: Kinematics, f_loc: np.ndarray, weights: np.ndarray,
             resultants: bool = True):
    """J^T @ f_loc (n_el, 24) -> (global element forces (n_el, 24), F, m, Q).

    F (n_el, 4, 3) nodal forces and m (n_el, 4, 3) nodal moments in global axes, Q (n_el, 3)
    their out-of-balance about the centroid, sum(F x r - m), which the frame spin carries.
    Without ``resultants`` (residuals) F and Q are not formed and come back as None.

    Everything is summed in the element frame, where e1, e2, e3 are the unit vectors and
    cross products keep their form (R is proper), and rotated to global axes in one product
    at the end; G^T Q (the nodal forces of the frame moment Q) in element-frame components.
    """
    n_el = f_loc.shape[0]
    fr = kin.frames
    f_loc = f_loc.reshape(n_el, 4, 6)
    # contiguous arrays throughout: numpy is several times slower on strided 3-vectors
    f_x = f_loc[:, :, :3].copy()
    m_loc = np.einsum("eai,eaij->eaj", f_loc[:, :, 3:], kin.H)
    r_loc = kin.r_loc
    q = _node_sum(cross(f_x, r_loc) - m_loc)               # R^T Q
    q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2]
    inv_nn = 1.0 / fr.n_norm
    gamma = fr.e3g * inv_nn / fr.pg_norm
    # alpha = (q2 / |n|, -(q1 / |n| + gamma q3), 0), b = (0, q3 / |pg|, 0); node a gets
    # c13_a (d24 x alpha) - c24_a (d13 x alpha) + s_a b
    alpha_1, alpha_2, b_2 = q2 * inv_nn, -(q1 * inv_nn + gamma * q3), q3 / fr.pg_norm
    d13 = r_loc[:, 2] - r_loc[:, 0]
    d24 = r_loc[:, 3] - r_loc[:, 1]

    def cross_alpha_plus_b(d):
        return np.stack([-d[:, 2] * alpha_2, d[:, 2] * alpha_1 + b_2,
                         d[:, 0] * alpha_2 - d[:, 1] * alpha_1], axis=1)

    a13_b, a24_b = cross_alpha_plus_b(d24), cross_alpha_plus_b(d13)
    f_sum = _node_sum(f_x)
    loc_x = f_x - weights[:, :, None] * f_sum[:, None]
    loc_x[:, 0] -= a13_b
    loc_x[:, 1] += a24_b
    loc_x[:, 2] += a13_b
    loc_x[:, 3] -= a24_b
    glob = np.concatenate([loc_x, m_loc], axis=1) @ fr.Rt
    f = np.concatenate([glob[:, :4], glob[:, 4:]], axis=2).reshape(n_el, 24)
    m = glob[:, 4:]
    if not resultants:
        return f, None, m, None
    F = f_x @ fr.Rt
    Q = (fr.R @ q[:, :, None])[:, :, 0]
    return f, F, m, Q


def geometric_stiffness(kin: Kinematics, f_loc: np.ndarray, weights: np.ndarray,
                        pulled_back=None) -> np.ndarray:
    """d(J^T f_loc)/dq at fixed local force f_loc (n_el, 24) -> (n_el, 24, 24).

    ``pulled_back``: the result of apply_JT(kin, f_loc, weights) where already at hand.
    """
    fr = kin.frames
    n_el = f_loc.shape[0]
    R = fr.R
    _, F, m, Q = apply_JT(kin, f_loc, weights) if pulled_back is None else pulled_back
    F_sum = F.sum(axis=1)
    G = fr.G                                                              # (e, 3, 12)
    Gt = G.transpose(0, 2, 1)
    G1 = G[:, None]                                                       # (e, 1, 3, 12)

    # d(H^T f)/d psi = L psi. For the sine measure's H_s = (tr(Rd) I - Rd) / 2 it is
    # L_s = -f s^T - Rd^T spin(f) / 2; with H = c H_s + theta theta^T / 2 (kinematics),
    # dc = c theta^T dpsi / 2 and d theta = H dpsi,
    #   L = c L_s + (c H_s^T f) theta^T / 2 + (theta f^T + (theta . f) I) H / 2,
    # where c H_s^T f = H^T f - theta (theta . f) / 2 and c s = theta
    f_rot = f_loc.reshape(n_el, 4, 6)[:, :, 3:]
    theta, H, c = kin.theta, kin.H, kin.scale
    tf = np.einsum("eai,eai->ea", theta, f_rot)                         # theta . f
    HTf = np.einsum("eaij,eai->eaj", H, f_rot)                          # H^T f
    cHsTf = HTf - 0.5 * tf[..., None] * theta
    L = (-f_rot[..., :, None] * theta[..., None, :]
         - (0.5 * c)[..., None, None] * (kin.Rd.transpose(0, 1, 3, 2) @ spin(f_rot))
         + 0.5 * cHsTf[..., :, None] * theta[..., None, :]
         + 0.5 * theta[..., :, None] * HTf[..., None, :]                # f^T H = (H^T f)^T
         + 0.5 * tf[..., None, None] * H)
    M = R[:, None] @ L @ R.transpose(0, 2, 1)[:, None]                   # R L R^T

    K = np.zeros((n_el, 4, 6, 4, 6))
    sF = spin(F)                                                          # (e, 4, 3, 3)
    # delta F_a = -spin(F_a) G dx
    dF = -(sF @ G1)                                                       # (e, 4, 3, 12)
    # delta m_a = (-spin(m_a) - M_a) G dx + M_a dw_a
    dm_x = -((spin(m) + M) @ G1)
    K[:, :, 3:, :, :3] = dm_x.reshape(n_el, 4, 3, 4, 3)
    idx = np.arange(4)
    K[:, idx, 3:, idx, 3:] = M.transpose(1, 0, 2, 3)

    # delta Q on dx and dw
    s_F_sum = spin(F_sum)
    dQ_x = (spin(kin.r) @ sF).sum(axis=1) @ G                             # (e, 3, 12)
    dQ_x += sF.transpose(0, 2, 1, 3).reshape(n_el, 3, 12)
    dQ_x -= (s_F_sum[:, :, None, :] * weights[:, None, :, None]).reshape(n_el, 3, 12)
    dQ_x -= dm_x.sum(axis=1)
    dQ_w = -M.transpose(0, 2, 1, 3).reshape(n_el, 3, 12)

    dF_sum = -(s_F_sum @ G)                                               # (e, 3, 12)
    Kxx = dF.reshape(n_el, 12, 12)
    Kxx -= (weights[:, :, None, None] * dF_sum[:, None]).reshape(n_el, 12, 12)
    Kxx += Gt @ dQ_x
    Kxx += _frame_spin_derivative(fr, Q)
    K[:, :, :3, :, :3] = Kxx.reshape(n_el, 4, 3, 4, 3)
    K[:, :, :3, :, 3:] = (Gt @ dQ_w).reshape(n_el, 4, 3, 4, 3)
    return K.reshape(n_el, 24, 24)


# second derivative of alpha . (d13 x d24) in the node pair (a, b): _HESS_AB[a, b] spin(alpha)
_HESS_AB = np.outer(_C24, _C13) - np.outer(_C13, _C24)


def _frame_spin_derivative(fr: Frames, Q: np.ndarray) -> np.ndarray:
    """d(G^T Q)/dx at fixed Q (n_el, 3) -> (n_el, 12, 12).

    G^T Q = Dn^T alpha + Dg^T b with alpha = A^T Q and b = B^T Q (see :func:`frames`);
    Dg, the derivative of g, is the constant kron(_SIGN_G, I).
    """
    n_el = Q.shape[0]
    R = fr.R
    Rt = R.transpose(0, 2, 1)                                             # rows e1, e2, e3
    e1, e2 = R[:, :, 0], R[:, :, 1]
    nn, pgn, e3g = fr.n_norm, fr.pg_norm, fr.e3g
    Dn, G = fr.Dn, fr.G
    q = (Q[:, None, :] @ R)[:, 0]                                         # q_k = e_k . Q
    q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2]
    gamma = e3g / (nn * pgn)

    dE = -(spin(Rt) @ G[:, None])                                         # (e, k, 3, 12)
    dq = cross(Rt, Q[:, None, :]) @ G                                     # (e, k, 12)
    eDn = Rt @ Dn                                                         # (e, k, 12)
    eDg = (_SIGN_G[None, None, :, None] * Rt[:, :, None, :]).reshape(n_el, 3, 12)
    d_nn = eDn[:, 2]
    d_pgn = eDg[:, 0] - (e3g / nn)[:, None] * eDn[:, 0]
    d_e3g = (pgn / nn)[:, None] * eDn[:, 0] + eDg[:, 2]
    d_gamma = d_e3g / (nn * pgn)[:, None] - gamma[:, None] * (d_nn / nn[:, None]
                                                              + d_pgn / pgn[:, None])

    def outer(vec, row):
        return vec[:, :, None] * row[:, None, :]

    t = (e1 * q2[:, None] - e2 * q1[:, None])
    d_alpha = ((dE[:, 0] * q2[:, None, None] + outer(e1, dq[:, 1]) - dE[:, 1] * q1[:, None, None]
                - outer(e2, dq[:, 0])) / nn[:, None, None]
               - outer(t, d_nn) / (nn**2)[:, None, None]
               - outer(e2, d_gamma * q3[:, None] + gamma[:, None] * dq[:, 2])
               - (gamma * q3)[:, None, None] * dE[:, 1])
    alpha = t / nn[:, None] - (gamma * q3)[:, None] * e2
    d_b = ((outer(e2, dq[:, 2]) + q3[:, None, None] * dE[:, 1]) / pgn[:, None, None]
           - outer(e2 * q3[:, None], d_pgn) / (pgn**2)[:, None, None])

    K = Dn.transpose(0, 2, 1) @ d_alpha
    K4 = K.reshape(n_el, 4, 3, 12)                 # Dg^T d_b: row block a gets _SIGN_G[a] d_b
    K4[:, 1:3] += d_b[:, None]
    K4[:, 0] -= d_b
    K4[:, 3] -= d_b
    s_alpha = spin(alpha)
    K5 = K.reshape(n_el, 4, 3, 4, 3)
    for a, b in zip(*np.nonzero(_HESS_AB)):        # 8 node pairs of the constant pattern
        if _HESS_AB[a, b] > 0:
            K5[:, a, :, b, :] += s_alpha
        else:
            K5[:, a, :, b, :] -= s_alpha
    return K


# ----------------------------------------------------------------------------- compiled
# The residual of the linear local element is what a time step evaluates most (about nine
# times per coupled step). In numpy it is some 150 array operations on (n_el, 4, 3) arrays,
# about 1.2 ms on the 561-element wing; one compiled loop over the elements does the same
# arithmetic in about 0.2 ms. numba is optional: without it (or with a damping rate to add,
# or the von Karman local element) the numpy functions above are used, which the loop is
# tested against.

def _element_frame(x, weights, e, R, c, pg):
    """The frame of element ``e`` as :func:`frames` forms it, in loops for the compiled
    kernels: R (3, 3) gets the columns e1, e2, e3 and c (3,) the centroid, pg (3,) is
    scratch; returns (|n|, |pg|, e3 . g)."""
    for i in range(3):
        c[i] = (weights[e, 0] * x[e, 0, i] + weights[e, 1] * x[e, 1, i]
                + weights[e, 2] * x[e, 2, i] + weights[e, 3] * x[e, 3, i])
    d13_0 = x[e, 2, 0] - x[e, 0, 0]
    d13_1 = x[e, 2, 1] - x[e, 0, 1]
    d13_2 = x[e, 2, 2] - x[e, 0, 2]
    d24_0 = x[e, 3, 0] - x[e, 1, 0]
    d24_1 = x[e, 3, 1] - x[e, 1, 1]
    d24_2 = x[e, 3, 2] - x[e, 1, 2]
    n_0 = d13_1 * d24_2 - d13_2 * d24_1
    n_1 = d13_2 * d24_0 - d13_0 * d24_2
    n_2 = d13_0 * d24_1 - d13_1 * d24_0
    n_norm = np.sqrt(n_0 * n_0 + n_1 * n_1 + n_2 * n_2)
    R[0, 2] = n_0 / n_norm
    R[1, 2] = n_1 / n_norm
    R[2, 2] = n_2 / n_norm
    e3g = 0.0
    for i in range(3):
        pg[i] = x[e, 1, i] + x[e, 2, i] - x[e, 0, i] - x[e, 3, i]      # g
        e3g += R[i, 2] * pg[i]
    for i in range(3):
        pg[i] -= e3g * R[i, 2]
    pg_norm = np.sqrt(pg[0] * pg[0] + pg[1] * pg[1] + pg[2] * pg[2])
    for i in range(3):
        R[i, 0] = pg[i] / pg_norm
    R[0, 1] = R[1, 2] * R[2, 0] - R[2, 2] * R[1, 0]                  # e2 = e3 x e1
    R[1, 1] = R[2, 2] * R[0, 0] - R[0, 2] * R[2, 0]
    R[2, 1] = R[0, 2] * R[1, 0] - R[1, 2] * R[0, 0]
    return n_norm, pg_norm, e3g


def _deformational_rotation(R, Rn, R0, e, a, T, Rd_a):
    """Rd_a = R^T Rn[e, a] R0[e] (3, 3) in loops, T (3, 3) scratch (see
    :func:`kinematics`)."""
    for i in range(3):
        for j in range(3):
            T[i, j] = (R[0, i] * Rn[e, a, 0, j] + R[1, i] * Rn[e, a, 1, j]
                       + R[2, i] * Rn[e, a, 2, j])
    for i in range(3):
        for j in range(3):
            Rd_a[i, j] = T[i, 0] * R0[e, 0, j] + T[i, 1] * R0[e, 1, j] + T[i, 2] * R0[e, 2, j]


def _rotation_measure(Rd_a, theta):
    """theta (3,) = c vee(skew(Rd_a)), the tangent-scaled measure of :func:`kinematics`,
    in loops; returns (c, half_trace), c = 4 / (1 + tr Rd_a)."""
    half_trace = 0.5 * (Rd_a[0, 0] + Rd_a[1, 1] + Rd_a[2, 2])
    c = 2.0 / (0.5 + half_trace)
    theta[0] = 0.5 * c * (Rd_a[2, 1] - Rd_a[1, 2])
    theta[1] = 0.5 * c * (Rd_a[0, 2] - Rd_a[2, 0])
    theta[2] = 0.5 * c * (Rd_a[1, 0] - Rd_a[0, 1])
    return c, half_trace


def _local_force(K_blocks, groups, e, d, f):
    """f = K_loc d (24,) of element ``e`` from K_loc's blocks on the two dof groups
    (:func:`local_stiffness_blocks`), in loops."""
    for b in range(2):
        for i in range(12):
            acc = 0.0
            for j in range(12):
                acc += K_blocks[e, b, i, j] * d[groups[b, j]]
            f[groups[b, i]] = acc


def _linear_residual_loop(x, Rn, weights, X_loc, R0, K_blocks, groups, out):
    """The residual path of :func:`frames`, :func:`kinematics` (no Jacobian), K_loc d_loc
    and :func:`apply_JT` (no resultants) in one loop over the elements, the same formulas
    and names; for :func:`linear_residual`, whose arguments it takes, with K_loc as its
    blocks on the dof groups (:func:`local_stiffness_blocks`); ``out`` (n_el, 24) receives
    the global element forces."""
    R = np.empty((3, 3))            # current frame, columns e1, e2, e3
    c = np.empty(3)
    pg = np.empty(3)
    r_loc = np.empty((4, 3))        # R^T (x_a - c)
    Rd = np.empty((4, 3, 3))        # R^T Rn_a R0
    scale = np.empty(4)             # c of the rotation measure
    T = np.empty((3, 3))
    d = np.empty(24)                # d_loc, node-major [u (3), theta (3)]
    f = np.empty(24)                # f_loc
    m_loc = np.empty((4, 3))
    loc_x = np.empty((4, 3))
    q = np.empty(3)
    f_sum = np.empty(3)
    for e in range(x.shape[0]):
        # frame: e3 along d13 x d24, e1 along the in-plane part of g
        n_norm, pg_norm, e3g = _element_frame(x, weights, e, R, c, pg)
        # deformational displacements and rotations
        for a in range(4):
            for k in range(3):
                r_loc[a, k] = (R[0, k] * (x[e, a, 0] - c[0]) + R[1, k] * (x[e, a, 1] - c[1])
                               + R[2, k] * (x[e, a, 2] - c[2]))
                d[6 * a + k] = r_loc[a, k] - X_loc[e, a, k]
            _deformational_rotation(R, Rn, R0, e, a, T, Rd[a])
            scale[a], _ = _rotation_measure(Rd[a], d[6 * a + 3:6 * a + 6])
        # f_loc = K_loc d on the two uncoupled dof groups of the flat local element (half
        # of K_loc's entries; reading K_loc bounds this loop)
        _local_force(K_blocks, groups, e, d, f)
        # pull-back J^T f_loc: moments m = H^T f_theta with
        # H = c (half_trace I - Rd / 2) + theta theta^T / 2, the frame moment
        # q = R^T Q = sum(f_x x r_loc - m) and its nodal forces
        for k in range(3):
            q[k] = 0.0
            f_sum[k] = 0.0
        for a in range(4):
            half_trace = 0.5 * (Rd[a, 0, 0] + Rd[a, 1, 1] + Rd[a, 2, 2])
            tf = 0.5 * (d[6 * a + 3] * f[6 * a + 3] + d[6 * a + 4] * f[6 * a + 4]
                        + d[6 * a + 5] * f[6 * a + 5])
            for j in range(3):
                m_loc[a, j] = scale[a] * (half_trace * f[6 * a + 3 + j] - 0.5 * (
                    f[6 * a + 3] * Rd[a, 0, j] + f[6 * a + 4] * Rd[a, 1, j]
                    + f[6 * a + 5] * Rd[a, 2, j])) + tf * d[6 * a + 3 + j]
            q[0] += f[6 * a + 1] * r_loc[a, 2] - f[6 * a + 2] * r_loc[a, 1] - m_loc[a, 0]
            q[1] += f[6 * a + 2] * r_loc[a, 0] - f[6 * a] * r_loc[a, 2] - m_loc[a, 1]
            q[2] += f[6 * a] * r_loc[a, 1] - f[6 * a + 1] * r_loc[a, 0] - m_loc[a, 2]
            for k in range(3):
                f_sum[k] += f[6 * a + k]
        inv_nn = 1.0 / n_norm
        gamma = e3g * inv_nn / pg_norm
        alpha_1 = q[1] * inv_nn
        alpha_2 = -(q[0] * inv_nn + gamma * q[2])
        b_2 = q[2] / pg_norm
        for a in range(4):
            for k in range(3):
                loc_x[a, k] = f[6 * a + k] - weights[e, a] * f_sum[k]
        # v = d x alpha + b, taken from one node and given to another: for d = d24
        # from node 1 to node 3, for d = d13 from node 4 to node 2 (slots 0..3)
        for i_from, i_to, minus, plus in ((1, 3, 0, 2), (0, 2, 3, 1)):
            d0 = r_loc[i_to, 0] - r_loc[i_from, 0]
            d1 = r_loc[i_to, 1] - r_loc[i_from, 1]
            d2 = r_loc[i_to, 2] - r_loc[i_from, 2]
            v0 = -d2 * alpha_2
            v1 = d2 * alpha_1 + b_2
            v2 = d0 * alpha_2 - d1 * alpha_1
            loc_x[minus, 0] -= v0
            loc_x[minus, 1] -= v1
            loc_x[minus, 2] -= v2
            loc_x[plus, 0] += v0
            loc_x[plus, 1] += v1
            loc_x[plus, 2] += v2
        for a in range(4):
            for i in range(3):
                out[e, 6 * a + i] = (R[i, 0] * loc_x[a, 0] + R[i, 1] * loc_x[a, 1]
                                     + R[i, 2] * loc_x[a, 2])
                out[e, 6 * a + 3 + i] = (R[i, 0] * m_loc[a, 0] + R[i, 1] * m_loc[a, 1]
                                         + R[i, 2] * m_loc[a, 2])


if numba is not None:
    _element_frame = compile_loop(_element_frame)
    _deformational_rotation = compile_loop(_deformational_rotation)
    _rotation_measure = compile_loop(_rotation_measure)
    _local_force = compile_loop(_local_force)
_compiled_loop = None if numba is None else compile_loop(_linear_residual_loop)


def compiled_residual_available() -> bool:
    """Whether :func:`linear_residual` runs compiled (numba is installed)."""
    return _compiled_loop is not None


def prepare_compiled_residual() -> None:
    """Compile (or load from numba's cache) the loop of :func:`linear_residual` now, with a
    one-element call, so that the first time step does not pay for it (seconds)."""
    if _compiled_loop is None or _compiled_loop.signatures:
        return
    X_loc = np.array([[[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]])
    # the argument types of a model's calls: Rn as gather_rotations lays it out
    Rn = gather_rotations(np.eye(3)[None], rotation_gather_index(np.zeros((1, 4), np.int64)))
    linear_residual(X_loc.copy(), Rn, X_loc, np.eye(3)[None], np.full((1, 4), 0.25),
                    np.zeros((1, 2, 12, 12)))


def linear_residual(x: np.ndarray, Rn: np.ndarray, X_loc: np.ndarray, R0: np.ndarray,
                    weights: np.ndarray, K_blocks: np.ndarray) -> np.ndarray:
    """Global element forces J^T K_loc d_loc (n_el, 24) of the linear local element, as
    :func:`kinematics` (no Jacobian), K_loc @ d_loc and :func:`apply_JT` give them, in one
    compiled loop; arguments as :func:`kinematics`, K_blocks (n_el, 2, 12, 12) from
    :func:`local_stiffness_blocks`. Requires numba (:func:`compiled_residual_available`);
    agrees with the numpy path to round-off."""
    if _compiled_loop is None:
        raise ShellError("linear_residual needs numba, which is not installed")
    out = np.empty((x.shape[0], 24))
    _compiled_loop(x, Rn, weights, X_loc, R0, K_blocks, DOF_GROUPS, out)
    return out


#: element dofs (node-major, 6 per node) of the membrane group (u, v, drill) and of the
#: bending group (w, rx, ry) of a flat local element, which K_loc does not couple
DOF_GROUPS = np.array([[6 * a + k for a in range(4) for k in (0, 1, 5)],
                       [6 * a + k for a in range(4) for k in (2, 3, 4)]], dtype=np.int64)


def local_stiffness_blocks(K_loc: np.ndarray) -> np.ndarray | None:
    """K_loc (n_el, 24, 24) -> its blocks (n_el, 2, 12, 12) on :data:`DOF_GROUPS`, or None
    where K_loc couples the groups (not a flat-element stiffness)."""
    membrane, bending = DOF_GROUPS
    if np.any(K_loc[:, membrane][:, :, bending] != 0.0):
        return None
    blocks = np.stack([K_loc[:, membrane][:, :, membrane], K_loc[:, bending][:, :, bending]],
                      axis=1)
    return np.ascontiguousarray(blocks)
