"""The planar wake's upwash at the collocation points, cheap for any history of row lengths.

A planar wake of rings whose spanwise edges lie at streamwise offsets s_0 = 0 < s_1 < … < s_N
behind the shedding line is, exactly, a sum of semi-infinite horseshoes, one per edge:
with the algebraic core of :mod:`biot_savart` a finite chordwise segment A→B of a ring
induces d·(cos θ_A − cos θ_B)/(4π(d² + δ²)), the difference of the semi-infinite lines
starting at A and at B (d the point's distance from the segment's line). Collecting the
spanwise segments and the semi-infinite lines that start on edge i gives

    w = Σ_i R(s_i) g_i,      g_i = Γ_i − Γ_(i−1)   (Γ_(−1) = Γ_N = 0, per strip),

where R(s) (n_panels, n_span) is the upwash of unit horseshoes whose bound segment is the
shedding line moved s downstream and whose legs trail from its ends to +∞ (the chordwise
coefficients h_i = D g_i follow from g_i by the spanwise difference D, so the legs fold
into the horseshoe). The wake's influence is thus one matrix function R(s) of one scalar.

:class:`WakeTable` tabulates R at nodes uniform in u = ln(1 + s/s_ref), fine near s = 0
where collocation points close to the shedding line (a delta wing's tip) see R vary on the
scale of their distance from it, coarse far downstream; R between nodes is the local
Lagrange interpolant of degree ``order`` in u. The interpolation weights are linear in the
edge strengths, so they are projected onto the nodes first (y_m = Σ_i φ_m(s_i) g_i) and a
step costs one product with the table, whatever the offsets.

Shapes: n_p collocation points, n_s strips, n_e = n_rows + 1 edges. Lengths in m,
circulation in m²/s, upwash in m/s.
"""

from __future__ import annotations

import functools
import logging
import math
import time as _time

import numpy as np

from .biot_savart import planar_upwash
from .lattice import Lattice

logger = logging.getLogger(__name__)

_FOUR_PI = 4.0 * np.pi


def edge_strengths(wake_gamma: np.ndarray) -> np.ndarray:
    """(n_rows+1, n_s) horseshoe strengths g_i = Γ_i − Γ_(i−1) of the wake's edges, from
    ring circulations ``wake_gamma`` (n_rows, n_s), row 0 at the shedding line."""
    n_rows, n_s = wake_gamma.shape
    g = np.zeros((n_rows + 1, n_s))
    g[:-1] = wake_gamma
    g[1:] -= wake_gamma
    return g


def semi_infinite_upwash(points: np.ndarray, starts: np.ndarray, core_radius: float,
                         mirror_y: bool = False) -> np.ndarray:
    """Upwash (n_pts, n_lines) of unit vortex lines in z = 0 from ``starts`` (n_lines, 2) to
    x = +∞, at ``points`` (n_pts, 2); with ``mirror_y`` plus their images in y = 0.

    The limit B → +∞ of :func:`biot_savart.planar_upwash` for the segment A→B along +x:
    w = d (1 + cos θ) / (4π (d² + δ²)), d = y_P − y_A, cos θ = (x_P − x_A)/|P − A|, with
    1 + cos θ written as d²/(|r|(|r| − r_x)) upstream of A to avoid cancellation.
    """
    p = np.asarray(points, float)
    a = np.asarray(starts, float)
    out = np.zeros((len(p), len(a)))
    for sign in ((1.0, -1.0) if mirror_y else (1.0,)):
        rx = p[:, 0:1] - a[None, :, 0]
        ry = sign * p[:, 1:2] - a[None, :, 1]
        r = np.sqrt(rx * rx + ry * ry)
        upstream = rx < 0.0                              # there r − r_x >= |r_x| > 0
        one_plus_cos = np.where(upstream, ry * ry / np.where(upstream, r * (r - rx), 1.0),
                                1.0 + rx / np.maximum(r, 1e-300))
        out += ry * one_plus_cos / (_FOUR_PI * (ry * ry + core_radius ** 2))
    return out


