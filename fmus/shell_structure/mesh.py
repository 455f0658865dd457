"""Quad-dominant meshes: the delta-wing planform and rectangles for verification.

A mesh is nodes ``(n_nodes, 3)`` float, elements ``(n_el, 4)`` int (counter-clockwise seen
from +z; a triangle repeats its third node in column 4) and named node sets.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ShellInputError

#: Size bound of the delta-wing mesh (the paper's wing has 614 nodes, the default 595).
#: Measured on a 2-core machine (aefmu modes, 6 modes, peak resident memory / wall time):
#: 2278 nodes 0.2 GB / 4 s, 5151 nodes 0.4 GB / 16 s, 11476 nodes 0.7 GB / 40 s; the cost
#: grows faster than the node count. 12000 nodes (n_chord_elements <= 153) is about 20
#: times the paper's mesh, ample for a convergence study; beyond it a mesh is refused
#: rather than left to run out of memory or time without a word.
MAX_NODES = 12_000
#: Above this many nodes the work is legitimate but slow: callers log progress.
SLOW_NODES = 3_000
_BASE_BYTES, _BYTES_PER_NODE = 100e6, 55e3       # fit of the measurements above


def delta_wing_size(n_chord_elements: int) -> tuple[int, int]:
    """(n_nodes, n_elements) of :func:`delta_wing_mesh` with ``n_chord_elements``, without
    building it: (n+1)(n+2)/2 nodes and n(n+1)/2 elements."""
    n = int(n_chord_elements)
    return (n + 1) * (n + 2) // 2, n * (n + 1) // 2


def memory_estimate(n_nodes: int) -> float:
    """Estimated peak memory of a modal or time-step solution on ``n_nodes`` nodes, bytes
    (a fit of the measurements quoted at :data:`MAX_NODES`)."""
    return _BASE_BYTES + _BYTES_PER_NODE * n_nodes


def max_chord_elements() -> int:
    """Largest ``n_chord_elements`` whose mesh has at most :data:`MAX_NODES` nodes."""
    n = int((2.0 * MAX_NODES) ** 0.5)
    while delta_wing_size(n + 1)[0] <= MAX_NODES:
        n += 1
    while delta_wing_size(n)[0] > MAX_NODES:
        n -= 1
    return n


def size_error(n_chord_elements: int) -> str | None:
    """None if the delta-wing mesh of ``n_chord_elements`` is within :data:`MAX_NODES`, else
    a message naming the value, what it implies and the allowed range."""
    n_nodes, _ = delta_wing_size(n_chord_elements)
    if n_nodes <= MAX_NODES:
        return None
    return (f"n_chord_elements = {n_chord_elements}: gives {n_nodes} nodes, {6 * n_nodes} "
            f"dofs, about {memory_estimate(n_nodes) / 1e9:.1f} GB; the limit is "
            f"{MAX_NODES} nodes, n_chord_elements <= {max_chord_elements()}")


@dataclass(frozen=True)
class Mesh:
    nodes: np.ndarray                     # (n_nodes, 3) m
    elements: np.ndarray                  # (n_el, 4) node ids
    node_sets: dict = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_elements(self) -> int:
        return len(self.elements)

    @property
    def is_triangle(self) -> np.ndarray:
        """(n_el,) bool, True where column 4 repeats column 3."""
        return self.elements[:, 3] == self.elements[:, 2]


def _graded_stations(n: int, breaks: tuple[float, ...]) -> np.ndarray:
    """n+1 points on [0, 1], uniform inside each interval between ``breaks``.

    The breakpoints themselves are always stations; the n intervals are shared out in
    proportion to the interval lengths (largest remainder), each interval getting >= 1.
    """
    edges = np.unique(np.concatenate(([0.0], np.asarray(breaks, float), [1.0])))
    lengths = np.diff(edges)
    if n < len(lengths):
        raise ShellInputError(f"n_chord_elements = {n}: needs at least {len(lengths)} to "
                              f"put nodes on the breakpoints {tuple(edges)}")
    share = lengths * n
    counts = np.maximum(np.floor(share).astype(int), 1)
    while counts.sum() < n:
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > n:
        counts[np.argmax(np.where(counts > 1, counts - share, -np.inf))] -= 1
    pieces = [np.linspace(a, b, k + 1)[:-1] for a, b, k in zip(edges[:-1], edges[1:], counts)]
    return np.concatenate(pieces + [np.array([1.0])])


def delta_wing_mesh(root_chord: float = 0.381, span: float = 0.381,
                    n_chord_elements: int = 33, clamp_start: float = 0.2,
                    clamp_end: float = 0.8) -> Mesh:
    """Mesh of the right-triangle wing: apex (0,0), root trailing edge (c,0), tip (c,b).

    A tensor grid of stations s_i (the same in x/c and y/b, graded so that nodes fall on
    the clamp limits) clipped by the leading edge x/c = y/b: quads inside, one right
    triangle per spanwise row along the leading edge. The default (33 elements along the
    root) has 561 elements and 595 nodes, close to the paper's 552 and 614. Meshes of more
    than :data:`MAX_NODES` nodes are refused (:func:`size_error`).

    Node sets: ``root`` (y = 0), ``root_clamp`` (y = 0, clamp_start*c <= x <= clamp_end*c),
    ``leading_edge``, ``trailing_edge``, ``tip`` (the single node at (c, b)).
    """
    for name, value in (("root_chord", root_chord), ("span", span)):
        if not (np.isfinite(value) and value > 0):
            raise ShellInputError(f"{name} = {value!r}: must be a finite length > 0")
    if not (0.0 <= clamp_start < clamp_end <= 1.0):
        raise ShellInputError(f"clamp = ({clamp_start}, {clamp_end}): need "
                              f"0 <= clamp_start < clamp_end <= 1")
    if int(n_chord_elements) != n_chord_elements or n_chord_elements < 2:
        raise ShellInputError(f"n_chord_elements = {n_chord_elements!r}: must be an integer >= 2")
    if (message := size_error(n_chord_elements)) is not None:
        raise ShellInputError(message)
    n = int(n_chord_elements)
    s = _graded_stations(n, tuple(b for b in (clamp_start, clamp_end) if 0.0 < b < 1.0))

    # node (i, j) at x = s_i c, y = s_j b exists for i >= j (on or behind the leading edge)
    ii, jj = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = ii >= jj
    node_id = -np.ones((n + 1, n + 1), dtype=np.int64)
    order = np.lexsort((ii[keep], jj[keep]))          # spanwise rows, then chordwise
    node_id[ii[keep][order], jj[keep][order]] = np.arange(keep.sum())
    nodes = np.zeros((keep.sum(), 3))
    nodes[:, 0] = s[ii[keep][order]] * root_chord
    nodes[:, 1] = s[jj[keep][order]] * span

    elements = []
    for j in range(n):
        # leading-edge triangle of row j, then the quads behind it
        elements.append([node_id[j, j], node_id[j + 1, j], node_id[j + 1, j + 1],
                         node_id[j + 1, j + 1]])
        i = np.arange(j + 1, n)
        elements.extend(np.stack([node_id[i, j], node_id[i + 1, j], node_id[i + 1, j + 1],
                                  node_id[i, j + 1]], axis=1).tolist())
    elements = np.asarray(elements, dtype=np.int64)

    x_over_c, y_over_b = nodes[:, 0] / root_chord, nodes[:, 1] / span
    tol = 1e-12
    root = np.flatnonzero(np.abs(y_over_b) < tol)
    clamp = root[(x_over_c[root] >= clamp_start - tol) & (x_over_c[root] <= clamp_end + tol)]
    node_sets = {
        "root": root,
        "root_clamp": clamp,
        "leading_edge": np.flatnonzero(np.abs(x_over_c - y_over_b) < tol),
        "trailing_edge": np.flatnonzero(np.abs(x_over_c - 1.0) < tol),
        "tip": np.array([node_id[n, n]]),
    }
    return Mesh(nodes, elements, node_sets)


def rectangle_mesh(length: float, width: float, n_x: int, n_y: int,
                   origin: tuple[float, float] = (0.0, 0.0)) -> Mesh:
    """Structured quad mesh of [x0, x0+length] x [y0, y0+width].

    Node sets: ``x_min``, ``x_max``, ``y_min``, ``y_max`` edges and ``corners``.
    """
    if not (length > 0 and width > 0 and n_x >= 1 and n_y >= 1):
        raise ShellInputError(f"rectangle {length} x {width} with {n_x} x {n_y} elements: "
                              f"sizes must be > 0 and counts >= 1")
    x = origin[0] + np.linspace(0.0, length, n_x + 1)
    y = origin[1] + np.linspace(0.0, width, n_y + 1)
    X, Y = np.meshgrid(x, y, indexing="xy")             # node id = j*(n_x+1) + i
    nodes = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    i, j = np.meshgrid(np.arange(n_x), np.arange(n_y), indexing="xy")
    n0 = (j * (n_x + 1) + i).ravel()
    elements = np.stack([n0, n0 + 1, n0 + n_x + 2, n0 + n_x + 1], axis=1)
    ids = np.arange(len(nodes)).reshape(n_y + 1, n_x + 1)
    node_sets = {
        "x_min": ids[:, 0], "x_max": ids[:, -1], "y_min": ids[0, :], "y_max": ids[-1, :],
        "corners": np.array([ids[0, 0], ids[0, -1], ids[-1, -1], ids[-1, 0]]),
    }
    return Mesh(nodes, elements, node_sets)
