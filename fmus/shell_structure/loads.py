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

from .corotational import compile_loop
from .rotations import cross, spin

try:                                   # optional: a compiled load (see pressure_forces)
    import numba
except ImportError:                    # pragma: no cover - depends on the environment
    numba = None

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

    Without ``stiffness`` (a residual) one compiled loop over the elements does the work
    where numba is installed (same quadrature, about a fifth of the numpy path's time).
    """
    if not stiffness and _compiled_forces is not None:
        forces = np.empty(x.shape)
        _compiled_forces(np.ascontiguousarray(x), np.ascontiguousarray(p), N, N_S, N_T, forces)
        return forces, None
    return _numpy_pressure_forces(x, p, stiffness)


def _numpy_pressure_forces(x: np.ndarray, p: np.ndarray, stiffness: bool):
    """:func:`pressure_forces` in numpy (always with ``stiffness``)."""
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


def _pressure_forces_loop(x, p, N, N_S, N_T, out):
    """The 2 x 2 Gauss quadrature of :func:`pressure_forces` (no stiffness), element by
    element: x (n_el, 4, 3), p (n_el, 4), shape functions and derivatives (gp, a);
    out (n_el, 4, 3) receives the nodal forces."""
    for e in range(x.shape[0]):
        for a in range(4):
            out[e, a, 0] = 0.0
            out[e, a, 1] = 0.0
            out[e, a, 2] = 0.0
        for g in range(4):
            s0 = s1 = s2 = t0 = t1 = t2 = p_g = 0.0
            for a in range(4):
                s0 += N_S[g, a] * x[e, a, 0]
                s1 += N_S[g, a] * x[e, a, 1]
                s2 += N_S[g, a] * x[e, a, 2]
                t0 += N_T[g, a] * x[e, a, 0]
                t1 += N_T[g, a] * x[e, a, 1]
                t2 += N_T[g, a] * x[e, a, 2]
                p_g += N[g, a] * p[e, a]
            n0 = (s1 * t2 - s2 * t1) * p_g
            n1 = (s2 * t0 - s0 * t2) * p_g
            n2 = (s0 * t1 - s1 * t0) * p_g
            for a in range(4):
                out[e, a, 0] += N[g, a] * n0
                out[e, a, 1] += N[g, a] * n1
                out[e, a, 2] += N[g, a] * n2


_compiled_forces = None if numba is None else compile_loop(_pressure_forces_loop)


def prepare_compiled_pressure() -> None:
    """Compile (or load from numba's cache) the loop of :func:`pressure_forces` now, with
    a one-element call, so that the first time step does not pay for it."""
    if _compiled_forces is not None and not _compiled_forces.signatures:
        square = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]])
        pressure_forces(square, np.ones((1, 4)))


def reference_pressure_matrix(x0: np.ndarray) -> np.ndarray:
    """The linear map of :func:`reference_pressure_forces` from nodal pressures to nodal
    force magnitudes, M[e, a, b] = sum_g N_ga N_gb |x,s x x,t|_g (n_el, 4, 4): it depends on
    the reference surface x0 (n_el, 4, 3) only, so a model computes it once."""
    x_s = np.einsum("ga,eai->egi", N_S, x0)
    x_t = np.einsum("ga,eai->egi", N_T, x0)
    area = np.linalg.norm(np.cross(x_s, x_t), axis=-1)           # (e, g)
    return np.einsum("ga,gb,eg->eab", N, N, area)


def reference_pressure_forces(x0: np.ndarray, p: np.ndarray, normal: np.ndarray,
                              matrix: np.ndarray | None = None) -> np.ndarray:
    """Pressure along a fixed direction on the reference surface (linear, von Karman).

    x0 (n_el, 4, 3), p (n_el, 4), normal (n_el, 3) unit -> (n_el, 4, 3); ``matrix``:
    :func:`reference_pressure_matrix` of x0, if the caller has it.
    """
    if matrix is None:
        matrix = reference_pressure_matrix(x0)
    return (matrix @ p[..., None]) * normal[:, None, :]
