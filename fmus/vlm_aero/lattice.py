"""Planar vortex-ring lattices: geometry only (no flow quantities).

A wing is a structured grid of panel corners ``(n_chord+1, n_span+1, 2)`` (x downstream,
y spanwise, m), row i = 0 at the leading edge, column j = 0 at the root. Panel k = i·n_span
+ j. Following Katz & Plotkin (2001) §12.3 each panel carries a vortex ring whose leading
side lies on the panel's quarter-chord line and whose trailing side lies a quarter panel
chord behind the panel (on the next panel's quarter chord, or behind the trailing edge for
the last row); the collocation point is the panel's three-quarter-chord point at mid-span.
Collapsed panel sides (a delta wing's tip, where the chord vanishes) are allowed: such
panels are triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import VlmInputError


@dataclass(frozen=True)
class Lattice:
    """Geometry of a planar vortex-ring lattice; build it with :func:`build_lattice`.

    Shapes: n_c = n_chord, n_s = n_span, n_p = n_c·n_s panels.
    """

    corners: np.ndarray          # (n_c+1, n_s+1, 2) panel corners, m
    ring_corners: np.ndarray     # (n_c+1, n_s+1, 2) vortex-ring corners, m
    collocation: np.ndarray      # (n_p, 2) three-quarter-chord points, m
    force_points: np.ndarray     # (n_p, 2) midpoints of the rings' leading sides, m
    centroids: np.ndarray        # (n_p, 2) panel centroids, m
    area: np.ndarray             # (n_p,) panel areas, m²
    chord: np.ndarray            # (n_p,) panel chord at mid-span (leading to trailing side), m
    symmetric: bool              # image wing mirrored in y = 0 (wall or symmetry plane)
    reference_chord: float       # m, the root chord; the wake length is counted in it
    moment_reference: np.ndarray  # (2,) point the moments are taken about, m

    @property
    def n_chord(self) -> int:
        return self.corners.shape[0] - 1

    @property
    def n_span(self) -> int:
        return self.corners.shape[1] - 1

    @property
    def n_panels(self) -> int:
        return self.n_chord * self.n_span

    @property
    def total_area(self) -> float:
        """Planform area of the lattice (one side only if symmetric), m²."""
        return float(self.area.sum())

    @property
    def shedding_line(self) -> np.ndarray:
        """(n_s+1, 2) trailing sides of the last ring row: where the wake starts, m."""
        return self.ring_corners[-1]

    @property
    def outline(self) -> np.ndarray:
        """(n_vertices, 2) planform boundary, counter-clockwise, collapsed points removed."""
        c = self.corners
        loop = np.concatenate([c[:, 0], c[-1, 1:], c[-2::-1, -1], c[0, -2:0:-1]])
        keep = np.ones(len(loop), bool)
        keep[1:] = np.any(np.abs(np.diff(loop, axis=0)) > 0.0, axis=1)
        loop = loop[keep]
        if np.all(loop[0] == loop[-1]):
            loop = loop[:-1]
        return loop


def polygon_area_centroid(quads: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed shoelace area (n,) and centroid (n, 2) of quadrilaterals (n, 4, 2)."""
    x, y = quads[..., 0], quads[..., 1]
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum(axis=1)
    safe = np.where(area != 0.0, area, 1.0)
    cx = ((x + xn) * cross).sum(axis=1) / (6.0 * safe)
    cy = ((y + yn) * cross).sum(axis=1) / (6.0 * safe)
    return area, np.stack([cx, cy], axis=1)


