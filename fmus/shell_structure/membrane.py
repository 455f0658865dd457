"""Membrane kernels in the element's flat local frame: Q4 + incompatible modes, and CST.

Quads: bilinear Q4 (paper eqs. 8-9) enriched by the two nodeless Wilson modes
P1 = 1 - s^2, P2 = 1 - t^2 per displacement component (4 extra dofs), with Taylor's
correction (Taylor, Beresford & Wilson 1976): the mode derivatives are taken with the
centre Jacobian J0 and scaled by detJ0 / detJ, so that  sum_g w_g B_a(g) = 0  and a
constant stress does no work on the modes -- the patch test then passes on distorted
quads. 2x2 Gauss. Triangles (4th slot duplicating the 3rd node): constant strain, no modes.

Nothing here checks the element shapes; the public wrappers in ``elements`` do.

Shapes: n_el elements, 4 Gauss points, strains [eps_x, eps_y, gamma_xy] (3), compatible dofs
(u1, v1, ..., u4, v4) (8), incompatible amplitudes (a_u^s, a_v^s, a_u^t, a_v^t) (4), where
u = ... + a_u^s (1 - s^2) + a_u^t (1 - t^2), likewise v.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Natural coordinates of the quad's nodes, counter-clockwise from (-1, -1).
QUAD_NODE_ST = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
# 2x2 Gauss points in the order of the nodes they are nearest to; all weights 1.
_G = 1.0 / np.sqrt(3.0)
GAUSS_2X2_ST = _G * QUAD_NODE_ST


def bilinear_shape_functions(s: float, t: float) -> np.ndarray:
    """(4,) N_a(s, t) = (1 + s_a s)(1 + t_a t) / 4."""
    return 0.25 * (1.0 + QUAD_NODE_ST[:, 0] * s) * (1.0 + QUAD_NODE_ST[:, 1] * t)


def bilinear_natural_gradients(s: float, t: float) -> np.ndarray:
    """(2, 4) [dN_a/ds; dN_a/dt] of the bilinear shape functions."""
    sa, ta = QUAD_NODE_ST[:, 0], QUAD_NODE_ST[:, 1]
    return 0.25 * np.stack([sa * (1.0 + ta * t), ta * (1.0 + sa * s)])


def quad_jacobian(xy: np.ndarray, s: float, t: float):
    """Jacobian of the bilinear map at (s, t).

    xy: (n_el, 4, 2). Returns J (n_el, 2, 2) with J[e, i, j] = dx_j / dxi_i
    (xi = (s, t)), detJ (n_el,), and J^-1 (n_el, 2, 2), so that grad_x = J^-1 grad_xi.
    """
    J = np.einsum("ia,eaj->eij", bilinear_natural_gradients(s, t), xy)
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    inv = np.stack([np.stack([J[:, 1, 1], -J[:, 0, 1]], -1),
                    np.stack([-J[:, 1, 0], J[:, 0, 0]], -1)], -2) / det[:, None, None]
    return J, det, inv


def quad_shape_gradients(xy: np.ndarray, s: float, t: float):
    """(n_el, 2, 4) [dN_a/dx; dN_a/dy] of the bilinear functions at (s, t), and detJ (n_el,)."""
    _, det, inv = quad_jacobian(xy, s, t)
    return np.einsum("eij,ja->eia", inv, bilinear_natural_gradients(s, t)), det


def triangle_shape_gradients(xy: np.ndarray):
    """Constant gradients of the linear triangle on nodes 1-3 of xy (n_el, >=3, 2).

    Returns (n_el, 2, 4) [dN_a/dx; dN_a/dy] with the 4th column zero, and the signed area
    (n_el,) (positive for counter-clockwise nodes).
    """
    x, y = xy[:, :3, 0], xy[:, :3, 1]
    two_area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    grad = np.zeros((len(xy), 2, 4))
    # dN_a/dx = (y_b - y_c) / 2A, dN_a/dy = (x_c - x_b) / 2A for the cyclic (a, b, c)
    for a, b, c in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        grad[:, 0, a] = (y[:, b] - y[:, c]) / two_area
        grad[:, 1, a] = (x[:, c] - x[:, b]) / two_area
    return grad, 0.5 * two_area


def strain_operator(grad: np.ndarray) -> np.ndarray:
    """(..., 3, 2n) plane strain-displacement operator from gradients (..., 2, n).

    Acts on (u1, v1, ..., un, vn); rows [u,x, v,y, u,y + v,x].
    """
    shape = grad.shape[:-2] + (3, 2 * grad.shape[-1])
    B = np.zeros(shape)
    B[..., 0, 0::2] = grad[..., 0, :]
    B[..., 1, 1::2] = grad[..., 1, :]
    B[..., 2, 0::2] = grad[..., 1, :]
    B[..., 2, 1::2] = grad[..., 0, :]
    return B


def plane_stress_matrix(E, nu) -> np.ndarray:
    """(n, 3, 3) plane-stress D = E/(1-nu^2) [[1, nu, 0], [nu, 1, 0], [0, 0, (1-nu)/2]].

    E, nu: arrays broadcastable to (n,).
    """
    E, nu = np.broadcast_arrays(np.atleast_1d(np.asarray(E, float)),
                                np.atleast_1d(np.asarray(nu, float)))
    D = np.zeros(E.shape + (3, 3))
    c = E / (1.0 - nu ** 2)
    D[..., 0, 0] = D[..., 1, 1] = c
    D[..., 0, 1] = D[..., 1, 0] = c * nu
    D[..., 2, 2] = c * 0.5 * (1.0 - nu)
    return D


@dataclass(frozen=True)
class MembraneOps:
    """Membrane operators at the 4 integration points of each element.

    B  (n_el, 4, 3, 8): compatible strain operator on (u1, v1, ..., u4, v4).
    Ba (n_el, 4, 3, 4): incompatible-mode strain operator (Taylor-corrected) on
        (a_u^s, a_v^s, a_u^t, a_v^t); zeros for triangles.
    w  (n_el, 4): Gauss weight x detJ, so that sum_g w_g f(g) = integral of f over the
        element area. Triangles: one point (w = area, then three zeros); their constant
        B and Gw are repeated at all 4 slots.
    Gw (n_el, 4, 2, 4): [d/dx; d/dy] of the bilinear (quad) / linear (triangle) shape
        functions of the 4 nodes at the same points (4th column zero for triangles).
    """

    B: np.ndarray
    Ba: np.ndarray
    w: np.ndarray
    Gw: np.ndarray


def gauss_operators(xy: np.ndarray, is_tri: np.ndarray) -> MembraneOps:
    """Membrane operators (see MembraneOps); xy (n_el, 4, 2), is_tri (n_el,) bool."""
    n_el = len(xy)
    Gw = np.zeros((n_el, 4, 2, 4))
    Ba = np.zeros((n_el, 4, 3, 4))
    w = np.zeros((n_el, 4))
    quad = np.flatnonzero(~is_tri)
    tri = np.flatnonzero(is_tri)
    if quad.size:
        xq = xy[quad]
        _, det0, inv0 = quad_jacobian(xq, 0.0, 0.0)
        for g, (s, t) in enumerate(GAUSS_2X2_ST):
            grad, det = quad_shape_gradients(xq, s, t)
            Gw[quad, g] = grad
            w[quad, g] = det
            # d(1-s^2)/dxi = (-2s, 0), d(1-t^2)/dxi = (0, -2t); columns = modes
            dP_dxi = np.array([[-2.0 * s, 0.0], [0.0, -2.0 * t]])
            dP_dx = np.einsum("eij,jk->eik", inv0, dP_dxi) * (det0 / det)[:, None, None]
            Ba[quad, g] = strain_operator(dP_dx)
    if tri.size:
        grad, area = triangle_shape_gradients(xy[tri])
        Gw[tri] = grad[:, None]
        w[tri, 0] = area
    return MembraneOps(B=strain_operator(Gw), Ba=Ba, w=w, Gw=Gw)


def integrate_bilinear(w: np.ndarray, A: np.ndarray, C: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(n_el, i, j) sum_g w_g A_g^T C B_g for w (n_el, n_g), A (n_el, n_g, k, i),
    C (n_el, k, l), B (n_el, n_g, l, j) (as one batched matmul: einsum is slow here)."""
    n_el, n_g, n_k, n_i = A.shape
    CB = np.matmul(C[:, None], B)                                  # (n_el, n_g, k, j)
    wA = (w[:, :, None, None] * A).reshape(n_el, n_g * n_k, n_i)
    return np.matmul(np.swapaxes(wA, 1, 2), CB.reshape(n_el, n_g * n_k, -1))


