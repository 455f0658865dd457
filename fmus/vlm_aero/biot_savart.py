"""Biot–Savart kernels of straight vortex segments, vectorised over points and segments.

Source: Katz & Plotkin, *Low-Speed Aerodynamics*, 2nd ed. (2001), eq. 10.115 / §10.4.5:
the velocity induced at P by a straight segment A→B of unit circulation is

    q = 1/(4π) · (r1 × r2) / |r1 × r2|² · r0 · (r1/|r1| − r2/|r2|),
    r0 = B − A,  r1 = P − A,  r2 = P − B.

Finite core: |r1 × r2|² = |r0|² d² (d = distance of P from the segment's line) is replaced
by |r0|² (d² + δ²), so the velocity is that of a vortex with an algebraic core of radius δ
(the Scully/Vatistas n = 1 profile, v ∝ d/(d² + δ²)). It is finite everywhere, zero on the
segment's own line, and differs from the singular formula by a relative O(δ²/d²).

Lengths in m, velocities in m/s per unit circulation (m²/s).

With numba installed (the ``fast`` extra) the planar kernels run as compiled loops that
repeat the numpy arithmetic operation for operation (the same bits, about a quarter of the
time: a wake influence matrix of the paper's lattice at the flutter speed takes 0.13 s
against 0.52 s); without it, the numpy blocks run.
"""

from __future__ import annotations

import math

import numpy as np

try:
    import numba
except ImportError:                    # pragma: no cover - depends on the environment
    numba = None

_FOUR_PI = 4.0 * np.pi
_TINY = 1e-300          # guards |r1| = 0 (point on an end point): the term r0·r1/|r1| is 0 there


def segment_velocity(points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray,
                     core_radius: float) -> np.ndarray:
    """Velocity at every point from every unit-circulation segment, all three components.

    points (n_pts, 3), seg_a / seg_b (n_seg, 3) start and end points (m); returns
    (n_pts, n_seg, 3) m/s per unit circulation. Segments of zero length give zero.
    """
    p = np.asarray(points, float)[:, None, :]
    a = np.asarray(seg_a, float)[None, :, :]
    b = np.asarray(seg_b, float)[None, :, :]
    r0 = b - a
    r1 = p - a
    r2 = p - b
    cross = np.cross(r1, r2)
    l1 = np.maximum(np.linalg.norm(r1, axis=-1), _TINY)
    l2 = np.maximum(np.linalg.norm(r2, axis=-1), _TINY)
    along = np.einsum("psk,psk->ps", r0, r1 / l1[..., None] - r2 / l2[..., None])
    den = np.einsum("psk,psk->ps", cross, cross) + core_radius ** 2 * np.einsum(
        "psk,psk->ps", r0, r0)
    scale = np.divide(along, _FOUR_PI * den, out=np.zeros_like(along), where=den > 0.0)
    return cross * scale[..., None]


def planar_upwash(points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray,
                  core_radius: float, mirror_y: bool = False, chunk: int = 32768) -> np.ndarray:
    """z-velocity at points in the plane z = 0 from unit-circulation segments in that plane.

    The special case of :func:`segment_velocity` used by the planar lattice and wake: with
    everything in one plane, r1 × r2 is along z and only w is induced. points (n_pts, 2),
    seg_a / seg_b (n_seg, 2) in m; returns (n_pts, n_seg) m/s per unit circulation.
    ``mirror_y`` adds each segment's image in y = 0 traversed in the mirrored sense: by
    reflection symmetry it induces at P what the segment induces at P's mirror point.
    Zero-length segments give zero. ``chunk`` bounds the point-segment pairs held in
    temporaries at once (about 4 points per chunk keeps them in cache).
    """
    p = np.asarray(points, float)
    a = np.asarray(seg_a, float)
    b = np.asarray(seg_b, float)
    if _compiled_planar is not None:
        out = np.empty((len(p), len(a)))
        _compiled_planar(*(np.ascontiguousarray(c) for c in (p[:, 0], p[:, 1], a[:, 0],
                                                              a[:, 1], b[:, 0], b[:, 1])),
                         float(core_radius), bool(mirror_y), out)
        return out
    return _numpy_planar_upwash(p, a, b, core_radius, mirror_y, chunk)


