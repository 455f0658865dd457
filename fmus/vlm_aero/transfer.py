"""Transfer between a structural node cloud and the lattice (paper §II.D).

Motion, structure → aero: a thin-plate spline through the nodal values (kernel r² log r
plus a linear polynomial; Duchon 1977, the kernel of ``scipy.interpolate.RBFInterpolator``
with ``kernel="thin_plate_spline", degree=1``) evaluated at the collocation points. The
spline is linear in the nodal data, so it is built once as matrices — the paper's ET —
for the value and, differentiating the kernel analytically, for ∂/∂x:

    f(x) = Σ_i w_i φ(|x − x_i|) + a0 + a1 x + a2 y,   φ(r) = r² log r,
    ∂φ/∂x = (x − x_i)(2 log r + 1),

with [K P; Pᵀ 0][w; a] = [f; 0]. It reproduces linear fields exactly.

Pressure, aero → structure, two schemes (``pressure_transfer``):

* ``"conservative"`` (default): each panel's force Δp·A, spread uniformly over the panel
  moved a quarter panel chord upstream (a cell centred on its bound vortex, where the
  1/4–3/4 rule puts the force; the leading-edge row's cell is cut at the leading edge —
  in 2-D the ring circulations match the exact vortex-sheet strength integrated over
  these cells to ~2 %, against ~13 % over the panels themselves) and sampled by
  n_sub × n_sub points, is shared among the structural nodes by the linear shape
  functions of a triangulation of the nodes (virtual work, the transpose of linear
  interpolation); nodal pressure = nodal force / ∫N_k. Lift is preserved to round-off;
  moments move by the cut leading-edge cells (centroid 3/8 instead of 1/4 of the panel
  chord) and by samples outside the triangulation (moved onto it). A uniform Δp is
  therefore not returned uniform: the leading-edge nodes get 4/3 of it, the trailing-edge
  strip less — the scheme transfers vortex-lattice forces, not arbitrary fields. Triangulation: the
  given elements (quads split into four triangles about their vertex centroid, whose value
  is the mean of the corners, so ∫N_k is exactly a quarter of each quad and a third of
  each triangle), or the Delaunay triangles of the cloud that lie on the wing.
* ``"interpolate"`` (the paper's): linear interpolation in the Delaunay triangle of the
  lattice's pressure points (ring leading-side midpoints) that contains the node; a node
  outside their hull takes the value at the nearest point of the hull, interpolated along
  that hull edge (constant extension along the outward normal). It reproduces linear
  fields but, sampling the leading-edge singularity pointwise, over-loads the leading edge
  and the tip of the delta wing: +5.5 % lift, +9.8 % pitching and +14 % rolling moment on
  the default meshes (see tests/test_vlm_transfer.py).

Nodes outside the wing planform are reported (warning), far outside rejected (error): the
extrapolations above are documented rules, not a clamp of bad data.

Forces: :meth:`Interface.load_balance` compares lift and both moments of a Δp field on the
lattice (forces at the bound vortices) and on the structure (Σ p_k a_k with the nodal
areas a_k: ``node_area`` if given, else ∫N_k of the triangulation above).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse
from scipy.spatial import ConvexHull, Delaunay, cKDTree

from .errors import VlmInputError
from .state import StepInputs, finite_array

logger = logging.getLogger(__name__)


# -- geometry helpers -------------------------------------------------------------------
def _xy(name: str, points) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise VlmInputError(f"{name} has shape {arr.shape}: expected (n, 2) or (n, 3)")
    if not np.all(np.isfinite(arr)):
        raise VlmInputError(f"{name} contains NaN or infinite coordinates")
    return np.ascontiguousarray(arr[:, :2])


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Distance (n, m) from points (n, 2) to segments a→b (m, 2), and the parameter t."""
    d = b - a
    dd = np.maximum(np.einsum("mk,mk->m", d, d), 1e-300)
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("nmk,mk->nm", rel, d) / dd, 0.0, 1.0)
    gap = rel - t[..., None] * d[None, :, :]
    return np.sqrt(np.einsum("nmk,nmk->nm", gap, gap)), t


