"""The corotational tangent of the linear local element as one compiled loop (numba).

A new iteration matrix is formed about once per coupled time step in a limit-cycle
oscillation. In numpy its kinematic Jacobian J and geometric stiffness K_geo take some 400
array operations on (n_el, ...) arrays, about 10 ms on the 561-element wing, against a
fraction of that for the same arithmetic in one loop over the elements. This loop computes
exactly what :func:`corotational.kinematics` (with J), K_loc @ d_loc,
:func:`corotational.apply_JT` (its resultants) and :func:`corotational.geometric_stiffness`
compute, formula by formula and with the same names; J^T K_loc J is left to numpy's batched
matrix products, which are faster than a loop of 24 x 24 products. The tests hold it to the
numpy path. numba is optional: without it :func:`linear_tangent` is unavailable and
:func:`theories.corotational_forces` keeps the numpy path.
"""

from __future__ import annotations

import numpy as np

from .corotational import (
    _C13,
    _C24,
    _HESS_AB,
    _SIGN_G,
    DOF_GROUPS,
    _deformational_rotation,
    _element_frame,
    _local_force,
    _rotation_measure,
    compile_loop,
    numba,
)
from .errors import ShellError


def _cross_columns(v, M, scale, out):
    """out[:, k] = scale * (v x M[:, k]) for every column k of M (3, n_columns)."""
    for k in range(M.shape[1]):
        out[0, k] = scale * (v[1] * M[2, k] - v[2] * M[1, k])
        out[1, k] = scale * (v[2] * M[0, k] - v[0] * M[2, k])
        out[2, k] = scale * (v[0] * M[1, k] - v[1] * M[0, k])


def _spin_into(w, out):
    """out = spin(w) (3, 3), spin(w) @ v == w x v."""
    out[0, 0] = 0.0
    out[0, 1] = -w[2]
    out[0, 2] = w[1]
    out[1, 0] = w[2]
    out[1, 1] = 0.0
    out[1, 2] = -w[0]
    out[2, 0] = -w[1]
    out[2, 1] = w[0]
    out[2, 2] = 0.0