def build_lattice(corners: np.ndarray, symmetric: bool = False,
                  reference_chord: float | None = None,
                  moment_reference: tuple[float, float] = (0.0, 0.0)) -> Lattice:
    """Vortex-ring lattice on a structured grid of panel corners.

    corners: (n_chord+1, n_span+1, 2) or (..., 3) m; a third column must be constant (the
    model is planar, small disturbance). x must increase along each chordwise line (rows
    from leading to trailing edge) and panels must be counter-clockwise seen from +z
    (y increasing with j). ``reference_chord`` defaults to the root chord (j = 0).
    Raises :class:`VlmInputError` for a degenerate grid.
    """
    c = np.asarray(corners, dtype=float)
    if c.ndim != 3 or c.shape[2] not in (2, 3) or c.shape[0] < 2 or c.shape[1] < 2:
        raise VlmInputError(f"corners has shape {c.shape}: expected (n_chord+1, n_span+1, 2 "
                            f"or 3) with n_chord, n_span >= 1")
    if not np.all(np.isfinite(c)):
        raise VlmInputError("corners contain NaN or infinite coordinates")
    size = float(np.ptp(c[..., :2].reshape(-1, 2), axis=0).max())
    if size <= 0.0:
        raise VlmInputError("corners are all the same point: the lattice has no extent")
    if c.shape[2] == 3:
        dz = float(np.ptp(c[..., 2]))
        if dz > 1e-9 * size:
            raise VlmInputError(f"corners span {dz:.3g} m in z: the lattice must be planar "
                                f"(small-disturbance model; camber enters through the slope)")
        c = c[..., :2]
    c = c.copy()

    dx_line = np.diff(c[..., 0], axis=0)                       # (n_c, n_s+1)
    line_chord = c[-1, :, 0] - c[0, :, 0]
    if np.any(dx_line < 0.0) or np.any(line_chord < 0.0):
        raise VlmInputError("x must not decrease along a chordwise grid line (rows go from "
                            "the leading edge to the trailing edge)")
    quads = np.stack([c[:-1, :-1], c[1:, :-1], c[1:, 1:], c[:-1, 1:]], axis=2).reshape(-1, 4, 2)
    area, centroid = polygon_area_centroid(quads)
    if np.any(area <= 1e-12 * size * size):
        bad = np.flatnonzero(area <= 1e-12 * size * size)
        raise VlmInputError(
            f"{len(bad)} panel(s) have zero or negative area (first: panel {bad[0]}, "
            f"area {area[bad[0]]:.3g} m²): the grid is degenerate or clockwise (y must "
            f"increase with the spanwise index)")

    # vortex-ring corners: a quarter panel chord downstream along each chordwise line
    ring = c.copy()
    ring[:-1] = c[:-1] + 0.25 * (c[1:] - c[:-1])
    ring[-1] = c[-1] + 0.25 * (c[-1] - c[-2])

    front = 0.5 * (c[:-1, :-1] + c[:-1, 1:])                    # mid-span, leading side
    back = 0.5 * (c[1:, :-1] + c[1:, 1:])
    collocation = (front + 0.75 * (back - front)).reshape(-1, 2)
    force_points = (0.5 * (ring[:-1, :-1] + ring[:-1, 1:])).reshape(-1, 2)
    chord = np.hypot(*(back - front).reshape(-1, 2).T)
    if np.any(chord <= 1e-12 * size):
        raise VlmInputError("a panel has zero chord at mid-span: the grid is degenerate")

    if symmetric and np.any(c[..., 1] < -1e-12 * size):
        raise VlmInputError("symmetric lattice: every corner must have y >= 0 (the image "
                            "wing is mirrored in y = 0)")
    ref_chord = float(line_chord[0]) if reference_chord is None else float(reference_chord)
    if not (np.isfinite(ref_chord) and ref_chord > 0.0):
        raise VlmInputError(f"reference_chord = {ref_chord!r}: must be a finite length > 0")
    mref = np.asarray(moment_reference, dtype=float).reshape(-1)
    if mref.shape != (2,) or not np.all(np.isfinite(mref)):
        raise VlmInputError(f"moment_reference = {moment_reference!r}: expected finite (x, y)")
    return Lattice(corners=c, ring_corners=ring, collocation=collocation,
                   force_points=force_points, centroids=centroid, area=area, chord=chord,
                   symmetric=bool(symmetric), reference_chord=ref_chord,
                   moment_reference=mref)


def _count(name: str, value: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise VlmInputError(f"{name} = {value!r}: must be an integer >= 1")
    return int(value)


def _length(name: str, value: float) -> float:
    value = float(value)
    if not (np.isfinite(value) and value > 0.0):
        raise VlmInputError(f"{name} = {value!r}: must be a finite length > 0")
    return value


def delta_wing_corners(root_chord: float = 0.381, span: float = 0.381, n_chord: int = 30,
                       n_span: int = 30) -> np.ndarray:
    """Corners of the paper's right-triangle wing: apex (0,0), root TE (c,0), tip (c,b).

    Uniform spanwise stations y_j = j·b/n_span; along each station uniform chordwise
    stations from the leading edge x = c·y/b to the trailing edge x = c. The outermost
    panel column collapses to triangles at the tip. Returns (n_chord+1, n_span+1, 2).
    """
    c, b = _length("root_chord", root_chord), _length("span", span)
    n_c, n_s = _count("n_chord", n_chord), _count("n_span", n_span)
    y = np.linspace(0.0, b, n_s + 1)
    x_le = c * y / b
    s = np.linspace(0.0, 1.0, n_c + 1)[:, None]
    x = x_le[None, :] + s * (c - x_le[None, :])
    return np.stack([x, np.broadcast_to(y, x.shape)], axis=-1)


def trapezoidal_wing_corners(root_chord: float, tip_chord: float, semi_span: float,
                             le_sweep_rad: float, n_chord: int, n_span: int,
                             y_stations: np.ndarray | None = None) -> np.ndarray:
    """Corners of a straight-tapered, swept half-wing from the root (y = 0) to the tip.

    Leading edge x = y·tan(sweep); chord varies linearly from root to tip; uniform chordwise
    division, spanwise at ``y_stations`` (default uniform). Rectangular wings are the case
    tip_chord = root_chord, sweep = 0. Returns (n_chord+1, n_span+1, 2).
    """
    cr, b = _length("root_chord", root_chord), _length("semi_span", semi_span)
    ct = float(tip_chord)
    if not (np.isfinite(ct) and ct >= 0.0):
        raise VlmInputError(f"tip_chord = {tip_chord!r}: must be a finite length >= 0")
    if not (np.isfinite(le_sweep_rad) and abs(le_sweep_rad) < 0.5 * np.pi):
        raise VlmInputError(f"le_sweep_rad = {le_sweep_rad!r}: must lie in (-pi/2, pi/2)")
    n_c, n_s = _count("n_chord", n_chord), _count("n_span", n_span)
    if y_stations is None:
        y = np.linspace(0.0, b, n_s + 1)
    else:
        y = np.asarray(y_stations, dtype=float)
        if y.shape != (n_s + 1,) or np.any(np.diff(y) <= 0.0):
            raise VlmInputError(f"y_stations: expected {n_s + 1} increasing values")
    x_le = y * np.tan(le_sweep_rad)
    chord = cr + (ct - cr) * (y - y[0]) / (y[-1] - y[0])
    s = np.linspace(0.0, 1.0, n_c + 1)[:, None]
    x = x_le[None, :] + s * chord[None, :]
    return np.stack([x, np.broadcast_to(y, x.shape)], axis=-1)
