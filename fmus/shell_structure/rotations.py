"""Finite rotations, vectorised over a leading batch axis.

Rotation vectors ``theta`` (..., 3) are right-hand-rule axis * angle (rad); rotation
matrices (..., 3, 3) act on column vectors. Formulas: Rodrigues' formula and its inverse
(e.g. Argyris 1982, "An excursion into large rotations", CMAME 32).
"""

from __future__ import annotations

import math

import numpy as np

from .kernel_cache import compile_loop, numba


def spin(w: np.ndarray) -> np.ndarray:
    """Skew matrices (..., 3, 3) with spin(w) @ v == cross(w, v)."""
    w = np.asarray(w)
    s = np.zeros(w.shape[:-1] + (3, 3), dtype=w.dtype)
    s[..., 0, 1], s[..., 0, 2] = -w[..., 2], w[..., 1]
    s[..., 1, 0], s[..., 1, 2] = w[..., 2], -w[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -w[..., 1], w[..., 0]
    return s


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (of length 3), broadcasting; cheaper than np.cross."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a . b over the last axis."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def vee(a: np.ndarray) -> np.ndarray:
    """Axial vector (..., 3) of the skew part's layout: (a32, a13, a21)."""
    return np.stack([a[..., 2, 1], a[..., 0, 2], a[..., 1, 0]], axis=-1)


def rotation_matrix(theta: np.ndarray) -> np.ndarray:
    """Rodrigues: exp(spin(theta)) for rotation vectors (..., 3) -> (..., 3, 3)."""
    theta = np.asarray(theta, dtype=float)
    if _compiled_matrix is not None and theta.size:
        flat = np.ascontiguousarray(theta.reshape(-1, 3))
        rot = np.empty((len(flat), 3, 3))
        _compiled_matrix(flat, rot)
        return rot.reshape(theta.shape[:-1] + (3, 3))
    t0, t1, t2 = theta[..., 0], theta[..., 1], theta[..., 2]
    angle2 = t0 * t0 + t1 * t1 + t2 * t2
    small = angle2 < 1e-8
    # series below 1e-4 rad keep full precision where the closed forms cancel
    a = 1.0 - angle2 / 6.0 + angle2 * angle2 / 120.0
    b = 0.5 - angle2 / 24.0 + angle2 * angle2 / 720.0
    if not small.all():             # Newton corrections are all small: no trigonometry
        safe = np.sqrt(np.where(small, 1.0, angle2))
        a = np.where(small, a, np.sin(safe) / safe)
        b = np.where(small, b, (1.0 - np.cos(safe)) / safe**2)
    # I + a K + b K^2 with K^2 = theta theta^T - |theta|^2 I, written out entry by entry
    rot = np.empty(theta.shape[:-1] + (3, 3))
    diagonal = 1.0 - b * angle2
    b0, b1, b2 = b * t0, b * t1, b * t2
    a0, a1, a2 = a * t0, a * t1, a * t2
    rot[..., 0, 0] = b0 * t0 + diagonal
    rot[..., 1, 1] = b1 * t1 + diagonal
    rot[..., 2, 2] = b2 * t2 + diagonal
    b01, b02, b12 = b0 * t1, b0 * t2, b1 * t2
    rot[..., 0, 1] = b01 - a2
    rot[..., 1, 0] = b01 + a2
    rot[..., 0, 2] = b02 + a1
    rot[..., 2, 0] = b02 - a1
    rot[..., 1, 2] = b12 - a0
    rot[..., 2, 1] = b12 + a0
    return rot


def rotation_vector(rot: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rotation_matrix` for angles in [0, pi) -> (..., 3).

    Uses the quaternion route (Spurrier's choice of the largest component), which is
    accurate for every angle below pi, including near 0 and near pi.
    """
    rot = np.asarray(rot, dtype=float)
    if _compiled_vector is not None and rot.size:
        flat = np.ascontiguousarray(rot.reshape(-1, 3, 3))
        vec = np.empty((len(flat), 3))
        _compiled_vector(flat, vec)
        return vec.reshape(rot.shape[:-2] + (3,))
    r00, r11, r22 = rot[..., 0, 0], rot[..., 1, 1], rot[..., 2, 2]
    trace = r00 + r11 + r22
    if np.all((trace >= r00) & (trace >= r11) & (trace >= r22)):
        # every angle below 2 pi / 3 (Newton increments, moderate rotations): the scalar
        # component is the largest, and the branches for the others are not needed
        s = np.sqrt(1.0 + trace) * 2.0
        q_w = 0.25 * s
        inv_s = 1.0 / s
        q_v = np.empty(rot.shape[:-1])
        q0, q1, q2 = q_v[..., 0], q_v[..., 1], q_v[..., 2]
        np.subtract(rot[..., 2, 1], rot[..., 1, 2], out=q0)
        np.subtract(rot[..., 0, 2], rot[..., 2, 0], out=q1)
        np.subtract(rot[..., 1, 0], rot[..., 0, 1], out=q2)
        q0 *= inv_s
        q1 *= inv_s
        q2 *= inv_s
        vec_norm = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
        small = vec_norm < 1e-12
        scale = np.where(small, 2.0 / q_w,
                         2.0 * np.arctan2(vec_norm, q_w) / np.where(small, 1.0, vec_norm))
        q_v *= scale[..., None]
        return q_v
    diag = np.stack([r00, r11, r22], axis=-1)
    use_w = trace >= diag.max(axis=-1)
    q = np.zeros(rot.shape[:-2] + (4,))               # (w, x, y, z)
    s = np.sqrt(np.maximum(1.0 + trace, 1e-300)) * 2.0
    q_w = np.stack([0.25 * s, (rot[..., 2, 1] - rot[..., 1, 2]) / s,
                    (rot[..., 0, 2] - rot[..., 2, 0]) / s,
                    (rot[..., 1, 0] - rot[..., 0, 1]) / s], axis=-1)
    q = np.where(use_w[..., None], q_w, q)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        pick = (~use_w) & (diag.argmax(axis=-1) == i)
        if not pick.any():
            continue
        s_i = np.sqrt(np.maximum(1.0 + 2.0 * diag[..., i] - trace, 1e-300)) * 2.0
        comp = np.empty(rot.shape[:-2] + (4,))
        comp[..., 0] = (rot[..., k, j] - rot[..., j, k]) / s_i
        comp[..., 1 + i] = 0.25 * s_i
        comp[..., 1 + j] = (rot[..., j, i] + rot[..., i, j]) / s_i
        comp[..., 1 + k] = (rot[..., k, i] + rot[..., i, k]) / s_i
        q = np.where(pick[..., None], comp, q)
    q = np.where((q[..., :1] < 0), -q, q)
    vec_norm = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(vec_norm, q[..., 0])
    small = vec_norm < 1e-12
    scale = np.where(small, 2.0 / np.maximum(q[..., 0], 1e-300),
                     angle / np.where(small, 1.0, vec_norm))
    return q[..., 1:] * scale[..., None]


def rotate(theta: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """exp(spin(theta)) @ rot for rotation vectors theta (n, 3) and matrices rot (n, 3, 3):
    the multiplicative update of nodal rotations by an increment."""
    update = rotation_matrix(theta)
    if _compiled_product is None:
        return update @ rot
    out = np.empty_like(update)
    _compiled_product(update, np.ascontiguousarray(rot, dtype=float), out, False)
    return out


def relative_rotation_vector(rot: np.ndarray, rot_ref: np.ndarray) -> np.ndarray:
    """The rotation vectors (n, 3) of rot @ rot_ref^T, rot and rot_ref (n, 3, 3): the
    rotation from rot_ref to rot."""
    if _compiled_product is None:
        return rotation_vector(rot @ rot_ref.transpose(0, 2, 1))
    relative = np.empty(np.shape(rot))
    _compiled_product(np.ascontiguousarray(rot, dtype=float),
                      np.ascontiguousarray(rot_ref, dtype=float), relative, True)
    return rotation_vector(relative)


# -- the same two maps as loops over the batch (compiled with numba where installed) -------
# A Newton iteration of the corotational shell composes and measures the rotations of every
# node (n_nodes, 3): in numpy some 30 array operations each, about 70 us on the paper's
# wing, against a few microseconds as one loop. The loops follow the numpy formulas
# (same branches and series); the results agree to round-off (the trigonometric functions
# are libm's rather than numpy's).

def _rotation_matrix_loop(theta, rot):
    """rot[i] = exp(spin(theta[i])) for theta (n, 3) -> rot (n, 3, 3)."""
    for i in range(theta.shape[0]):
        t0, t1, t2 = theta[i, 0], theta[i, 1], theta[i, 2]
        angle2 = t0 * t0 + t1 * t1 + t2 * t2
        if angle2 < 1e-8:
            a = 1.0 - angle2 / 6.0 + angle2 * angle2 / 120.0
            b = 0.5 - angle2 / 24.0 + angle2 * angle2 / 720.0
        else:
            angle = math.sqrt(angle2)
            a = math.sin(angle) / angle
            b = (1.0 - math.cos(angle)) / angle ** 2
        diagonal = 1.0 - b * angle2
        b0, b1, b2 = b * t0, b * t1, b * t2
        a0, a1, a2 = a * t0, a * t1, a * t2
        rot[i, 0, 0] = b0 * t0 + diagonal
        rot[i, 1, 1] = b1 * t1 + diagonal
        rot[i, 2, 2] = b2 * t2 + diagonal
        b01, b02, b12 = b0 * t1, b0 * t2, b1 * t2
        rot[i, 0, 1] = b01 - a2
        rot[i, 1, 0] = b01 + a2
        rot[i, 0, 2] = b02 + a1
        rot[i, 2, 0] = b02 - a1
        rot[i, 1, 2] = b12 - a0
        rot[i, 2, 1] = b12 + a0


def _rotation_vector_loop(rot, vec):
    """vec[i] = the rotation vector of rot[i] (angles in [0, pi)), Spurrier's quaternion
    branch per matrix: rot (n, 3, 3) -> vec (n, 3)."""
    q = np.empty(4)
    for n in range(rot.shape[0]):
        r = rot[n]
        trace = r[0, 0] + r[1, 1] + r[2, 2]
        if trace >= r[0, 0] and trace >= r[1, 1] and trace >= r[2, 2]:
            s = math.sqrt(1.0 + trace) * 2.0
            inv_s = 1.0 / s
            q[0] = 0.25 * s
            q[1] = (r[2, 1] - r[1, 2]) * inv_s
            q[2] = (r[0, 2] - r[2, 0]) * inv_s
            q[3] = (r[1, 0] - r[0, 1]) * inv_s
        else:
            i = 0
            if r[1, 1] > r[i, i]:
                i = 1
            if r[2, 2] > r[i, i]:
                i = 2
            j, k = (i + 1) % 3, (i + 2) % 3
            s = math.sqrt(max(1.0 + 2.0 * r[i, i] - trace, 1e-300)) * 2.0
            q[0] = (r[k, j] - r[j, k]) / s
            q[1 + i] = 0.25 * s
            q[1 + j] = (r[j, i] + r[i, j]) / s
            q[1 + k] = (r[k, i] + r[i, k]) / s
            if q[0] < 0.0:
                for m in range(4):
                    q[m] = -q[m]
        vec_norm = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        if vec_norm < 1e-12:
            scale = 2.0 / max(q[0], 1e-300)
        else:
            scale = 2.0 * math.atan2(vec_norm, q[0]) / vec_norm
        for m in range(3):
            vec[n, m] = q[1 + m] * scale


def _product_loop(a, b, out, transpose_b):
    """out[i] = a[i] @ b[i] (or a[i] @ b[i]^T with ``transpose_b``) for (n, 3, 3) stacks:
    numpy's matmul calls BLAS once per 3 x 3 product (about 0.1 ms for the wing's nodes),
    this loop a few microseconds."""
    for i in range(a.shape[0]):
        for r in range(3):
            for c in range(3):
                if transpose_b:
                    out[i, r, c] = (a[i, r, 0] * b[i, c, 0] + a[i, r, 1] * b[i, c, 1]
                                    + a[i, r, 2] * b[i, c, 2])
                else:
                    out[i, r, c] = (a[i, r, 0] * b[i, 0, c] + a[i, r, 1] * b[i, 1, c]
                                    + a[i, r, 2] * b[i, 2, c])


_compiled_matrix = None if numba is None else compile_loop(_rotation_matrix_loop)
_compiled_vector = None if numba is None else compile_loop(_rotation_vector_loop)
_compiled_product = None if numba is None else compile_loop(_product_loop)