def distance_outside_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(n,) distance of each point outside a simple polygon (m, 2); 0 inside or on it."""
    p = np.asarray(points, float)
    a = np.asarray(polygon, float)
    b = np.roll(a, -1, axis=0)
    x, y = p[:, 0:1], p[:, 1:2]
    straddle = (a[:, 1] > y) != (b[:, 1] > y)
    dy = np.where(b[:, 1] != a[:, 1], b[:, 1] - a[:, 1], 1.0)
    x_cross = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / dy
    inside = (np.count_nonzero(straddle & (x < x_cross), axis=1) % 2) == 1
    dist, _ = _segment_distance(p, a, b)
    return np.where(inside, 0.0, dist.min(axis=1))


def _triangle_areas(xy: np.ndarray, tri: np.ndarray) -> np.ndarray:
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    return 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                        - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def node_areas_from_elements(nodes, elements) -> np.ndarray:
    """(n_nodes,) tributary areas, m²: a quarter of each quad's area to each of its corners,
    a third of each triangle's. elements (m, 3) or (m, 4); in (m, 4) a triangle repeats its
    third node in column 4 (the shell mesh convention)."""
    xy = _xy("nodes", nodes)
    el = np.asarray(elements)
    if el.ndim != 2 or el.shape[1] not in (3, 4) or el.dtype.kind not in "iu":
        raise VlmInputError(f"elements has shape {el.shape}, dtype {el.dtype}: expected "
                            f"integer (m, 3) or (m, 4)")
    if el.size and (el.min() < 0 or el.max() >= len(xy)):
        raise VlmInputError("elements refer to nodes that do not exist")
    if el.shape[1] == 3:
        el = np.concatenate([el, el[:, 2:3]], axis=1)
    is_tri = el[:, 3] == el[:, 2]
    x, y = xy[el, 0], xy[el, 1]
    area = 0.5 * np.abs(((x * np.roll(y, -1, axis=1)) - (np.roll(x, -1, axis=1) * y)).sum(1))
    areas = np.zeros(len(xy))
    np.add.at(areas, el[~is_tri].reshape(-1), np.repeat(area[~is_tri] / 4.0, 4))
    np.add.at(areas, el[is_tri, :3].reshape(-1), np.repeat(area[is_tri] / 3.0, 3))
    return areas


def delaunay_node_areas(struct_xy, outline: np.ndarray | None = None) -> np.ndarray:
    """(n_nodes,) a third of every Delaunay triangle of the cloud to each corner, m².
    With an ``outline`` polygon, triangles whose centroid lies outside it (spanning a
    notch of a non-convex wing) are left out."""
    xy = _xy("struct_xy", struct_xy)
    tri = Delaunay(xy).simplices
    if outline is not None:
        centroid = xy[tri].mean(axis=1)
        size = float(np.ptp(outline, axis=0).max())
        tri = tri[distance_outside_polygon(centroid, outline) <= 1e-9 * size]
    areas = np.zeros(len(xy))
    np.add.at(areas, tri.reshape(-1), np.repeat(_triangle_areas(xy, tri) / 3.0, 3))
    return areas


# -- the two interpolations -------------------------------------------------------------
def check_spline_cloud(struct_xy: np.ndarray) -> float:
    """Reject clouds the thin-plate spline cannot use; returns the cloud's size, m."""
    n = len(struct_xy)
    if n < 3:
        raise VlmInputError(f"the structural cloud has {n} node(s): the thin-plate spline "
                            f"needs at least 3 that are not collinear")
    size = float(np.ptp(struct_xy, axis=0).max())
    if size <= 0.0:
        raise VlmInputError("the structural nodes are all at one point")
    sv = np.linalg.svd(struct_xy - struct_xy.mean(axis=0), compute_uv=False)
    if sv[1] <= 1e-6 * sv[0]:
        raise VlmInputError(f"the structural nodes are (nearly) collinear (singular values "
                            f"{sv[0]:.3g}, {sv[1]:.3g}): a surface spline cannot be fitted")
    pairs = cKDTree(struct_xy).query_pairs(1e-9 * size, output_type="ndarray")
    if len(pairs):
        raise VlmInputError(f"{len(pairs)} pair(s) of structural nodes coincide (first: "
                            f"nodes {pairs[0, 0]} and {pairs[0, 1]}): the spline would be "
                            f"singular")
    return size