def _tangent_loop(x, Rn, weights, X_loc, R0, K_blocks, groups, sign_g, c13, c24, hess,
                  J_out, f_loc_out, k_geo_out):
    """Per element: J (24, 24), f_loc = K_loc d_loc (24,) and K_geo (24, 24); arguments
    as :func:`linear_tangent`, plus its constants. Names follow corotational.py."""
    R = np.empty((3, 3))            # columns e1, e2, e3
    c = np.empty(3)
    d13 = np.empty(3)
    d24 = np.empty(3)
    pg = np.empty(3)
    s13 = np.empty((3, 3))
    s24 = np.empty((3, 3))
    Dn = np.empty((3, 12))
    A = np.empty((3, 3))
    G = np.empty((3, 12))
    r = np.empty((4, 3))
    r_loc = np.empty((4, 3))
    T = np.empty((3, 3))
    Rd = np.empty((4, 3, 3))
    H = np.empty((4, 3, 3))
    HRt = np.empty((4, 3, 3))
    theta = np.empty((4, 3))
    scale = np.empty(4)             # c of the rotation measure
    S = np.empty((6, 3))            # the rows of J that multiply G, node a
    e_i = np.empty(3)
    d = np.empty(24)
    f = np.empty(24)
    m_loc = np.empty((4, 3))
    F = np.empty((4, 3))
    m = np.empty((4, 3))
    q = np.empty(3)
    Q = np.empty(3)
    F_sum = np.empty(3)
    s_f = np.empty((3, 3))
    L = np.empty((3, 3))
    HTf = np.empty(3)               # H^T f_theta of one node
    LRt = np.empty((3, 3))
    M = np.empty((4, 3, 3))
    dF = np.empty((4, 3, 12))
    dm = np.empty((4, 3, 12))
    work = np.empty((3, 12))
    s_F = np.empty((3, 3))
    P = np.empty((3, 3))            # sum_a spin(r_a) spin(F_a)
    dQ_x = np.empty((3, 12))
    dF_sum = np.empty((3, 12))
    dE = np.empty((3, 3, 12))       # d e_k / d x = -spin(e_k) G
    eQ = np.empty(3)
    dq = np.empty((3, 12))
    eDn = np.empty((3, 12))
    d_nn = np.empty(12)
    d_pgn = np.empty(12)
    d_gamma = np.empty(12)
    t = np.empty(3)
    alpha = np.empty(3)
    s_alpha = np.empty((3, 3))
    d_alpha = np.empty((3, 12))
    d_b = np.empty((3, 12))
    Kxx = np.empty((12, 12))
    for e in range(x.shape[0]):
        J = J_out[e]
        K = k_geo_out[e]
        # ---------------------------------------------------------------- frames
        nn, pgn, e3g = _element_frame(x, weights, e, R, c, pg)
        for i in range(3):
            d13[i] = x[e, 2, i] - x[e, 0, i]
            d24[i] = x[e, 3, i] - x[e, 1, i]
        gamma = e3g / (nn * pgn)
        # Dn: d n / d x_a = c13_a (-spin(d24)) + c24_a spin(d13)
        _spin_into(d13, s13)
        _spin_into(d24, s24)
        for a in range(4):
            for i in range(3):
                for j in range(3):
                    Dn[i, 3 * a + j] = -c13[a] * s24[i, j] + c24[a] * s13[i, j]
        # G = A Dn + B Dg, A = (e2 e1^T - e1 e2^T) / |n| - gamma e3 e2^T, B = e3 e2^T / |pg|
        for i in range(3):
            for k in range(3):
                A[i, k] = ((R[i, 1] * R[k, 0] - R[i, 0] * R[k, 1]) / nn
                           - gamma * R[i, 2] * R[k, 1])
        for i in range(3):
            for col in range(12):
                G[i, col] = A[i, 0] * Dn[0, col] + A[i, 1] * Dn[1, col] + A[i, 2] * Dn[2, col]
            for a in range(4):
                for j in range(3):
                    G[i, 3 * a + j] += sign_g[a] * R[i, 2] * R[j, 1] / pgn
        # ---------------------------------------------------------------- kinematics
        for a in range(4):
            for i in range(3):
                r[a, i] = x[e, a, i] - c[i]
            for k in range(3):
                r_loc[a, k] = R[0, k] * r[a, 0] + R[1, k] * r[a, 1] + R[2, k] * r[a, 2]
                d[6 * a + k] = r_loc[a, k] - X_loc[e, a, k]
            _deformational_rotation(R, Rn, R0, e, a, T, Rd[a])
            # H = c (half_trace I - Rd / 2) + theta theta^T / 2
            scale[a], half_trace = _rotation_measure(Rd[a], theta[a])
            for i in range(3):
                d[6 * a + 3 + i] = theta[a, i]
                for j in range(3):
                    H[a, i, j] = -0.5 * scale[a] * Rd[a, i, j] + 0.5 * theta[a, i] * theta[a, j]
                H[a, i, i] += scale[a] * half_trace
            for i in range(3):
                for j in range(3):
                    HRt[a, i, j] = H[a, i, 0] * R[j, 0] + H[a, i, 1] * R[j, 1] + H[a, i, 2] * R[j, 2]
        # J: translation rows R^T [(delta_ab - w_b) I + spin(r_a) G_b],
        # rotation rows H_a R^T (delta w_a - G delta x)
        J[:, :] = 0.0
        for a in range(4):
            for i in range(3):                     # R^T spin(r_a): row i is e_i x r_a
                for k in range(3):
                    e_i[k] = R[k, i]
                S[i, 0] = e_i[1] * r[a, 2] - e_i[2] * r[a, 1]
                S[i, 1] = e_i[2] * r[a, 0] - e_i[0] * r[a, 2]
                S[i, 2] = e_i[0] * r[a, 1] - e_i[1] * r[a, 0]
                for k in range(3):
                    S[3 + i, k] = -HRt[a, i, k]
            for i in range(6):
                for b in range(4):
                    for j in range(3):
                        col = 3 * b + j
                        J[6 * a + i, 6 * b + j] = (S[i, 0] * G[0, col] + S[i, 1] * G[1, col]
                                                   + S[i, 2] * G[2, col])
            for b in range(4):
                coef = (1.0 if a == b else 0.0) - weights[e, b]
                for i in range(3):
                    for j in range(3):
                        J[6 * a + i, 6 * b + j] += coef * R[j, i]
            for i in range(3):
                for j in range(3):
                    J[6 * a + 3 + i, 6 * a + 3 + j] = HRt[a, i, j]
        # ---------------------------------------------------------------- f_loc = K_loc d
        _local_force(K_blocks, groups, e, d, f)
        for i in range(24):
            f_loc_out[e, i] = f[i]
        # ---------------------------------------------------------------- resultants
        # m_loc = H^T f_theta, q = R^T Q = sum(f_x x r_loc - m_loc), F, m, Q global
        for k in range(3):
            q[k] = 0.0
            F_sum[k] = 0.0
        for a in range(4):
            for j in range(3):
                m_loc[a, j] = (f[6 * a + 3] * H[a, 0, j] + f[6 * a + 4] * H[a, 1, j]
                               + f[6 * a + 5] * H[a, 2, j])
            q[0] += f[6 * a + 1] * r_loc[a, 2] - f[6 * a + 2] * r_loc[a, 1] - m_loc[a, 0]
            q[1] += f[6 * a + 2] * r_loc[a, 0] - f[6 * a] * r_loc[a, 2] - m_loc[a, 1]
            q[2] += f[6 * a] * r_loc[a, 1] - f[6 * a + 1] * r_loc[a, 0] - m_loc[a, 2]
            for i in range(3):
                F[a, i] = R[i, 0] * f[6 * a] + R[i, 1] * f[6 * a + 1] + R[i, 2] * f[6 * a + 2]
                m[a, i] = R[i, 0] * m_loc[a, 0] + R[i, 1] * m_loc[a, 1] + R[i, 2] * m_loc[a, 2]
                F_sum[i] += F[a, i]
        for i in range(3):
            Q[i] = R[i, 0] * q[0] + R[i, 1] * q[1] + R[i, 2] * q[2]
        # ---------------------------------------------------------------- K_geo
        K[:, :] = 0.0
        for i in range(3):
            for j in range(3):
                P[i, j] = 0.0
        for a in range(4):
            # M_a = R L_a R^T, L_a = -f theta^T - c Rd^T spin(f) / 2 + (c H_s^T f) theta^T / 2
            #   + (theta (H^T f)^T + (theta . f) H) / 2, c H_s^T f = H^T f - theta (theta . f) / 2
            # (corotational.geometric_stiffness), f = f_theta
            _spin_into(f[6 * a + 3:6 * a + 6], s_f)
            tf = (theta[a, 0] * f[6 * a + 3] + theta[a, 1] * f[6 * a + 4]
                  + theta[a, 2] * f[6 * a + 5])
            for j in range(3):
                HTf[j] = (H[a, 0, j] * f[6 * a + 3] + H[a, 1, j] * f[6 * a + 4]
                          + H[a, 2, j] * f[6 * a + 5])
            for i in range(3):
                for j in range(3):
                    L[i, j] = (-f[6 * a + 3 + i] * theta[a, j]
                               - 0.5 * scale[a] * (Rd[a, 0, i] * s_f[0, j]
                                                   + Rd[a, 1, i] * s_f[1, j]
                                                   + Rd[a, 2, i] * s_f[2, j])
                               + 0.5 * (HTf[i] - 0.5 * tf * theta[a, i]) * theta[a, j]
                               + 0.5 * theta[a, i] * HTf[j] + 0.5 * tf * H[a, i, j])
            for i in range(3):
                for j in range(3):
                    LRt[i, j] = L[i, 0] * R[j, 0] + L[i, 1] * R[j, 1] + L[i, 2] * R[j, 2]
            for i in range(3):
                for j in range(3):
                    M[a, i, j] = R[i, 0] * LRt[0, j] + R[i, 1] * LRt[1, j] + R[i, 2] * LRt[2, j]
            # delta F_a = -spin(F_a) G dx; delta m_a = (-spin(m_a) - M_a) G dx + M_a dw_a
            _cross_columns(F[a], G, -1.0, dF[a])
            _cross_columns(m[a], G, -1.0, work)
            for i in range(3):
                for col in range(12):
                    dm[a, i, col] = work[i, col] - (M[a, i, 0] * G[0, col] + M[a, i, 1] * G[1, col]
                                                    + M[a, i, 2] * G[2, col])
            for i in range(3):
                for b in range(4):
                    for j in range(3):
                        K[6 * a + 3 + i, 6 * b + j] = dm[a, i, 3 * b + j]
                for j in range(3):
                    K[6 * a + 3 + i, 6 * a + 3 + j] = M[a, i, j]
            # P += spin(r_a) spin(F_a)
            _spin_into(F[a], s_F)
            for j in range(3):                     # spin(r_a) @ column j of spin(F_a)
                P[0, j] += r[a, 1] * s_F[2, j] - r[a, 2] * s_F[1, j]
                P[1, j] += r[a, 2] * s_F[0, j] - r[a, 0] * s_F[2, j]
                P[2, j] += r[a, 0] * s_F[1, j] - r[a, 1] * s_F[0, j]
        # delta Q on dx: P G + spin(F_b) - w_b spin(F_sum) - sum_a dm_a; on dw: -M_b
        _spin_into(F_sum, s_F)
        for i in range(3):
            for col in range(12):
                acc = P[i, 0] * G[0, col] + P[i, 1] * G[1, col] + P[i, 2] * G[2, col]
                for a in range(4):
                    acc -= dm[a, i, col]
                dQ_x[i, col] = acc
            for b in range(4):
                for j in range(3):
                    dQ_x[i, 3 * b + j] -= weights[e, b] * s_F[i, j]
        for b in range(4):
            _spin_into(F[b], s_f)
            for i in range(3):
                for j in range(3):
                    dQ_x[i, 3 * b + j] += s_f[i, j]
        _cross_columns(F_sum, G, -1.0, dF_sum)
        # the frame spin's derivative d(G^T Q)/dx at fixed Q (_frame_spin_derivative)
        for k in range(3):
            for i in range(3):
                e_i[i] = R[i, k]
            _cross_columns(e_i, G, -1.0, dE[k])
            eQ[0] = e_i[1] * Q[2] - e_i[2] * Q[1]
            eQ[1] = e_i[2] * Q[0] - e_i[0] * Q[2]
            eQ[2] = e_i[0] * Q[1] - e_i[1] * Q[0]
            for col in range(12):
                dq[k, col] = eQ[0] * G[0, col] + eQ[1] * G[1, col] + eQ[2] * G[2, col]
                eDn[k, col] = e_i[0] * Dn[0, col] + e_i[1] * Dn[1, col] + e_i[2] * Dn[2, col]
        for b in range(4):
            for j in range(3):
                col = 3 * b + j
                eDg_0 = sign_g[b] * R[j, 0]
                eDg_2 = sign_g[b] * R[j, 2]
                d_nn[col] = eDn[2, col]
                d_pgn[col] = eDg_0 - (e3g / nn) * eDn[0, col]
                d_e3g = (pgn / nn) * eDn[0, col] + eDg_2
                d_gamma[col] = d_e3g / (nn * pgn) - gamma * (d_nn[col] / nn + d_pgn[col] / pgn)
        for i in range(3):
            t[i] = R[i, 0] * q[1] - R[i, 1] * q[0]
            alpha[i] = t[i] / nn - gamma * q[2] * R[i, 1]
        for i in range(3):
            for col in range(12):
                d_alpha[i, col] = ((dE[0, i, col] * q[1] + R[i, 0] * dq[1, col]
                                    - dE[1, i, col] * q[0] - R[i, 1] * dq[0, col]) / nn
                                   - t[i] * d_nn[col] / (nn * nn)
                                   - R[i, 1] * (d_gamma[col] * q[2] + gamma * dq[2, col])
                                   - gamma * q[2] * dE[1, i, col])
                d_b[i, col] = ((R[i, 1] * dq[2, col] + q[2] * dE[1, i, col]) / pgn
                               - R[i, 1] * q[2] * d_pgn[col] / (pgn * pgn))
        _spin_into(alpha, s_alpha)
        # Kxx = dF_a - w_a dF_sum + G^T dQ_x + Dn^T d_alpha + Dg^T d_b + hess spin(alpha)
        for a in range(4):
            for i in range(3):
                row = 3 * a + i
                for col in range(12):
                    Kxx[row, col] = (dF[a, i, col] - weights[e, a] * dF_sum[i, col]
                                     + G[0, row] * dQ_x[0, col] + G[1, row] * dQ_x[1, col]
                                     + G[2, row] * dQ_x[2, col]
                                     + Dn[0, row] * d_alpha[0, col] + Dn[1, row] * d_alpha[1, col]
                                     + Dn[2, row] * d_alpha[2, col]
                                     + sign_g[a] * d_b[i, col])
            for b in range(4):
                h = hess[a, b]
                if h != 0.0:
                    for i in range(3):
                        for j in range(3):
                            Kxx[3 * a + i, 3 * b + j] += h * s_alpha[i, j]
        for a in range(4):
            for i in range(3):
                row = 3 * a + i
                for b in range(4):
                    for j in range(3):
                        K[6 * a + i, 6 * b + j] = Kxx[row, 3 * b + j]
                        # G^T dQ_w with dQ_w[:, 3b + j] = -M_b[:, j]
                        K[6 * a + i, 6 * b + 3 + j] = -(G[0, row] * M[b, 0, j]
                                                        + G[1, row] * M[b, 1, j]
                                                        + G[2, row] * M[b, 2, j])