def condensation(ops: MembraneOps, is_tri: np.ndarray, thickness, E, nu):
    """Blocks of the enriched membrane stiffness and the inverse of the mode block.

    With C = h D:  K_cc = sum_g w_g B^T C B (n_el, 8, 8), K_ca = sum_g w_g B^T C Ba
    (n_el, 8, 4), K_aa = sum_g w_g Ba^T C Ba (n_el, 4, 4). The modes carry no load, so
    K_ac d + K_aa a = 0 gives  a = -K_aa^-1 K_ac d  and the condensed stiffness
    K = K_cc - K_ca K_aa^-1 K_ac. For triangles K_ca = 0 and K_aa is replaced by the
    identity, so the same formulas hold (a = 0).

    thickness, E, nu: scalars or (n_el,) arrays. Returns (K_cc, K_ca, K_aa_inv).
    """
    n_el = len(ops.w)
    C = np.broadcast_to(np.asarray(thickness, float), (n_el,))[:, None, None] \
        * np.broadcast_to(plane_stress_matrix(E, nu), (n_el, 3, 3))
    K_cc = integrate_bilinear(ops.w, ops.B, C, ops.B)
    K_ca = integrate_bilinear(ops.w, ops.B, C, ops.Ba)
    K_aa = integrate_bilinear(ops.w, ops.Ba, C, ops.Ba)
    K_aa[is_tri] = np.eye(4)
    return K_cc, K_ca, np.linalg.inv(K_aa)


def condensed_stiffness(K_cc, K_ca, K_aa_inv) -> np.ndarray:
    """(n_el, 8, 8) K_cc - K_ca K_aa^-1 K_ca^T, symmetrised against round-off."""
    K = K_cc - K_ca @ K_aa_inv @ np.swapaxes(K_ca, 1, 2)
    return 0.5 * (K + np.swapaxes(K, 1, 2))