def _tps_kernel(r: np.ndarray) -> np.ndarray:
    safe = np.where(r > 0.0, r, 1.0)
    return r * r * np.log(safe)


def thin_plate_spline_matrices(struct_xy: np.ndarray, target_xy: np.ndarray
                               ) -> tuple[np.ndarray, np.ndarray]:
    """Interpolation matrices (n_targets, n_nodes) of the value and of ∂/∂x (1/m).

    Coordinates are centred and scaled by the cloud size first; the thin-plate spline is
    invariant to that (the r² log s term is absorbed by the linear part).
    """
    size = check_spline_cloud(struct_xy)
    centre = struct_xy.mean(axis=0)
    xs = (struct_xy - centre) / size
    xt = (np.asarray(target_xy, float) - centre) / size
    n = len(xs)
    system = np.zeros((n + 3, n + 3))
    system[:n, :n] = _tps_kernel(np.linalg.norm(xs[:, None] - xs[None], axis=-1))
    poly = np.column_stack([np.ones(n), xs])
    system[:n, n:] = poly
    system[n:, :n] = poly.T
    rhs = np.zeros((n + 3, n))
    rhs[:n] = np.eye(n)
    try:
        coeff = scipy.linalg.solve(system, rhs, assume_a="sym")
    except scipy.linalg.LinAlgError as err:
        raise VlmInputError(f"thin-plate spline system is singular: {err}") from None
    residual = np.abs(system @ coeff - rhs).max()
    if not residual < 1e-6:
        raise VlmInputError(f"thin-plate spline system is ill-conditioned (residual "
                            f"{residual:.2g}): the node cloud is nearly degenerate")
    diff = xt[:, None, :] - xs[None, :, :]
    r = np.linalg.norm(diff, axis=-1)
    basis = np.concatenate([_tps_kernel(r), np.ones((len(xt), 1)), xt], axis=1)
    safe = np.where(r > 0.0, r, 1.0)
    dbasis_dx = np.concatenate([diff[..., 0] * (2.0 * np.log(safe) + 1.0),
                                np.zeros((len(xt), 1)), np.ones((len(xt), 1)),
                                np.zeros((len(xt), 1))], axis=1) / size
    return basis @ coeff, dbasis_dx @ coeff


def triangle_interpolation_matrix(aero_xy: np.ndarray, struct_xy: np.ndarray
                                  ) -> tuple[scipy.sparse.csr_matrix, np.ndarray]:
    """Sparse (n_nodes, n_aero) linear interpolation in Delaunay triangles of ``aero_xy``,
    with constant extension along the hull normal outside (see module docstring).
    Also returns (n_nodes,) bool, True where a node was outside the hull."""
    tri = Delaunay(aero_xy)
    simplex = tri.find_simplex(struct_xy)
    outside = simplex < 0
    rows, cols, vals = [], [], []
    inner = np.flatnonzero(~outside)
    if len(inner):
        t = tri.transform[simplex[inner]]
        bary2 = np.einsum("nij,nj->ni", t[:, :2], struct_xy[inner] - t[:, 2])
        bary = np.column_stack([bary2, 1.0 - bary2.sum(axis=1)])
        rows.append(np.repeat(inner, 3))
        cols.append(tri.simplices[simplex[inner]].reshape(-1))
        vals.append(bary.reshape(-1))
    outer = np.flatnonzero(outside)
    if len(outer):
        edges = tri.convex_hull
        dist, t = _segment_distance(struct_xy[outer], aero_xy[edges[:, 0]],
                                    aero_xy[edges[:, 1]])
        best = dist.argmin(axis=1)
        tb = t[np.arange(len(outer)), best]
        rows.append(np.repeat(outer, 2))
        cols.append(edges[best].reshape(-1))
        vals.append(np.column_stack([1.0 - tb, tb]).reshape(-1))
    matrix = scipy.sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(len(struct_xy), len(aero_xy)))
    return matrix, outside


