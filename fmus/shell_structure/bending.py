"""Discrete Kirchhoff bending kernels in the element's flat local frame: DKQ and DKT.

DKT: Batoz, Bathe & Ho, IJNME 15 (1980); DKQ: Batoz & Ben Tahar, IJNME 18 (1982).
The rotations beta = (beta_x, beta_y) of the normal are interpolated quadratically
(6-node triangle / 8-node serendipity quad on the bilinear geometry map). The mid-side
values are eliminated with the discrete Kirchhoff conditions on each edge i -> j
(tangent t, length L, w cubic along the edge, beta_n linear):

    beta_s(mid) = -3/(2L) (w_j - w_i) - (beta_s,i + beta_s,j) / 4
    beta_n(mid) = (beta_n,i + beta_n,j) / 2

i.e.  beta(mid) = -3/(2L) (w_j - w_i) t + (I/2 - 3/4 t t^T)(beta_i + beta_j).

Nodal dofs (w, theta_x, theta_y) with beta_x = theta_y, beta_y = -theta_x (right-hand
rotation vector; Kirchhoff: theta_x = w,y, theta_y = -w,x). Curvatures
kappa = [beta_x,x, beta_y,y, beta_x,y + beta_y,x]; moments M = h^3/12 D kappa.

Nothing here checks the element shapes; the public wrappers in ``elements`` do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .membrane import GAUSS_2X2_ST, QUAD_NODE_ST, quad_jacobian

# beta_a = _NODE_BETA @ (w_a, theta_x_a, theta_y_a)
_NODE_BETA = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

# DKT integration: 3 interior points (exact for the quadratic kappa^T D kappa), weight 1/6
# each in (xi, eta) with L1 = 1 - xi - eta, L2 = xi, L3 = eta.
DKT_POINTS = np.array([[1.0 / 6.0, 1.0 / 6.0], [2.0 / 3.0, 1.0 / 6.0], [1.0 / 6.0, 2.0 / 3.0]])


@dataclass(frozen=True)
class BendingOps:
    """Bending operators at the 4 integration slots of each element.

    Bk (n_el, 4, 3, 12): curvature operator on (w1, theta_x1, theta_y1, ..., w4, ...).
    w  (n_el, 4): Gauss weight x detJ. Quads: 2x2 Gauss. Triangles: 3 points, then a
       zero slot (Bk zero there, columns of node 4 zero throughout).
    """

    Bk: np.ndarray
    w: np.ndarray


def _nodal_beta_maps(xy: np.ndarray, n_corner: int) -> np.ndarray:
    """(n_el, n_corner + n_corner, 2, 12) beta at corners and mid-sides as maps of the dofs.

    Mid-side k lies on the edge from corner k to corner k+1 (cyclic), the usual order of
    both the 6-node triangle (4, 5, 6 on edges 12, 23, 31) and the 8-node serendipity quad.
    """
    n_el = len(xy)
    Q = np.zeros((n_el, 2 * n_corner, 2, 12))
    for a in range(n_corner):
        Q[:, a, :, 3 * a:3 * a + 3] = _NODE_BETA
    for k in range(n_corner):
        i, j = k, (k + 1) % n_corner
        d = xy[:, j] - xy[:, i]
        L = np.hypot(d[:, 0], d[:, 1])
        t = d / L[:, None]
        Q[:, n_corner + k, :, 3 * j] = -1.5 * t / L[:, None]
        Q[:, n_corner + k, :, 3 * i] = 1.5 * t / L[:, None]
        avg = 0.5 * np.eye(2) - 0.75 * np.einsum("ei,ej->eij", t, t)   # (n_el, 2, 2)
        for a in (i, j):
            Q[:, n_corner + k, :, 3 * a:3 * a + 3] += avg @ _NODE_BETA
    return Q


def _curvature_operator(dN_dx: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """(n_el, 3, 12) kappa operator from shape gradients (n_el, 2, n) and beta maps Q."""
    dbeta = np.einsum("ejn,enid->eijd", dN_dx, Q)        # d beta_i / d x_j
    return np.stack([dbeta[:, 0, 0], dbeta[:, 1, 1], dbeta[:, 0, 1] + dbeta[:, 1, 0]], axis=1)


def _serendipity_natural_gradients(s: float, t: float) -> np.ndarray:
    """(2, 8) [dN/ds; dN/dt] of the 8-node serendipity quad (corners 1-4, mid-sides 5-8)."""
    g = np.zeros((2, 8))
    for a, (sa, ta) in enumerate(QUAD_NODE_ST):
        # N_a = (1 + sa s)(1 + ta t)(sa s + ta t - 1) / 4
        g[0, a] = 0.25 * sa * (1 + ta * t) * (2 * sa * s + ta * t)
        g[1, a] = 0.25 * ta * (1 + sa * s) * (sa * s + 2 * ta * t)
    # mid-sides on edges 12 (t = -1), 23 (s = 1), 34 (t = 1), 41 (s = -1)
    for k, tk in ((4, -1.0), (6, 1.0)):                 # N = (1 - s^2)(1 + tk t) / 2
        g[0, k] = -s * (1 + tk * t)
        g[1, k] = 0.5 * (1 - s * s) * tk
    for k, sk in ((5, 1.0), (7, -1.0)):                 # N = (1 + sk s)(1 - t^2) / 2
        g[0, k] = 0.5 * sk * (1 - t * t)
        g[1, k] = -t * (1 + sk * s)
    return g


def _quadratic_triangle_natural_gradients(xi: float, eta: float) -> np.ndarray:
    """(2, 6) [dN/dxi; dN/deta] of the 6-node triangle (corners 1-3, mid-sides 12, 23, 31)."""
    L = np.array([1.0 - xi - eta, xi, eta])
    dL = np.array([[-1.0, 1.0, 0.0], [-1.0, 0.0, 1.0]])    # (2, 3)
    g = np.zeros((2, 6))
    for a in range(3):
        g[:, a] = (4.0 * L[a] - 1.0) * dL[:, a]
    for k, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        g[:, 3 + k] = 4.0 * (L[i] * dL[:, j] + L[j] * dL[:, i])
    return g


def gauss_operators(xy: np.ndarray, is_tri: np.ndarray) -> BendingOps:
    """DKQ / DKT curvature operators (see BendingOps); xy (n_el, 4, 2), is_tri (n_el,)."""
    n_el = len(xy)
    Bk = np.zeros((n_el, 4, 3, 12))
    w = np.zeros((n_el, 4))
    quad = np.flatnonzero(~is_tri)
    tri = np.flatnonzero(is_tri)
    if quad.size:
        xq = xy[quad]
        Q = _nodal_beta_maps(xq, 4)
        for g, (s, t) in enumerate(GAUSS_2X2_ST):
            _, det, inv = quad_jacobian(xq, s, t)
            dN_dx = np.einsum("eij,jn->ein", inv, _serendipity_natural_gradients(s, t))
            Bk[quad, g] = _curvature_operator(dN_dx, Q)
            w[quad, g] = det
    if tri.size:
        xt = xy[tri, :3]
        Q = _nodal_beta_maps(xt, 3)
        J = np.stack([xt[:, 1] - xt[:, 0], xt[:, 2] - xt[:, 0]], axis=1)  # J[e,i,j]=dx_j/dxi_i
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        inv = np.linalg.inv(J)
        for g, (xi, eta) in enumerate(DKT_POINTS):
            dN_dx = np.einsum("eij,jn->ein", inv, _quadratic_triangle_natural_gradients(xi, eta))
            Bk[tri, g] = _curvature_operator(dN_dx, Q)
            w[tri, g] = det / 6.0
    return BendingOps(Bk=Bk, w=w)