def _numpy_planar_upwash(p, a, b, core_radius, mirror_y, chunk):
    """:func:`planar_upwash` in numpy, a block of points at a time."""
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    r0x, r0y = bx - ax, by - ay
    core_term = core_radius ** 2 * (r0x * r0x + r0y * r0y)
    core_term = np.where(core_term > 0.0, core_term, 1.0)   # zero-length: numerator is 0
    out = np.empty((len(p), len(a)))
    rows = max(1, chunk // max(1, len(a)))
    signs = (1.0, -1.0) if mirror_y else (1.0,)
    for start in range(0, len(p), rows):
        block = out[start:start + rows]
        for k, sign in enumerate(signs):
            px = p[start:start + rows, 0:1]
            py = sign * p[start:start + rows, 1:2]
            r1x, r1y = px - ax, py - ay
            r2x, r2y = px - bx, py - by
            cross = r1x * r2y - r1y * r2x
            l1 = np.maximum(np.sqrt(r1x * r1x + r1y * r1y), _TINY)
            l2 = np.maximum(np.sqrt(r2x * r2x + r2y * r2y), _TINY)
            along = (r0x * r1x + r0y * r1y) / l1 - (r0x * r2x + r0y * r2y) / l2
            w = cross * along / (_FOUR_PI * (cross * cross + core_term))
            if k == 0:
                block[...] = w
            else:
                block += w
    return out


def _planar_loop(px, py, ax, ay, bx, by, core_radius, mirror_y, out):
    """:func:`planar_upwash` as one loop over point-segment pairs (compiled with numba):
    the numpy block's arithmetic, operation for operation, so the results are the same
    bits, at a third of the time (no temporaries)."""
    n_seg = ax.shape[0]
    for j in range(n_seg):
        r0x = bx[j] - ax[j]
        r0y = by[j] - ay[j]
        core_term = core_radius ** 2 * (r0x * r0x + r0y * r0y)
        if not core_term > 0.0:
            core_term = 1.0                  # zero-length: the numerator is 0
        for i in range(px.shape[0]):
            total = 0.0
            for k in range(2 if mirror_y else 1):
                qx = px[i]
                qy = py[i] if k == 0 else -py[i]
                r1x, r1y = qx - ax[j], qy - ay[j]
                r2x, r2y = qx - bx[j], qy - by[j]
                cross = r1x * r2y - r1y * r2x
                l1 = max(math.sqrt(r1x * r1x + r1y * r1y), _TINY)
                l2 = max(math.sqrt(r2x * r2x + r2y * r2y), _TINY)
                along = (r0x * r1x + r0y * r1y) / l1 - (r0x * r2x + r0y * r2y) / l2
                w = cross * along / (_FOUR_PI * (cross * cross + core_term))
                total = w if k == 0 else total + w
            out[i, j] = total


def _ring_grid_loop(px, py, ax, ay, bx, by, core_radius, mirror_y, n_i, n_j, out):
    """:func:`ring_grid_upwash` as one loop (compiled with numba): the sides' upwash at
    one point at a time (the compiled :func:`_planar_loop` on a row), added into the rings
    as the numpy expression adds them; the (points, sides) array is never formed."""
    n_seg = ax.shape[0]
    chord = (n_i + 1) * n_j
    row = np.empty((1, n_seg))
    for p in range(px.shape[0]):
        _compiled_planar(px[p:p + 1], py[p:p + 1], ax, ay, bx, by, core_radius, mirror_y,
                         row)
        w = row[0]
        for i in range(n_i):
            for j in range(n_j):
                span = w[i * n_j + j] - w[(i + 1) * n_j + j]
                side = w[chord + i * (n_j + 1) + j + 1] - w[chord + i * (n_j + 1) + j]
                out[p, i, j] = span + side


def _compile(function):
    """numba's njit of ``function``, cached beside this file where it can be written."""
    try:
        return numba.njit(cache=True)(function)
    except RuntimeError:             # no cache location (e.g. a read-only install)
        return numba.njit(function)


#: the compiled :func:`_planar_loop`, or None without numba (the numpy blocks are used)
_compiled_planar = None if numba is None else _compile(_planar_loop)
_compiled_rings = None if numba is None else _compile(_ring_grid_loop)


def ring_grid_upwash(points: np.ndarray, corners: np.ndarray, core_radius: float,
                     mirror_y: bool = False) -> np.ndarray:
    """Upwash at in-plane points from every vortex ring of a structured grid of rings.

    corners (n_i+1, n_j+1, 2): ring (i, j) has corners c[i,j], c[i,j+1], c[i+1,j+1],
    c[i+1,j] and is traversed in that order, so a positive circulation puts a +y vortex on
    its leading (i) side — the lifting sense for a flow along +x. Shared sides are evaluated
    once. ``mirror_y`` adds the image of every ring in the plane y = 0 (a wall or symmetry
    plane): by reflection symmetry the image of a ring, traversed in the mirrored sense,
    induces at P what the ring itself induces at P's mirror point.

    points (n_pts, 2); returns (n_pts, n_i, n_j) m/s per unit ring circulation.
    """
    c = np.asarray(corners, float)
    n_i, n_j = c.shape[0] - 1, c.shape[1] - 1
    span_a, span_b = c[:, :-1].reshape(-1, 2), c[:, 1:].reshape(-1, 2)     # (n_i+1)*n_j
    chord_a, chord_b = c[:-1, :].reshape(-1, 2), c[1:, :].reshape(-1, 2)   # n_i*(n_j+1)
    seg_a = np.concatenate([span_a, chord_a])
    seg_b = np.concatenate([span_b, chord_b])
    if _compiled_rings is not None:
        p = np.asarray(points, float)
        out = np.empty((len(p), n_i, n_j))
        _compiled_rings(*(np.ascontiguousarray(c) for c in (p[:, 0], p[:, 1], seg_a[:, 0],
                                                              seg_a[:, 1], seg_b[:, 0],
                                                              seg_b[:, 1])),
                        float(core_radius), bool(mirror_y), n_i, n_j, out)
        return out
    w = planar_upwash(points, seg_a, seg_b, core_radius, mirror_y=mirror_y)
    n_span_seg = (n_i + 1) * n_j
    w_span = w[:, :n_span_seg].reshape(-1, n_i + 1, n_j)
    w_chord = w[:, n_span_seg:].reshape(-1, n_i, n_j + 1)
    # ring (i,j) = +span[i,j] - span[i+1,j] + chord[i,j+1] - chord[i,j]
    return (w_span[:, :-1, :] - w_span[:, 1:, :]) + (w_chord[:, :, 1:] - w_chord[:, :, :-1])
