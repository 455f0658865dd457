"""Pressure loads on the bilinear element surface (paper eq. 16 and 21).

The nodal force of node a is f_a = integral of N_a p n dA over the current surface
x(s, t) = sum N_a x_a, with p(s, t) = sum N_b p_b and n dA = (x_s x x_t) ds dt. The
integrand is at most cubic in each of s and t, so 2 x 2 Gauss integration is exact. A
triangle is the collapsed quad (x4 = x3, p4 = p3): still exact for its flat surface, with
total force p * area for uniform pressure. Positive pressure pushes along +n (counter-
clockwise node order seen from +n).
"""

from __future__ import annotations

import numpy as np

from .rotations import cross, spin

_GP = np.array([-1.0, 1.0]) / np.sqrt(3.0)
_S, _T = np.meshgrid(_GP, _GP, indexing="ij")
_S, _T = _S.ravel(), _T.ravel()                           # (4,) Gauss points, weights 1
_NODE_S = np.array([-1.0, 1.0, 1.0, -1.0])
_NODE_T = np.array([-1.0, -1.0, 1.0, 1.0])
N = 0.25 * (1 + _S[:, None] * _NODE_S) * (1 + _T[:, None] * _NODE_T)      # (gp, a)
N_S = 0.25 * _NODE_S * (1 + _T[:, None] * _NODE_T)                         # (gp, a)
N_T = 0.25 * _NODE_T * (1 + _S[:, None] * _NODE_S)


def pressure_forces(x: np.ndarray, p: np.ndarray, stiffness: bool = False):
    """Follower pressure on current node positions.

    x (n_el, 4, 3) m, p (n_el, 4) Pa -> forces (n_el, 4, 3) N and, if ``stiffness``, the
    load stiffness -d f / d x (n_el, 12, 12) (non-symmetric), else None.
    """
    x_s = N_S @ x                                                 # (e, g, 3)
    x_t = N_T @ x
    area_vec = cross(x_s, x_t)
    p_g = p @ N.T                                                 # (e, g)
    forces = N.T @ (p_g[:, :, None] * area_vec)
    if not stiffness:
        return forces, None
    # d(area_vec)/d x_b = -spin(x_t) N_s,b + spin(x_s) N_t,b, at each Gauss point g
    n_el = x.shape[0]
    d_area = (spin(x_s)[:, :, :, None, :] * N_T[None, :, None, :, None]
              - spin(x_t)[:, :, :, None, :] * N_S[None, :, None, :, None])   # (e, g, i, b, j)
    # k_a = -sum_g N_ga p_g d_area_g: one (4 x 4) @ (4 x 36) product per element
    weights = -(N[None] * p_g[:, :, None]).transpose(0, 2, 1)                 # (e, a, g)
    k = weights @ d_area.reshape(n_el, 4, 36)
    return forces, k.reshape(n_el, 4, 3, 4, 3).reshape(n_el, 12, 12)


def reference_pressure_forces(x0: np.ndarray, p: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Pressure along a fixed direction on the reference surface (linear, von Karman).

    x0 (n_el, 4, 3), p (n_el, 4), normal (n_el, 3) unit -> (n_el, 4, 3).
    """
    x_s = np.einsum("ga,eai->egi", N_S, x0)
    x_t = np.einsum("ga,eai->egi", N_T, x0)
    area = np.linalg.norm(np.cross(x_s, x_t), axis=-1)           # (e, g)
    p_g = p @ N.T
    return np.einsum("ga,eg,eg,ei->eai", N, p_g, area, normal)