def horseshoe_upwash(lattice: Lattice, offsets: np.ndarray, core_radius: float,
                     block: int = 4) -> np.ndarray:
    """R(s) for each offset: (n_offsets, n_s, n_p) upwash at the collocation points of unit
    horseshoes on the shedding line moved ``offsets`` (n_offsets,) m downstream.

    Horseshoe j: bound segment from line point j to j+1 (the +y sense of a ring's leading
    side) and legs from both ends to x = +∞, + at j+1 and − at j, images included when the
    lattice is symmetric. ``block`` offsets are evaluated per vectorised pass.
    """
    line = lattice.shedding_line                                  # (n_s+1, 2)
    pts = lattice.collocation
    n_s = lattice.n_span
    offsets = np.asarray(offsets, float).reshape(-1)
    out = np.empty((len(offsets), n_s, lattice.n_panels))
    for start in range(0, len(offsets), block):
        s = offsets[start:start + block]
        moved = np.repeat(line[None], len(s), axis=0)             # (b, n_s+1, 2)
        moved[..., 0] += s[:, None]
        bound = planar_upwash(pts, moved[:, :-1].reshape(-1, 2), moved[:, 1:].reshape(-1, 2),
                              core_radius, mirror_y=lattice.symmetric)
        legs = semi_infinite_upwash(pts, moved.reshape(-1, 2), core_radius,
                                    mirror_y=lattice.symmetric)
        bound = bound.reshape(-1, len(s), n_s)
        legs = legs.reshape(-1, len(s), n_s + 1)
        out[start:start + len(s)] = (bound + legs[..., 1:] - legs[..., :-1]).transpose(1, 2, 0)
    return out


def shedding_distance(lattice: Lattice) -> float:
    """Smallest distance (m) from a collocation point to the shedding line (polyline): the
    length on which R(s) varies near s = 0, and so the table's ``s_ref``."""
    a, b = lattice.shedding_line[:-1], lattice.shedding_line[1:]          # (n_s, 2)
    p = lattice.collocation[:, None, :]                                   # (n_p, 1, 2)
    ab = b - a
    t = np.clip(np.einsum("psk,sk->ps", p - a, ab)
                / np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-300), 0.0, 1.0)
    d = np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)
    return float(d.min())


@functools.lru_cache(maxsize=None)
def _lagrange_denominators(order: int) -> np.ndarray:
    """c_k = 1/Π_(m≠k)(k − m), k = 0 … order (the integer nodes' barycentric weights)."""
    k = np.arange(order + 1)
    diff = (k[:, None] - k[None, :]).astype(float)
    np.fill_diagonal(diff, 1.0)
    return 1.0 / diff.prod(axis=1)


