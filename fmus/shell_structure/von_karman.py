"""Total-Lagrangian von Karman plate on the same elements (the paper's lower-fidelity model).

In each element's initial frame the membrane strain gains the von Karman terms

    eps = eps_lin(u, v) + [w,x^2 / 2, w,y^2 / 2, w,x w,y]

with grad w from the compatible (bilinear / linear) interpolation of the nodal w at the
membrane integration points; bending (DKQ / DKT) and drilling stay linear. The incompatible
membrane modes are condensed exactly for every configuration: their amplitudes minimise
the element energy, a = -K_aa^-1 sum_g w_g Ba^T hD (B d + eps_nl), so the force is the
gradient of the condensed energy and the tangent its Hessian, including the initial-stress
matrix sum_g w_g Gw^T [[Nx, Nxy], [Nxy, Ny]] Gw.
"""

from __future__ import annotations

import numpy as np

from .elements import (MEMBRANE_DOFS, membrane_condensation,
                       membrane_gauss_operators, plane_stress_matrix)
from .theories import ElementData, _to_global, _to_local, linear_transformation

_W_DOFS = np.array([6 * a + 2 for a in range(4)])
_DOFS12 = np.concatenate([MEMBRANE_DOFS, _W_DOFS])     # (u1, v1, ..., u4, v4, w1..w4)


