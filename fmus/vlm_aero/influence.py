"""Influence matrices of the planar lattice and wake (paper eq. 37: A_b and A_w).

Entry [p, r] is the upwash w (m/s) at collocation point p induced by ring r of unit
circulation, including the image wing when the lattice is symmetric.
"""

from __future__ import annotations

import numpy as np

from .biot_savart import ring_grid_upwash
from .lattice import Lattice


def bound_influence(lattice: Lattice, core_radius: float) -> np.ndarray:
    """A_b (n_panels, n_panels): the wing's rings at its own collocation points."""
    w = ring_grid_upwash(lattice.collocation, lattice.ring_corners, core_radius,
                         mirror_y=lattice.symmetric)
    return w.reshape(lattice.n_panels, lattice.n_panels)


def wake_corners(lattice: Lattice, wake_edges: np.ndarray) -> np.ndarray:
    """(n_rows+1, n_span+1, 2) corners of a planar wake whose row edges lie at the
    streamwise offsets ``wake_edges`` (n_rows+1,) m behind the shedding line."""
    line = lattice.shedding_line                                    # (n_s+1, 2)
    corners = np.repeat(line[None, :, :], len(wake_edges), axis=0)
    corners[..., 0] += np.asarray(wake_edges, float)[:, None]
    return corners


def wake_influence(lattice: Lattice, wake_edges: np.ndarray, core_radius: float) -> np.ndarray:
    """A_w (n_panels, n_rows·n_span) for the wake rows between consecutive ``wake_edges``.

    Column k·n_span + j is wake ring (row k counted from the trailing edge, strip j).
    """
    w = ring_grid_upwash(lattice.collocation, wake_corners(lattice, wake_edges), core_radius,
                         mirror_y=lattice.symmetric)
    return w.reshape(lattice.n_panels, -1)


def steady_influence(lattice: Lattice, wake_length: float, core_radius: float,
                     bound: np.ndarray | None = None) -> np.ndarray:
    """A_b plus a steady wake of ``wake_length`` m: one ring per strip, carrying the
    circulation of the strip's trailing-edge ring (added to that ring's column).
    ``bound``: A_b of this lattice and core radius, already assembled (not modified)."""
    a = bound_influence(lattice, core_radius) if bound is None else np.array(bound)
    a_wake = wake_influence(lattice, np.array([0.0, wake_length]), core_radius)
    te = np.arange(lattice.n_panels - lattice.n_span, lattice.n_panels)
    a[:, te] += a_wake
    return a