def force_cell_samples(corners: np.ndarray, n_sub: int) -> tuple[np.ndarray, np.ndarray]:
    """Sample points (n_panels, n_sub², 2) and area fractions (n_panels, n_sub²) of every
    panel of the corner grid (n_c+1, n_s+1, 2) moved a quarter of its chord upstream, the
    leading-edge row cut at the leading edge (midpoint rule in the bilinear map of each
    cell; fractions sum to 1 per panel)."""
    c = np.asarray(corners, float)
    step = c[1:] - c[:-1]
    front, back = c[:-1] - 0.25 * step, c[1:] - 0.25 * step        # (n_c, n_s+1, 2)
    front[0] = c[0]                     # the leading-edge row's cell starts at the edge
    a, b, cc, d = front[:, :-1], back[:, :-1], back[:, 1:], front[:, 1:]
    u = (np.arange(n_sub) + 0.5) / n_sub
    U, V = (g.reshape(-1)[:, None] for g in np.meshgrid(u, u, indexing="ij"))
    pts = (a[..., None, :] * ((1 - U) * (1 - V)) + b[..., None, :] * (U * (1 - V))
           + cc[..., None, :] * (U * V) + d[..., None, :] * ((1 - U) * V))
    d_du = (b - a)[..., None, :] * (1 - V) + (cc - d)[..., None, :] * V
    d_dv = (d - a)[..., None, :] * (1 - U) + (cc - b)[..., None, :] * U
    jac = np.abs(d_du[..., 0] * d_dv[..., 1] - d_du[..., 1] * d_dv[..., 0])
    n_p = a.shape[0] * a.shape[1]
    jac = jac.reshape(n_p, -1)
    return pts.reshape(n_p, -1, 2), jac / jac.sum(axis=1, keepdims=True)


def shape_function_triangles(struct_xy: np.ndarray, elements=None, outline=None
                             ) -> tuple[np.ndarray, np.ndarray, scipy.sparse.csr_matrix]:
    """The piecewise-linear shape functions of the conservative transfer.

    Returns points (n_pts, 2), triangles (n_tri, 3) into them, and the (n_pts, n_nodes)
    matrix giving point values from nodal values. Without elements: the nodes and their
    Delaunay triangles whose centroid lies on the wing (``outline``). With elements
    (m, 3|4; a triangle repeats its third node in column 4): each triangle as is, each quad
    split into four triangles about its vertex centroid, valued at the mean of the corners
    (so ∫N_k is a quarter of each quad's area and a third of each triangle's)."""
    n = len(struct_xy)
    if elements is None:
        tri = Delaunay(struct_xy).simplices
        if outline is not None:
            size = float(np.ptp(outline, axis=0).max())
            centroid = struct_xy[tri].mean(axis=1)
            tri = tri[distance_outside_polygon(centroid, outline) <= 1e-9 * size]
        return struct_xy, tri, scipy.sparse.identity(n, format="csr")
    el = np.asarray(elements)
    if el.ndim != 2 or el.shape[1] not in (3, 4) or el.dtype.kind not in "iu" \
            or (el.size and (el.min() < 0 or el.max() >= n)):
        raise VlmInputError(f"elements (shape {el.shape}, dtype {el.dtype}) must be integer "
                            f"(m, 3) or (m, 4) node ids below {n}")
    if el.shape[1] == 3:
        el = np.concatenate([el, el[:, 2:3]], axis=1)
    is_tri = el[:, 3] == el[:, 2]
    quads = el[~is_tri]
    centre = n + np.arange(len(quads))
    split = [np.stack([quads[:, k], quads[:, (k + 1) % 4], centre], axis=1) for k in range(4)]
    tri = np.concatenate([el[is_tri, :3]] + split)
    rows = np.concatenate([np.arange(n), np.repeat(centre, 4)])
    cols = np.concatenate([np.arange(n), quads.reshape(-1)])
    vals = np.concatenate([np.ones(n), np.full(4 * len(quads), 0.25)])
    fold = scipy.sparse.csr_matrix((vals, (rows, cols)), shape=(n + len(quads), n))
    return np.concatenate([struct_xy, struct_xy[quads].mean(axis=1)]), tri, fold