if numba is None:                     # pragma: no cover - depends on the environment
    _compiled_loop = None
else:
    _cross_columns = compile_loop(_cross_columns)
    _spin_into = compile_loop(_spin_into)
    _compiled_loop = compile_loop(_tangent_loop)


def compiled_tangent_available() -> bool:
    """Whether :func:`linear_tangent` can run (numba is installed)."""
    return _compiled_loop is not None


def linear_tangent(x: np.ndarray, Rn: np.ndarray, X_loc: np.ndarray, R0: np.ndarray,
                   weights: np.ndarray, K_blocks: np.ndarray):
    """(J, f_loc, K_geo) of the linear local element: J = d d_loc / d q (n_el, 24, 24),
    f_loc = K_loc d_loc (n_el, 24) and the geometric stiffness (n_el, 24, 24) of
    :func:`corotational.geometric_stiffness`; arguments as :func:`corotational.kinematics`,
    K_blocks (n_el, 2, 12, 12) from :func:`corotational.local_stiffness_blocks`.
    Requires numba (:func:`compiled_tangent_available`)."""
    if _compiled_loop is None:
        raise ShellError("linear_tangent needs numba, which is not installed")
    n_el = x.shape[0]
    J = np.empty((n_el, 24, 24))
    f_loc = np.empty((n_el, 24))
    k_geo = np.empty((n_el, 24, 24))
    _compiled_loop(x, Rn, weights, X_loc, R0, K_blocks, DOF_GROUPS, _SIGN_G, _C13, _C24,
                   _HESS_AB, J, f_loc, k_geo)
    return J, f_loc, k_geo


def prepare_compiled_tangent() -> None:
    """Compile (or load from numba's cache) the loop of :func:`linear_tangent` now, with a
    one-element call, so that the first tangent does not pay for it (seconds)."""
    if _compiled_loop is None or _compiled_loop.signatures:
        return
    from .corotational import gather_rotations, rotation_gather_index
    X_loc = np.array([[[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]])
    Rn = gather_rotations(np.eye(3)[None], rotation_gather_index(np.zeros((1, 4), np.int64)))
    linear_tangent(X_loc.copy(), Rn, X_loc, np.eye(3)[None], np.full((1, 4), 0.25),
                   np.zeros((1, 2, 12, 12)))