class VonKarmanElements:
    """Precomputed operators; :meth:`forces` evaluates the theory for element vectors."""

    def __init__(self, ed: ElementData, thickness: float, E: float, nu: float,
                 drill_factor: float):
        xy = ed.X_loc[..., :2]
        if np.abs(ed.X_loc[..., 2]).max() > 1e-9 * np.abs(xy).max():
            raise ValueError("von_karman needs flat elements")
        n_el = len(xy)
        ops = membrane_gauss_operators(xy, ed.is_tri)
        self.B, self.Ba, self.w, self.Gw = ops.B, ops.Ba, ops.w, ops.Gw
        K_cc, K_ca, K_aa_inv = membrane_condensation(xy, ed.is_tri, thickness, E, nu)
        self.K_aa_inv = K_aa_inv
        self.hD = thickness * plane_stress_matrix(np.full(n_el, E), np.full(n_el, nu))
        K_mem = K_cc - K_ca @ K_aa_inv @ K_ca.transpose(0, 2, 1)
        self.K_rest = ed.K_loc.copy()                       # bending + drilling
        self.K_rest[:, MEMBRANE_DOFS[:, None], MEMBRANE_DOFS[None, :]] -= K_mem
        self.R0 = ed.R0
        self.T = linear_transformation(ed.R0)
        self.n_el = n_el

    # The contractions below are batched matrix products over the elements (Gauss points
    # and strain components folded into one axis where they are summed): about five times
    # faster than the equivalent multi-operand einsum calls on the paper's mesh.
    def _strains(self, q12: np.ndarray):
        """Strain pieces at the Gauss points for local (d_m, w) vectors (n_el, 12)."""
        d_m, w_n = q12[:, :8], q12[:, 8:]
        grad = _per_point(self.Gw, w_n)                                 # (e, g, 2)
        gx, gy = grad[..., 0], grad[..., 1]
        eps_nl = np.stack([0.5 * gx**2, 0.5 * gy**2, gx * gy], axis=-1)  # (e, g, 3)
        # B_nl = d eps_nl / d w: rows [wx Gx, wy Gy, wy Gx + wx Gy]
        Gx, Gy = self.Gw[:, :, 0, :], self.Gw[:, :, 1, :]
        b_hat = np.empty(self.B.shape[:3] + (12,))                      # (e, g, 3, 12)
        b_hat[..., :8] = self.B
        b_hat[:, :, 0, 8:] = gx[..., None] * Gx
        b_hat[:, :, 1, 8:] = gy[..., None] * Gy
        b_hat[:, :, 2, 8:] = gy[..., None] * Gx + gx[..., None] * Gy
        eps_c = _per_point(self.B, d_m) + eps_nl
        return grad, eps_c, b_hat

    def _stress(self, eps: np.ndarray) -> np.ndarray:
        """Membrane resultants hD eps at the Gauss points (n_el, g, 3)."""
        return eps @ self.hD.transpose(0, 2, 1)

    def _modes(self, eps_c: np.ndarray) -> np.ndarray:
        """Incompatible-mode amplitudes (n_el, 4) minimising the energy for strain eps_c."""
        rhs = _gauss_sum(self.w, self.Ba, self._stress(eps_c))
        return -(self.K_aa_inv @ rhs[..., None])[..., 0]

    def forces(self, q: np.ndarray, v: np.ndarray, beta: float, tangent: bool):
        """q, v (n_el, 24) global element vectors -> (f, k_mat, k_geo) as in theories.py."""
        f_loc, k_mat_loc, k_geo_loc = self.local_forces(
            _to_local(self.R0, q), _to_local(self.R0, v) if beta else None, beta, tangent)
        f = _to_global(self.R0, f_loc)
        if not tangent:
            return f, None, None
        T = self.T
        return f, T.transpose(0, 2, 1) @ k_mat_loc @ T, T.transpose(0, 2, 1) @ k_geo_loc @ T

    def local_forces(self, ql: np.ndarray, vl: np.ndarray | None, beta: float, tangent: bool):
        """Element-frame vectors ql, vl (n_el, 24) -> (f_loc, k_mat_loc, k_geo_loc).

        Also the local element of the corotational theory with ``local_strains =
        "von_karman"``, where ql are the deformational displacements.
        """
        q12 = ql[:, _DOFS12]
        grad, eps_c, b_hat = self._strains(q12)
        eps = eps_c + _per_point(self.Ba, self._modes(eps_c))
        N = self._stress(eps)
        f_rest = ql if not beta else ql + beta * vl
        f_loc = (self.K_rest @ f_rest[..., None])[..., 0]
        N_total = N
        if beta:
            rate_c = _per_point(b_hat, vl[:, _DOFS12])
            rate = rate_c + _per_point(self.Ba, self._modes(rate_c))
            N_total = N + beta * self._stress(rate)
        f_loc[:, _DOFS12] += _gauss_sum(self.w, b_hat, N_total)
        if not tangent:
            return f_loc, None, None
        n_el = self.n_el
        weighted = (self.w[..., None, None] * b_hat).reshape(n_el, -1, 12).transpose(0, 2, 1)
        hD = self.hD[:, None]
        k_uu = weighted @ (hD @ b_hat).reshape(n_el, -1, 12)
        k_ua = weighted @ (hD @ self.Ba).reshape(n_el, -1, 4)
        k12 = k_uu - k_ua @ self.K_aa_inv @ k_ua.transpose(0, 2, 1)
        n_mat = np.stack([np.stack([N[..., 0], N[..., 2]], -1),
                          np.stack([N[..., 2], N[..., 1]], -1)], -2)     # (e, g, 2, 2)
        Gw_weighted = (self.w[..., None, None] * self.Gw).reshape(n_el, -1, 4)
        k_sigma = Gw_weighted.transpose(0, 2, 1) @ (n_mat @ self.Gw).reshape(n_el, -1, 4)
        k_mat_loc = self.K_rest.copy()
        k_mat_loc[:, _DOFS12[:, None], _DOFS12[None, :]] += k12
        k_geo_loc = np.zeros_like(k_mat_loc)
        k_geo_loc[:, _W_DOFS[:, None], _W_DOFS[None, :]] = k_sigma
        return f_loc, k_mat_loc, k_geo_loc

    def strain_energy(self, q: np.ndarray) -> float:
        return self.local_strain_energy(_to_local(self.R0, q))

    def local_strain_energy(self, ql: np.ndarray) -> float:
        _, eps_c, _ = self._strains(ql[:, _DOFS12])
        eps = eps_c + _per_point(self.Ba, self._modes(eps_c))
        membrane = 0.5 * np.einsum("eg,egi,eij,egj->", self.w, eps, self.hD, eps)
        rest = 0.5 * np.einsum("ei,eij,ej->", ql, self.K_rest, ql)
        return float(membrane + rest)


def _per_point(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A (e, g, i, j) times the element vectors x (e, j) at every Gauss point -> (e, g, i)."""
    return (A @ x[:, None, :, None])[..., 0]


def _gauss_sum(w: np.ndarray, A: np.ndarray, s: np.ndarray) -> np.ndarray:
    """sum_g w_g A_g^T s_g for A (e, g, i, j), s (e, g, i), w (e, g) -> (e, j)."""
    n_el = len(w)
    weighted = (w[..., None] * s).reshape(n_el, 1, -1)
    return (weighted @ A.reshape(n_el, -1, A.shape[-1]))[:, 0]


__all__ = ["VonKarmanElements"]