def _barycentric(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (..., 3) of points (..., 2) in triangles (..., 3, 2)."""
    a, b, c = corners[..., 0, :], corners[..., 1, :], corners[..., 2, :]
    v0, v1, v2 = b - a, c - a, points - a
    det = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
    det = np.where(det != 0.0, det, np.inf)
    l1 = (v2[..., 0] * v1[..., 1] - v2[..., 1] * v1[..., 0]) / det
    l2 = (v0[..., 0] * v2[..., 1] - v0[..., 1] * v2[..., 0]) / det
    return np.stack([1.0 - l1 - l2, l1, l2], axis=-1)


def locate_in_triangles(points: np.ndarray, xy: np.ndarray, tri: np.ndarray,
                        n_candidates: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """For each point, the triangle that contains it — or, outside the triangulation, the
    nearest of the ``n_candidates`` triangles with the closest centroids — and its
    barycentric weights, clipped to >= 0 and renormalised (a point outside is moved onto
    the triangle). Returns triangle ids (n,) and weights (n, 3)."""
    centroid = xy[tri].mean(axis=1)
    k = min(n_candidates, len(tri))
    _, cand = cKDTree(centroid).query(points, k=k)
    cand = cand.reshape(len(points), k)
    bary = _barycentric(points[:, None, :], xy[tri[cand]])
    best = bary.min(axis=2).argmax(axis=1)
    rows = np.arange(len(points))
    weights = np.clip(bary[rows, best], 0.0, None)
    return cand[rows, best], weights / weights.sum(axis=1, keepdims=True)


def conservative_pressure_matrix(corners: np.ndarray, panel_area: np.ndarray,
                                 struct_xy: np.ndarray, outline: np.ndarray, elements=None,
                                 n_sub: int = 8
                                 ) -> tuple[scipy.sparse.csr_matrix, np.ndarray]:
    """(n_nodes, n_panels) matrix Δp → nodal pressure of the conservative scheme, and the
    (n_nodes,) ∫N_k (m²) it divides by (see module docstring)."""
    xy, tri, fold = shape_function_triangles(struct_xy, elements, outline)
    samples, fraction = force_cell_samples(corners, n_sub)
    n_p, n_s = fraction.shape
    which, bary = locate_in_triangles(samples.reshape(-1, 2), xy, tri)
    force = (fraction * panel_area[:, None]).reshape(-1)             # m² per sample
    to_points = scipy.sparse.csr_matrix(
        ((bary * force[:, None]).reshape(-1),
         (tri[which].reshape(-1), np.repeat(np.repeat(np.arange(n_p), n_s), 3))),
        shape=(len(xy), n_p))
    nodal_force = (fold.T @ to_points).tocsr()                        # N per Pa of a panel
    point_area = np.zeros(len(xy))
    np.add.at(point_area, tri.reshape(-1), np.repeat(_triangle_areas(xy, tri) / 3.0, 3))
    hat = fold.T @ point_area
    if np.any(hat <= 0.0):
        raise VlmInputError(f"{np.count_nonzero(hat <= 0.0)} structural node(s) belong to no "
                            f"triangle on the wing: they cannot carry pressure")
    return (scipy.sparse.diags(1.0 / hat) @ nodal_force).tocsr(), hat


# -- the interface ----------------------------------------------------------------------
@dataclass(frozen=True)
class CollocationMotion:
    """Structural motion at the collocation points (n_panels,) each."""

    uz: np.ndarray       # m
    vz: np.ndarray       # ∂u_z/∂t, m/s
    slope: np.ndarray    # ∂u_z/∂x, rad


@dataclass(frozen=True)
class LoadBalance:
    """Loads of one Δp field integrated on both sides of the transfer."""

    lift_aero: float
    lift_struct: float
    pitching_aero: float
    pitching_struct: float
    rolling_aero: float
    rolling_struct: float

    @staticmethod
    def _rel(a: float, b: float) -> float:
        return abs(b - a) / abs(a) if a != 0.0 else (0.0 if b == 0.0 else float("inf"))

    @property
    def lift_error(self) -> float:
        return self._rel(self.lift_aero, self.lift_struct)

    @property
    def pitching_error(self) -> float:
        return self._rel(self.pitching_aero, self.pitching_struct)

    @property
    def rolling_error(self) -> float:
        return self._rel(self.rolling_aero, self.rolling_struct)


class Interface:
    """Motion and pressure transfer between structural nodes and a lattice, built once.

    collocation_xy, pressure_xy (n_panels, 2) m; corners (n_c+1, n_s+1, 2) the lattice's
    panel corners; outline (n_v, 2) the wing planform; struct_xy (n_nodes, 2 or 3) m.
    ``elements`` (optional, (m, 3|4) node ids) are the structure's own elements;
    ``node_area`` (n_nodes,) m² the areas the structure integrates pressure with (default:
    ∫N_k of the transfer's triangulation, which for elements is a quarter of each quad and
    a third of each triangle). ``pressure_transfer``: "conservative" or "interpolate" (see
    the module docstring). Nodes more than ``outside_tolerance`` (default 1e-6 reference
    lengths) outside the planform are logged as a warning, more than
    ``max_outside_distance`` (default 5 % of ``reference_length``, the planform size when
    not given) rejected. Moments are about ``moment_reference`` as in :mod:`loads`.
    Use :meth:`for_lattice` to take the lattice data from a :class:`VortexLattice`.
    """

    def __init__(self, collocation_xy, pressure_xy, corners, outline, struct_xy,
                 node_area=None, *, elements=None, pressure_transfer: str = "conservative",
                 n_sub: int = 8, moment_reference=(0.0, 0.0),
                 reference_length: float | None = None,
                 outside_tolerance: float | None = None,
                 max_outside_distance: float | None = None) -> None:
        if pressure_transfer not in ("conservative", "interpolate"):
            raise VlmInputError(f"pressure_transfer = {pressure_transfer!r}: must be "
                                f"'conservative' or 'interpolate'")
        if isinstance(n_sub, bool) or int(n_sub) != n_sub or n_sub < 1:
            raise VlmInputError(f"n_sub = {n_sub!r}: must be an integer >= 1")
        self.pressure_transfer = pressure_transfer
        self.collocation_xy = _xy("collocation_xy", collocation_xy)
        self.pressure_xy = _xy("pressure_xy", pressure_xy)
        corners = np.asarray(corners, float)[..., :2]
        from .lattice import polygon_area_centroid
        quads = np.stack([corners[:-1, :-1], corners[1:, :-1], corners[1:, 1:],
                          corners[:-1, 1:]], axis=2).reshape(-1, 4, 2)
        self.panel_area = polygon_area_centroid(quads)[0]
        if self.panel_area.shape != (len(self.pressure_xy),):
            raise VlmInputError(f"corners give {len(self.panel_area)} panels, pressure_xy "
                                f"{len(self.pressure_xy)}")
        self.outline = _xy("outline", outline)
        self.struct_xy = _xy("struct_xy", struct_xy)
        self.moment_reference = np.asarray(moment_reference, float).reshape(2)
        length = (float(np.ptp(self.outline, axis=0).max()) if reference_length is None
                  else float(reference_length))
        tol = 1e-6 * length if outside_tolerance is None else float(outside_tolerance)
        far = 0.05 * length if max_outside_distance is None else float(max_outside_distance)
        self._check_nodes_on_wing(tol, far)

        self.E_value, self.E_slope = thin_plate_spline_matrices(self.struct_xy,
                                                                self.collocation_xy)
        self._warn_spline_extrapolation(tol)
        self.P_interpolate, self.extrapolated = triangle_interpolation_matrix(
            self.pressure_xy, self.struct_xy)
        self.P_conservative, self.shape_area = conservative_pressure_matrix(
            corners, self.panel_area, self.struct_xy, self.outline, elements, int(n_sub))
        self.P = (self.P_conservative if pressure_transfer == "conservative"
                  else self.P_interpolate)
        if node_area is None:
            self.node_area = self.shape_area
        else:
            self.node_area = finite_array("node_area", node_area, (len(self.struct_xy),))
            if np.any(self.node_area < 0.0) or not self.node_area.sum() > 0.0:
                raise VlmInputError("node_area must be >= 0 with a positive sum")

    @classmethod
    def for_lattice(cls, vl, struct_xy, node_area=None, **kwargs) -> "Interface":
        """Interface between the nodes ``struct_xy`` and the lattice of ``vl``
        (a :class:`VortexLattice`); the reference length is its root chord."""
        lat = vl.lattice
        kwargs.setdefault("moment_reference", tuple(lat.moment_reference))
        kwargs.setdefault("reference_length", lat.reference_chord)
        return cls(lat.collocation, lat.force_points, lat.corners, lat.outline, struct_xy,
                   node_area, **kwargs)

    @property
    def n_nodes(self) -> int:
        return len(self.struct_xy)

    def to_aero(self, uz, vz) -> CollocationMotion:
        """Nodal u_z (m) and v_z (m/s), (n_nodes,) each, at the collocation points."""
        uz = finite_array("uz", uz, (self.n_nodes,))
        vz = finite_array("vz", vz, (self.n_nodes,))
        return CollocationMotion(uz=self.E_value @ uz, vz=self.E_value @ vz,
                                 slope=self.E_slope @ uz)

    def step_inputs(self, U_inf: float, rho: float, alpha: float, uz, vz) -> StepInputs:
        """:class:`StepInputs` from nodal u_z and v_z (only what the step needs)."""
        uz = finite_array("uz", uz, (self.n_nodes,))
        vz = finite_array("vz", vz, (self.n_nodes,))
        return StepInputs(U_inf=U_inf, rho=rho, alpha=alpha, slope=self.E_slope @ uz,
                          vz=self.E_value @ vz)

    def to_struct(self, dp) -> np.ndarray:
        """Panel Δp (n_panels,) Pa → nodal pressure (n_nodes,) Pa, lower minus upper."""
        dp = finite_array("dp", dp, (len(self.pressure_xy),))
        return self.P @ dp

    def load_balance(self, dp) -> LoadBalance:
        """Lift and moments of ``dp`` on the lattice and after :meth:`to_struct`."""
        dp = finite_array("dp", dp, (len(self.pressure_xy),))
        f_aero = dp * self.panel_area
        f_struct = self.to_struct(dp) * self.node_area
        arm_a = self.pressure_xy - self.moment_reference
        arm_s = self.struct_xy - self.moment_reference
        return LoadBalance(
            lift_aero=float(f_aero.sum()), lift_struct=float(f_struct.sum()),
            pitching_aero=float(-(f_aero * arm_a[:, 0]).sum()),
            pitching_struct=float(-(f_struct * arm_s[:, 0]).sum()),
            rolling_aero=float((f_aero * arm_a[:, 1]).sum()),
            rolling_struct=float((f_struct * arm_s[:, 1]).sum()))

    # -- checks -------------------------------------------------------------------------
    def _check_nodes_on_wing(self, tol: float, far: float) -> None:
        gap = distance_outside_polygon(self.struct_xy, self.outline)
        worst = int(gap.argmax())
        if gap[worst] > far:
            raise VlmInputError(
                f"{np.count_nonzero(gap > far)} structural node(s) lie more than {far:.3g} m "
                f"outside the wing planform (node {worst} at {self.struct_xy[worst]} is "
                f"{gap[worst]:.3g} m outside): wrong units or wrong wing?")
        if gap[worst] > tol:
            logger.warning("%d structural node(s) lie outside the wing planform, up to "
                           "%.3g m (node %d); their pressure is extrapolated from the "
                           "nearest edge of the aero points", np.count_nonzero(gap > tol),
                           gap[worst], worst)

    def _warn_spline_extrapolation(self, tol: float) -> None:
        hull = ConvexHull(self.struct_xy)
        polygon = self.struct_xy[hull.vertices]
        gap = distance_outside_polygon(self.collocation_xy, polygon)
        if gap.max() > tol:
            logger.warning("%d collocation point(s) lie outside the structural nodes' "
                           "convex hull, up to %.3g m: the thin-plate spline extrapolates "
                           "the motion there", np.count_nonzero(gap > tol), gap.max())
