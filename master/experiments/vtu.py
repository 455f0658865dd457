"""VTU snapshots for ParaView: the deformed structure, the aero lattice with its wake, and a
``.pvd`` collection that indexes snapshots by time.

Written with meshio (an optional dependency: ``pip install aefmu[vtu]``), imported inside
the functions. Pure functions of arrays; no FMI. Every file is written to a temporary name
and then renamed, so an interrupted run leaves only complete files, and the ``.pvd`` lists
only snapshots that exist.

Typical use in a run (one collection per part)::

    structure = PvdSeries(out, "structure")        # out/structure.pvd, out/structure/*.vtu
    path = write_structure_vtu(structure.next_path(), nodes, elements, u, vz=vz, p=p)
    structure.add(t, path)
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from master.errors import AefmuError

log = logging.getLogger(__name__)


class VtuError(AefmuError, ValueError):
    """Data handed to the VTU writer is malformed, or meshio is missing."""


def _meshio():
    try:
        import meshio
    except ImportError as exc:
        raise VtuError("VTU output needs meshio: install aefmu[vtu] "
                       "(pip install 'meshio>=5')") from exc
    return meshio


def _array(name: str, value, shape: tuple) -> np.ndarray:
    """value as a finite float array of the given shape (None in shape: any size)."""
    a = np.asarray(value, dtype=float)
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise VtuError(f"{name} must have shape {want}: got {a.shape}")
    if not np.all(np.isfinite(a)):
        i = np.unravel_index(np.argmax(~np.isfinite(a)), a.shape)
        raise VtuError(f"{name} must be finite: {name}[{', '.join(map(str, i))}] = {a[i]}")
    return a


def _write_atomic(meshio, path: Path, mesh) -> Path:
    path = Path(path)
    if path.suffix.lower() != ".vtu":
        raise VtuError(f"path must end in .vtu: got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    meshio.write(tmp, mesh, file_format="vtu")
    os.replace(tmp, path)
    log.debug("wrote %s", path)
    return path


def split_elements(elements) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(quads (q, 4), quad ids (q,), triangles (r, 3), triangle ids (r,)) of shell elements.

    elements (m, 4) int node ids; a triangle repeats its third node in column 4. Any other
    repeated node is an error.
    """
    e = np.asarray(elements)
    if e.ndim != 2 or e.shape[1] != 4 or not np.issubdtype(e.dtype, np.integer):
        raise VtuError(f"elements must be an (m, 4) integer array: got shape {e.shape}, "
                       f"dtype {e.dtype}")
    tri = e[:, 3] == e[:, 2]
    first3 = np.sort(e[:, :3], axis=1)
    bad = np.any(first3[:, 1:] == first3[:, :-1], axis=1)
    bad |= ~tri & np.any(e[:, 3:4] == e[:, :2], axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise VtuError(f"elements[{i}] = {e[i].tolist()} repeats a node: only a triangle's "
                       f"third node may repeat, in column 4")
    quad_ids, tri_ids = np.flatnonzero(~tri), np.flatnonzero(tri)
    return e[quad_ids], quad_ids, e[tri_ids, :3], tri_ids


def write_structure_vtu(path, nodes, elements, displacement, *, vz=None, p=None,
                        point_data: Mapping | None = None) -> Path:
    """One snapshot of the deformed shell as a VTU file; returns its path.

    nodes (n, 3) reference coordinates, m; elements (m, 4) node ids (quads, and triangles
    that repeat their third node in column 4); displacement (n, 3) or (n, 6) nodal
    translations (m) [and rotations (rad), written as ``rotation``]. Points are written
    at nodes + translation. Point data: ``displacement`` (n, 3) m (for Warp By Vector on
    the reference), ``uz`` m, ``vz`` m/s and ``p`` Pa (n,) when given, and any extra
    (n,) or (n, k) arrays in ``point_data``. Cell data ``element``: the element's row in
    ``elements``.
    """
    meshio = _meshio()
    x0 = _array("nodes", nodes, (None, 3))
    n = x0.shape[0]
    u = np.asarray(displacement, dtype=float)
    if u.ndim != 2 or u.shape[0] != n or u.shape[1] not in (3, 6):
        raise VtuError(f"displacement must have shape ({n}, 3) or ({n}, 6): got {u.shape}")
    u = _array("displacement", u, u.shape)
    quads, quad_ids, tris, tri_ids = split_elements(elements)
    ids = np.concatenate([quads.ravel(), tris.ravel()])
    if ids.size and (ids.min() < 0 or ids.max() >= n):
        raise VtuError(f"elements refer to node ids {ids.min()}..{ids.max()}: nodes has {n}")
    data = {"displacement": u[:, :3], "uz": u[:, 2]}
    if u.shape[1] == 6:
        data["rotation"] = u[:, 3:]
    if vz is not None:
        data["vz"] = _array("vz", vz, (n,))
    if p is not None:
        data["p"] = _array("p", p, (n,))
    for name, value in (point_data or {}).items():
        a = np.asarray(value, dtype=float)
        data[str(name)] = _array(str(name), a, (n,) + a.shape[1:])
    cells, element = [], []
    if quads.size:
        cells.append(("quad", quads.astype(np.int64)))
        element.append(quad_ids.astype(np.int64))
    if tris.size:
        cells.append(("triangle", tris.astype(np.int64)))
        element.append(tri_ids.astype(np.int64))
    if not cells:
        raise VtuError("elements is empty: nothing to write")
    mesh = meshio.Mesh(x0 + u[:, :3], cells, point_data=data,
                       cell_data={"element": element})
    return _write_atomic(meshio, path, mesh)


def wake_grid(shedding_line, wake_edges) -> np.ndarray:
    """(n_w+1, n_s+1, 2) corners of a planar wake: the shedding line (n_s+1, 2) m shifted
    downstream (+x) by each row edge of ``wake_edges`` (n_w+1,) m (0 first, increasing)."""
    line = _array("shedding_line", shedding_line, (None, 2))
    edges = _array("wake_edges", wake_edges, (None,))
    if edges.size < 1 or np.any(np.diff(edges) <= 0.0):
        raise VtuError(f"wake_edges must be non-empty and increase strictly: got "
                       f"{edges.tolist()[:6]}…")
    grid = np.repeat(line[None], edges.size, axis=0)
    grid[..., 0] += edges[:, None]
    return grid


def _grid_points(name: str, corners) -> np.ndarray:
    """(r+1, c+1, 3) points of a structured corner grid given in 2-D (z = 0) or 3-D."""
    g = np.asarray(corners, dtype=float)
    if g.ndim != 3 or g.shape[2] not in (2, 3) or g.shape[0] < 2 or g.shape[1] < 2:
        raise VtuError(f"{name} must have shape (rows+1, cols+1, 2 or 3) with at least "
                       f"one cell: got {g.shape}")
    g = _array(name, g, g.shape)
    if g.shape[2] == 2:
        g = np.concatenate([g, np.zeros(g.shape[:2] + (1,))], axis=2)
    return g


def _grid_quads(rows: int, cols: int, offset: int) -> np.ndarray:
    """(rows·cols, 4) counter-clockwise quads of a (rows+1, cols+1) point grid, row-major
    cells (cell k = i·cols + j), point ids offset by ``offset``."""
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    p00 = i * (cols + 1) + j
    quads = np.stack([p00, p00 + (cols + 1), p00 + (cols + 2), p00 + 1], axis=-1)
    return quads.reshape(-1, 4) + offset


def write_aero_vtu(path, corners, circulation, dp, *, wake_corners=None,
                   wake_circulation=None) -> Path:
    """One snapshot of the vortex lattice and its wake as a VTU file; returns its path.

    corners (n_c+1, n_s+1, 2 or 3) m: the wing grid, row i from the leading edge, column j
    from the root (pass the ring corners, ``Lattice.ring_corners``, for the wake to join
    the wing; the panel corners to show panels); circulation and dp (n_c·n_s,) in m²/s and
    Pa, panel k = i·n_s + j. wake_corners (n_w+1, n_s+1, 2 or 3) m (see :func:`wake_grid`),
    wake_circulation (n_w, n_s) m²/s, row 0 at the trailing edge; both or neither.
    Cells are quads (a delta wing's tip panels are quads with a collapsed side). Cell
    data: ``circulation``, ``dp`` (NaN on the wake) and ``region`` (0 wing, 1 wake).
    """
    meshio = _meshio()
    wing = _grid_points("corners", corners)
    n_c, n_s = wing.shape[0] - 1, wing.shape[1] - 1
    gamma = _array("circulation", circulation, (n_c * n_s,))
    dp_w = _array("dp", dp, (n_c * n_s,))
    points = [wing.reshape(-1, 3)]
    quads = [_grid_quads(n_c, n_s, 0)]
    cell_gamma, cell_dp, region = [gamma], [dp_w], [np.zeros(n_c * n_s, np.int32)]
    if (wake_corners is None) != (wake_circulation is None):
        raise VtuError("wake_corners and wake_circulation go together: give both or neither")
    if wake_corners is not None:
        wake = _grid_points("wake_corners", wake_corners)
        n_w = wake.shape[0] - 1
        if wake.shape[1] != n_s + 1:
            raise VtuError(f"wake_corners must have {n_s + 1} columns like the wing: got "
                           f"{wake.shape[1]}")
        wg = _array("wake_circulation", wake_circulation, (n_w, n_s))
        quads.append(_grid_quads(n_w, n_s, points[0].shape[0]))
        points.append(wake.reshape(-1, 3))
        cell_gamma.append(wg.ravel())
        cell_dp.append(np.full(n_w * n_s, np.nan))
        region.append(np.ones(n_w * n_s, np.int32))
    mesh = meshio.Mesh(np.concatenate(points), [("quad", np.concatenate(quads))],
                       cell_data={"circulation": [np.concatenate(cell_gamma)],
                                  "dp": [np.concatenate(cell_dp)],
                                  "region": [np.concatenate(region)]})
    return _write_atomic(meshio, path, mesh)


def write_pvd(path, entries: Sequence) -> Path:
    """A ParaView collection ``.pvd`` indexing snapshots by time; returns its path.

    entries: sequence of (time s, file) or (time s, file, part); a file is stored relative
    to the collection's folder when it lies inside it. Times must be finite; entries are
    written in the order given (ParaView sorts by time). Rewrite the whole collection
    after each snapshot: it is small, and written atomically.
    """
    path = Path(path)
    if path.suffix.lower() != ".pvd":
        raise VtuError(f"path must end in .pvd: got {str(path)!r}")
    root = path.parent.resolve()
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for k, entry in enumerate(entries):
        if len(entry) not in (2, 3):
            raise VtuError(f"entries[{k}] must be (time, file) or (time, file, part): "
                           f"got {entry!r}")
        time = float(entry[0])
        if not np.isfinite(time):
            raise VtuError(f"entries[{k}] time must be finite: got {entry[0]!r}")
        f = Path(entry[1])
        target = f if f.is_absolute() else root / f
        try:
            name = target.resolve().relative_to(root).as_posix()
        except ValueError:
            name = target.resolve().as_posix()
        part = int(entry[2]) if len(entry) == 3 else 0
        lines.append(f'    <DataSet timestep="{time!r}" group="" part="{part}" '
                     f"file={quoteattr(name)}/>")
    lines += ["  </Collection>", "</VTKFile>", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(lines), encoding="utf-8")
    os.replace(tmp, path)
    return path


def read_pvd(path) -> list[tuple[float, str, int]]:
    """Entries (time s, file as stored, part) of a ``.pvd`` collection, in file order."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise VtuError(f"cannot read the collection {str(path)!r}: {exc}") from exc
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        raise VtuError(f"{str(path)!r} is not a VTK collection (.pvd) file")
    out = []
    for ds in root.iter("DataSet"):
        try:
            out.append((float(ds.get("timestep")), str(ds.get("file")),
                        int(ds.get("part") or 0)))
        except (TypeError, ValueError):
            raise VtuError(f"{str(path)!r}: bad DataSet {ds.attrib}") from None
    return out


class PvdSeries:
    """Snapshots of one part (``structure``, ``aero``…) kept as DIR/NAME.pvd indexing
    DIR/NAME/NAME_00000.vtu, … by time.

    Opening a folder that already holds the collection continues it (a resumed run):
    :meth:`drop_after` then forgets the snapshots a resumed run will write again.
    """

    def __init__(self, directory, name: str):
        if not name or any(c in name for c in "/\\") or name.startswith("."):
            raise VtuError(f"name must be a plain file stem: got {name!r}")
        self.directory = Path(directory)
        self.name = name
        self.pvd = self.directory / f"{name}.pvd"
        self.entries: list[tuple[float, str, int]] = (
            read_pvd(self.pvd) if self.pvd.exists() else [])

    def next_path(self) -> Path:
        """Where the next snapshot goes (its folder is created)."""
        folder = self.directory / self.name
        folder.mkdir(parents=True, exist_ok=True)
        return folder / f"{self.name}_{len(self.entries):05d}.vtu"

    def add(self, time: float, path) -> Path:
        """Index the snapshot written at ``path`` at ``time`` (s); rewrites the .pvd."""
        time = float(time)
        if self.entries and not time > self.entries[-1][0]:
            raise VtuError(f"snapshot times must increase: {time!r} s after "
                           f"{self.entries[-1][0]!r} s")
        if not Path(path).exists():
            raise VtuError(f"snapshot {str(path)!r} does not exist: write it first")
        rel = Path(path).resolve().relative_to(self.directory.resolve()).as_posix()
        self.entries.append((time, rel, 0))
        return write_pvd(self.pvd, self.entries)

    def drop_after(self, time: float) -> None:
        """Forget (and delete) the snapshots later than ``time`` (s); rewrites the .pvd."""
        keep = [e for e in self.entries if e[0] <= float(time)]
        for _, rel, _ in self.entries[len(keep):]:
            (self.directory / rel).unlink(missing_ok=True)
        self.entries = keep
        write_pvd(self.pvd, self.entries)
