"""Internal forces and tangents of the three structural theories, vectorised over elements.

Each theory maps the current configuration to element force vectors (n_el, 24) and, on
request, the element material tangent and geometric (initial-stress) tangent (n_el, 24, 24).
Element dofs are node-major [x, y, z, rx, ry, rz] in global components.

- ``corotational``: element frames follow the elements (see corotational.py); the local
  element is linear; nodal rotations are finite (rotation matrices).
- ``linear``: small displacements; the local frame is the initial one.
- ``von_karman``: total Lagrangian in the initial frame with von Karman membrane strains
  (see von_karman.py).

Damping is stiffness-proportional and objective: the local force is
f_loc = K_loc (d_loc + beta * d_loc_rate) with d_loc_rate = J v, so rigid-body motion is
never damped. Its configuration dependence is left out of the tangent (it multiplies beta).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import corotational as cr
from .compiled_tangent import linear_tangent


@dataclass(frozen=True)
class ElementData:
    """What every theory needs of the undeformed elements."""

    conn: np.ndarray       # (n_el, 4) node ids
    is_tri: np.ndarray     # (n_el,) bool
    weights: np.ndarray    # (n_el, 4) centroid weights (1/4, or 1/3 and a zero)
    X: np.ndarray          # (n_el, 4, 3) initial global positions
    R0: np.ndarray         # (n_el, 3, 3) initial element frames
    X_loc: np.ndarray      # (n_el, 4, 3) initial local coordinates
    K_loc: np.ndarray      # (n_el, 24, 24) linear local stiffness

    @property
    def X_rel(self) -> np.ndarray:
        """(n_el, 4, 3) initial positions relative to the element centroid, global axes.

        Current positions are formed as X_rel + u: element-sized numbers, so the
        deformational displacements keep full precision however far the wing is from the
        origin (absolute positions would cost a factor |x| / element size in round-off).
        """
        return np.einsum("eij,eaj->eai", self.R0, self.X_loc)

    @cached_property
    def K_blocks(self) -> np.ndarray | None:
        """(n_el, 2, 12, 12) K_loc on the membrane and bending dof groups, or None where
        they are coupled (:func:`corotational.local_stiffness_blocks`)."""
        return cr.local_stiffness_blocks(self.K_loc)

    @property
    def normal0(self) -> np.ndarray:
        return self.R0[:, :, 2]


def _to_local(R0: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Global element vectors (n_el, 24) -> initial-frame components (n_el, 24)."""
    n_el = q.shape[0]
    return (q.reshape(n_el, 8, 3) @ R0).reshape(n_el, 24)          # q_k^T R0 = (R0^T q_k)^T


def _to_global(R0: np.ndarray, f: np.ndarray) -> np.ndarray:
    n_el = f.shape[0]
    return (f.reshape(n_el, 8, 3) @ R0.transpose(0, 2, 1)).reshape(n_el, 24)


def linear_transformation(R0: np.ndarray) -> np.ndarray:
    """(n_el, 24, 24) block-diagonal T0 with d_loc = T0 q."""
    n_el = R0.shape[0]
    T = np.zeros((n_el, 8, 3, 8, 3))
    idx = np.arange(8)
    T[:, idx, :, idx, :] = R0.transpose(0, 2, 1)[None]
    return T.reshape(n_el, 24, 24)


def corotational_forces(ed: ElementData, x: np.ndarray, Rn: np.ndarray, v: np.ndarray,
                        beta: float, tangent: bool, local=None, compiled: bool = True):
    """Corotational element forces and tangents.

    x (n_el, 4, 3) positions (best relative to the initial centroid, ElementData.X_rel), Rn
    (n_el, 4, 3, 3) nodal rotations, v (n_el, 24) velocities. ``local``: None for the
    linear local element K_loc, or a :class:`von_karman.VonKarmanElements` whose
    ``local_forces`` adds the von Karman (Green) membrane terms of the deformational
    displacements in the element frame: the second, stress-stiffening integral of the
    paper's eq. 27 (its initial-stress matrix), with the frame rotation (third integral)
    in :func:`corotational.geometric_stiffness` either way.

    ``compiled``: for the undamped linear local element, where numba is installed, a
    residual runs through :func:`corotational.linear_residual` (the same arithmetic, about
    four times faster) and a tangent's J and K_geo through
    :func:`compiled_tangent.linear_tangent`; False forces the numpy path.
    """
    if (compiled and local is None and not beta and cr.compiled_residual_available()
            and ed.K_blocks is not None):
        if not tangent:
            return (cr.linear_residual(x, Rn, ed.X_loc, ed.R0, ed.weights, ed.K_blocks),
                    None, None)
        J, f_loc, k_geo = linear_tangent(x, Rn, ed.X_loc, ed.R0, ed.weights, ed.K_blocks)
        Jt = J.transpose(0, 2, 1)
        return (Jt @ f_loc[:, :, None])[:, :, 0], Jt @ ed.K_loc @ J, k_geo
    kin = cr.kinematics(x, Rn, ed.X_loc, ed.R0, ed.weights, jacobian=tangent)
    if local is None:
        d = kin.d_loc + beta * cr.apply_J(kin, v, ed.weights) if beta else kin.d_loc
        f_loc = (ed.K_loc @ d[:, :, None])[:, :, 0]
        k_loc, k_sigma = ed.K_loc, None
    else:
        rate = cr.apply_J(kin, v, ed.weights) if beta else None
        f_loc, k_loc, k_sigma = local.local_forces(kin.d_loc, rate, beta, tangent)
    pulled_back = cr.apply_JT(kin, f_loc, ed.weights, resultants=tangent)
    f = pulled_back[0]
    if not tangent:
        return f, None, None
    Jt = kin.J.transpose(0, 2, 1)
    k_mat = Jt @ k_loc @ kin.J
    k_geo = cr.geometric_stiffness(kin, f_loc, ed.weights, pulled_back)
    if k_sigma is not None:
        k_geo = k_geo + Jt @ k_sigma @ kin.J
    return f, k_mat, k_geo


def linear_forces(ed: ElementData, q: np.ndarray, v: np.ndarray, beta: float, tangent: bool,
                  k_global: np.ndarray | None = None):
    """q, v (n_el, 24) global element displacements and velocities."""
    d_loc = _to_local(ed.R0, q + beta * v if beta else q)
    f = _to_global(ed.R0, np.einsum("eij,ej->ei", ed.K_loc, d_loc))
    if not tangent:
        return f, None, None
    if k_global is None:
        T = linear_transformation(ed.R0)
        k_global = (T.transpose(0, 2, 1) @ ed.K_loc @ T)
    return f, k_global, np.zeros_like(k_global)