def lagrange_weights(u: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Local Lagrange interpolation on the integer grid: for each u (n,) >= 0 the first node
    index m0 (n,) and the weights (n, order+1) of nodes m0 … m0+order, the stencil centred
    on u's interval (one-sided near 0). A u on a node gets weight 1 there, 0 elsewhere.

    w_k = c_k · Π_(m<k)(t − m) · Π_(m>k)(t − m), t = u − m0, c_k = 1/Π_(m≠k)(k − m).
    """
    u = np.asarray(u, float)
    m0 = np.maximum(np.floor(u).astype(np.int64) - (order - 1) // 2, 0)
    nodes = np.arange(order + 1)
    c = _lagrange_denominators(order)
    diff = (u - m0)[:, None] - nodes[None, :]                         # (n, p+1)
    left = np.ones_like(diff)
    right = np.ones_like(diff)
    left[:, 1:] = np.cumprod(diff[:, :-1], axis=1)
    right[:, :-1] = np.cumprod(diff[:, :0:-1], axis=1)[:, ::-1]
    return m0, c[None, :] * left * right


class WakeTable:
    """R(s) tabulated at s_m = s_ref·(e^(m·du) − 1), extended on demand; see the module.

    ``s_ref`` (m) sets where the grid turns from uniform (s ≪ s_ref, spacing s_ref·du) to
    geometric (ratio e^du); ``du`` and ``order`` set the accuracy. Node values depend only
    on their index, and every product uses the leading block of the table, so a table
    extended later gives bitwise the same results. Edges beyond ``s_limit`` (m; rows far
    longer than any wake) are evaluated directly instead, which bounds the table's size.
    """

    def __init__(self, lattice: Lattice, core_radius: float, s_ref: float, du: float,
                 order: int, s_limit: float = math.inf) -> None:
        self.lattice = lattice
        self.core_radius = float(core_radius)
        self.s_ref = float(s_ref)
        self.du = float(du)
        self.order = int(order)
        self.s_limit = float(s_limit)
        self._n_s, self._n_p = lattice.n_span, lattice.n_panels
        self._values = np.empty((0, self._n_p))   # (n_nodes·n_s, n_p), node-major, C order
        self.n_nodes = 0
        self.build_s = 0.0                        # total wall time spent tabulating, s

    @property
    def nbytes(self) -> int:
        return self._values.nbytes

    def node_offsets(self, m) -> np.ndarray:
        """s_m (m) at (possibly fractional) node indices m."""
        return self.s_ref * np.expm1(self.du * np.asarray(m, float))

    def node_index(self, s) -> np.ndarray:
        """Fractional node index u(s) = ln(1 + s/s_ref)/du of offsets s (m)."""
        return np.log1p(np.asarray(s, float) / self.s_ref) / self.du

    def reserve(self, s_max: float) -> None:
        """Tabulate every node that an offset up to ``s_max`` (m, at most s_limit) needs."""
        s_max = min(s_max, self.s_limit)
        self._ensure(int(math.floor(float(self.node_index(s_max)))) + self.order + 1)

    def _ensure(self, n_nodes: int) -> None:
        """Tabulate nodes up to index n_nodes − 1 (growing by a quarter at least)."""
        if n_nodes <= self.n_nodes:
            return
        n_new = max(n_nodes, self.n_nodes + max(8, self.n_nodes // 4))
        t0 = _time.perf_counter()
        fresh = horseshoe_upwash(self.lattice, self.node_offsets(np.arange(self.n_nodes, n_new)),
                                 self.core_radius).reshape(-1, self._n_p)
        values = np.empty((n_new * self._n_s, self._n_p))
        values[:len(self._values)] = self._values
        values[len(self._values):] = fresh
        self._values, self.n_nodes = values, n_new
        elapsed = _time.perf_counter() - t0
        self.build_s += elapsed
        logger.debug("wake table: %d nodes (s up to %.4g m, %.1f MB) in %.3f s", n_new,
                     float(self.node_offsets(n_new - 1)), values.nbytes / 1e6, elapsed)

    def projection(self, edges: np.ndarray) -> np.ndarray:
        """P (n_used, n_e): node m's weight φ_m(s_i) for edges at increasing offsets
        ``edges`` (n_e,) m; n_used follows from the largest offset."""
        m0, w = lagrange_weights(self.node_index(edges), self.order)
        n_used = int(m0[-1]) + self.order + 1               # edges increase, so m0 does
        p = np.zeros((n_used, len(m0)))
        p[m0[:, None] + np.arange(self.order + 1), np.arange(len(m0))[:, None]] = w
        return p

    def project(self, edges: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Node strengths y = P g (n_used, n_s, …) of strengths ``g`` (n_e, n_s, …) on
        edges at increasing offsets ``edges`` (n_e,) m."""
        g = np.asarray(g, float)
        y = self.projection(edges) @ g.reshape(len(g), -1)
        return y.reshape((len(y),) + g.shape[1:])

    def upwash(self, edges: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Σ_i R(s_i) g_i with R interpolated from the table: (n_p,) for ``g`` (n_e, n_s),
        (n_p, k) for ``g`` (n_e, n_s, k)."""
        edges = np.asarray(edges, float)
        g = np.asarray(g, float)
        n_in = int(np.searchsorted(edges, self.s_limit, side="right"))
        y = self.project(edges[:n_in], g[:n_in])
        self._ensure(len(y))
        flat = y.reshape(len(y) * self._n_s, -1)
        w = np.zeros((self._n_p, flat.shape[1]))
        # only nodes some edge touches: with no row shorter than the fine grid near s = 0
        # (any U·dt well above s_ref) most of it stays untouched — edge 0 sits on node 0
        used = np.any(y.reshape(len(y), -1) != 0.0, axis=1)
        bounds = np.flatnonzero(np.diff(np.r_[False, used, False]))
        for start, stop in zip(bounds[::2] * self._n_s, bounds[1::2] * self._n_s):
            w += self._values[start:stop].T @ flat[start:stop]
        w = w[:, 0] if y.ndim == 2 else w
        if n_in < len(edges):                                # beyond the table: direct
            far = horseshoe_upwash(self.lattice, edges[n_in:], self.core_radius)
            w = w + np.einsum("esp,es...->p...", far, g[n_in:])
        return w

    def interpolation_error(self, u: np.ndarray) -> float:
        """Largest relative error max|R_table − R|/max|R| over the fractional node indices
        ``u`` (checked against direct evaluation)."""
        u = np.asarray(u, float)
        exact = horseshoe_upwash(self.lattice, self.node_offsets(u), self.core_radius)
        m0, w = lagrange_weights(u, self.order)
        self._ensure(int(m0.max()) + self.order + 1)
        nodes = self._values.reshape(self.n_nodes, self._n_s, self._n_p)
        worst = 0.0
        for k in range(len(u)):
            approx = np.tensordot(w[k], nodes[m0[k]:m0[k] + self.order + 1], axes=1)
            scale = np.abs(exact[k]).max()
            if scale > 0.0:
                worst = max(worst, float(np.abs(approx - exact[k]).max() / scale))
        return worst
