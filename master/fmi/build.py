"""Deterministic build of the two FMUs, ``shell_structure.fmu`` and ``vlm_aero.fmu``.

Each FMU is assembled here rather than with ``pythonfmu build`` because that builder stamps
a random GUID, the build time and file modification times into the archive. Layout of an
FMU (``<id>`` = ``shell`` or ``vlm``)::

    modelDescription.xml                 pythonfmu XML + InitialUnknowns, units, fixed GUID
    binaries/linux64/<model id>.so       pythonfmu's FMI export library (also win64)
    resources/slavemodule.txt            name of the slave module for pythonfmu's loader
    resources/aefmu_<id>_<tag>_slave.py  the adapter (fmus/<core>/fmu_slave.py)
    resources/aefmu_<id>_<tag>_fmi/      the fmus/fmi_common package under a unique name
    resources/aefmu_<id>_<tag>_core/     the physics core package (relative imports only)
    resources/aefmu_<id>_build.json      mesh / interface nodes and parameter defaults
    resources/pythonfmu/                 pythonfmu's Python part (as pythonfmu bundles it)

Every bundled module has a per-FMU name because pythonfmu imports them by file name into
one interpreter per process (docs/third_party_fmu.md); ``<tag>`` is a hash of the bundled
code, so FMUs built from different code never share a module either. The zip entries are sorted, carry a
fixed timestamp and mode, and the GUID is a hash of the contents, so the same sources and
configuration give byte-identical FMUs.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import importlib.util
import json
import logging
import math
import os
import secrets
import shutil
import struct
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import Mapping
from xml.dom.minidom import parseString
from xml.etree.ElementTree import tostring

import numpy as np

from fmus.shell_structure.mesh import MAX_NODES, SLOW_NODES, memory_estimate

from master import models
from master.config import Config, read_text
from master.errors import ConfigError, FmuError

log = logging.getLogger(__name__)

REPO_FMUS = Path(__file__).resolve().parents[2] / "fmus"
ZIP_DATE = (1980, 1, 1, 0, 0, 0)

#: per FMU: model identifier -> (short id, source package folder under fmus/)
FMUS = {
    "shell_structure": ("shell", "shell_structure"),
    "vlm_aero": ("vlm", "vlm_aero"),
}


# ----------------------------------------------------------------------------- inputs

#: An interface CSV of MAX_NODES nodes is well under 1 MB; a larger file is not one.
MAX_CSV_BYTES = 10_000_000


def read_interface_nodes(path: str | Path) -> np.ndarray:
    """Read a structural node cloud for the aero FMU: ``(n, 2)`` x, y in metres.

    Format: one node per line, ``x, y`` (comma, semicolon or whitespace separated; an
    optional third column z is ignored). Blank lines and lines starting with ``#`` are
    skipped; one header line naming the columns (e.g. ``x,y``) is allowed. Errors name
    the file and line.
    """
    path = Path(path)
    text = read_text(path, "interface nodes", MAX_CSV_BYTES)
    points, lines = [], []
    header_seen = False
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f for f in next(csv.reader([line.replace(";", ",")]))]
        if len(fields) == 1:
            fields = line.split()
        fields = [f.strip() for f in fields if f.strip() != ""]
        try:
            values = [float(f) for f in fields]
        except ValueError:
            if not points and not header_seen and {f.lower() for f in fields[:2]} == {"x", "y"}:
                header_seen = True
                continue
            raise ConfigError(f"{path} line {number}: expected numbers x, y; got "
                              f"{raw.strip()!r}") from None
        if len(values) not in (2, 3):
            raise ConfigError(f"{path} line {number}: expected 2 columns (x, y) or 3 "
                              f"(x, y, z), got {len(values)}: {raw.strip()!r}")
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"{path} line {number}: coordinates must be finite: "
                              f"{raw.strip()!r}")
        points.append(values[:2])
        lines.append(number)
    if len(points) < 3:
        raise ConfigError(f"{path}: needs at least 3 interface nodes, found {len(points)}")
    xy = np.asarray(points, dtype=float)
    _, first, inverse, counts = np.unique(xy, axis=0, return_index=True,
                                          return_inverse=True, return_counts=True)
    if (counts > 1).any():
        dup = int(np.flatnonzero(counts[inverse.ravel()] > 1)[1])
        orig = int(first[inverse.ravel()[dup]])
        raise ConfigError(f"{path} line {lines[dup]}: node ({xy[dup, 0]}, {xy[dup, 1]}) "
                          f"repeats line {lines[orig]}")
    centred = xy - xy.mean(axis=0)
    if np.linalg.matrix_rank(centred, tol=1e-9 * max(np.abs(centred).max(), 1e-300)) < 2:
        raise ConfigError(f"{path}: the interface nodes are collinear; the spline transfer "
                          f"needs a planar cloud")
    return xy


# ----------------------------------------------------------------------------- staging


def _shell_build_data(config: Config) -> dict:
    """What the shell FMU reads from its build file: mesh arguments, nodes, tip node and
    parameter start values (all mapped from the config by :mod:`master.models`)."""
    # the project's mesh module is the same file the FMU bundles in aefmu_shell_<tag>_core
    mesh = models.shell_mesh(config)
    if mesh.n_nodes > SLOW_NODES:
        log.warning("shell mesh of %d nodes (%d dofs, about %.1f GB at run time): the "
                    "shell FMU's steps will be slow", mesh.n_nodes, 6 * mesh.n_nodes,
                    memory_estimate(mesh.n_nodes) / 1e9)
    return {
        "mesh": models.mesh_arguments(config),
        "nodes": np.asarray(mesh.nodes, float).tolist(),
        "tip_node": int(np.asarray(mesh.node_sets["tip"]).ravel()[0]),
        "defaults": models.shell_parameters(config),
    }


def _aero_build_data(config: Config, interface_xy: np.ndarray | None) -> dict:
    """What the aero FMU reads from its build file: wing, lattice size and step, interface
    nodes (the shell mesh's, or ``interface_xy`` (n, 2) m from a CSV), parameter starts.

    What the FMU would refuse when it initialises (nodes far outside the planform, a
    degenerate transfer) is refused now, naming the node source, instead of failing in
    the user's FMI host (see :func:`_check_aero_interface`).
    """
    elements = None
    if interface_xy is None:
        mesh = models.shell_mesh(config)
        interface_xy = np.asarray(mesh.nodes, float)[:, :2]
        # the shell's own elements make the pressure transfer conserve force on the
        # shell's tributary areas (without them, the node cloud's triangulation is used)
        elements = np.asarray(mesh.elements, int)
        source = "shell mesh"
    else:
        source = "interface-nodes CSV"
    _check_aero_interface(config, interface_xy, elements, source)
    lattice = models.lattice_arguments(config)
    return {
        "wing": {"root_chord": lattice["root_chord"], "span": lattice["span"]},
        "lattice": {"n_chord": lattice["n_chord"], "n_span": lattice["n_span"],
                    "dt": config.aero.dt},
        "nodes": np.asarray(interface_xy, float).tolist(),
        "elements": None if elements is None else elements.tolist(),
        "nodes_source": source,
        "defaults": models.aero_parameters(config),
    }


#: The aero FMU's planform criterion (fmus/vlm_aero/transfer.py, Interface defaults): a
#: structural node more than this fraction of the root chord outside the planform is
#: refused. tests/test_fmu_build.py checks that the build and the FMU agree.
MAX_OUTSIDE_FRACTION = 0.05


def _check_aero_interface(config: Config, nodes_xy: np.ndarray, elements, source: str) -> None:
    """Refuse now what the aero FMU would refuse when it initialises.

    Always: interface nodes far outside the planform (the FMU's criterion, on the
    configured lattice). Up to ``SLOW_NODES`` nodes the FMU's whole interface set-up is run
    as well, so every refusal of the transfer (a node on no triangle of the wing, a
    degenerate cloud) is caught; above it that set-up takes minutes (measured: 25 s at 2278
    nodes, 6 min at 5151) and the build says so instead of running it.
    """
    from scipy.spatial import QhullError

    from fmus.vlm_aero import VlmError
    from fmus.vlm_aero.transfer import distance_outside_polygon

    a = config.aero
    where = (f"aero FMU interface ({source}, {len(nodes_xy)} nodes, "
             f"{a.n_chord} x {a.n_span} lattice)")
    log.info("checking the %s", where)
    if len(nodes_xy) > MAX_NODES:
        raise ConfigError(f"{where}: more than {MAX_NODES} nodes, the limit of the "
                          f"transfer's dense spline")
    try:
        vl = models.vortex_lattice(config)
        lattice = vl.lattice
        far = MAX_OUTSIDE_FRACTION * lattice.reference_chord
        gap = distance_outside_polygon(np.asarray(nodes_xy, float), lattice.outline)
        worst = int(gap.argmax())
        if gap[worst] > far:
            raise ConfigError(
                f"{where}: {np.count_nonzero(gap > far)} structural node(s) lie more than "
                f"{far:.3g} m outside the wing planform (node {worst} at "
                f"{np.asarray(nodes_xy)[worst]} is {gap[worst]:.3g} m outside): wrong units "
                f"or wrong wing?")
        if len(nodes_xy) > SLOW_NODES:
            log.warning("%s: the aero FMU builds the transfer for %d nodes when it "
                        "initialises, which takes minutes at this size; only the planform "
                        "check was run now", where, len(nodes_xy))
            return
        models.interface_for_nodes(vl, nodes_xy, elements)
    except (VlmError, QhullError) as err:
        first_line = str(err).strip().splitlines()[0]
        raise ConfigError(f"{where}: {first_line}") from None


def _prepare_out_dir(out_dir: Path, created: list[Path] | None = None) -> Path:
    """Create the output folder (parents too) or say in one line why it cannot be;
    the folders it creates are appended to ``created``, outermost first."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"output folder {str(out_dir)!r} exists and is not a folder; "
                          f"choose another --out")
    missing = [p for p in (out_dir, *out_dir.parents) if not p.exists()]
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        if created is not None:
            created.extend(reversed(missing))
        probe = tempfile.NamedTemporaryFile(dir=out_dir, prefix=".aefmu_probe_")
        probe.close()
    except OSError as err:
        raise ConfigError(f"output folder {str(out_dir)!r} cannot be written: "
                          f"{err.strerror or err}; choose another --out") from None
    return out_dir


# ----------------------------------------------------------------------------- binary fix

# pythonfmu 0.7.0's linux64 export library has two memory-safety bugs that this build
# fixes in the copy it ships (see fix_pythonfmu_binary and docs/third_party_fmu.md).
# Each patch: (symbol, offset in the function, the exact bytes expected there, new bytes).
_PATCHES = (
    # onLibraryUnload: "endbr64; jmp finalizePythonInterpreter@plt" -> "endbr64; ret"
    (b"_ZN12_GLOBAL__N_115onLibraryUnloadEv", 0,
     bytes.fromhex("f30f1efae9"), bytes.fromhex("f30f1efac3")),
    # handle_py_exception: jump over the three Py_XDECREFs of pClass_, pInstance_,
    # pMessages_ (an inlined cleanPyObject) to the PyErr_Fetch that follows them
    (b"_ZNK15PySlaveInstance19handle_py_exceptionERKNSt7__cxx1112basic_stringIcSt11char_"
     b"traitsIcESaIcEEE16PyGILState_STATE", 0x9c,
     bytes.fromhex("498b7d684885ff74118b0785c0780b83e80189070f8402040000498b7d704885ff7411"
                   "8b0785c0780b83e80189070f84f8030000498b7d784885ff74118b0785c0780b83e8"
                   "0189070f84ee030000"),
     bytes.fromhex("eb4c")),
)


def _elf_symbols(image: bytes) -> dict[bytes, int]:
    """File offsets of the functions in a little-endian ELF64 ``.symtab``."""
    if image[:4] != b"\x7fELF" or image[4] != 2 or image[5] != 1:
        return {}
    shoff, = struct.unpack_from("<Q", image, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", image, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", image, shoff + i * shentsize)
                for i in range(shnum)]
    wanted = {patch[0] for patch in _PATCHES}
    found: dict[bytes, int] = {}
    for sh in sections:
        if sh[1] != 2:                                    # SHT_SYMTAB
            continue
        strtab, offset, size, entsize = sections[sh[6]][4], sh[4], sh[5], sh[9]
        for k in range(size // entsize):
            st_name, _info, _other, shndx, value, _size = struct.unpack_from(
                "<IBBHQQ", image, offset + k * entsize)
            name = image[strtab + st_name:image.index(b"\0", strtab + st_name)]
            if name in wanted and 0 < shndx < shnum:
                section = sections[shndx]
                found[name] = value - section[3] + section[4]
    return found


def fix_pythonfmu_binary(image: bytes) -> bytes:
    """Fix two memory-safety bugs of pythonfmu 0.7.0's linux64 FMI library.

    1. Use-after-free at exit (the libgfortran abort of C hosts). The library keeps its
       interpreter in a global ``std::shared_ptr<PyState>``; the C++ runtime destroys it
       in exit()'s ``__cxa_atexit`` phase (finalizing Python once, correctly), and then
       the library's ELF destructor ``onLibraryUnload`` assigns ``nullptr`` to the dead
       object, releasing its freed control block again. That decrement lands in a free
       heap chunk and corrupts glibc's free lists; the next ``free`` that walks them -
       numpy's libgfortran ``close_units`` in ``_dl_fini`` - aborts. The library has
       STB_GNU_UNIQUE symbols, so it is never unloaded before exit and the hook has no
       other job on Linux: it becomes ``ret``.
    2. Double release after a Python exception. ``handle_py_exception`` releases the
       slave class, instance and log list without clearing the pointers, so every later
       call on the instance uses freed objects and ``fmi2FreeInstance`` releases them a
       second time (a crash in a later garbage collection). The patch skips those three
       releases; the FMI call still fails with the logged Python error, and the instance
       stays valid (freed once, by ``fmi2FreeInstance``).

    A patch is applied only where the exact expected bytes are found, so another binary
    is returned unchanged (and the FMU tests that exercise these paths would fail).
    """
    offsets = _elf_symbols(image)
    patched = bytearray(image)
    for symbol, delta, expected, replacement in _PATCHES:
        if symbol not in offsets:
            continue
        at = offsets[symbol] + delta
        if bytes(patched[at:at + len(expected)]) == expected:
            patched[at:at + len(replacement)] = replacement
    return bytes(patched)


def _copy_package(src: Path, dest: Path) -> None:
    if not (src / "__init__.py").is_file():
        raise FmuError(f"core package {src} has no __init__.py")
    shutil.copytree(src, dest, ignore=shutil.ignore_patterns(
        "__pycache__", "*.pyc", "fmu_slave.py", "*.fmu"))


def _stage(model_id: str, build_data: dict, stage: Path, core_dir: Path) -> str:
    """Write the resources of one FMU into ``stage``; return the slave module name.

    The bundled modules are named ``aefmu_<id>_<code tag>_{slave,fmi,core}`` (``fmi``
    and ``core`` are packages, copied as folders without ``__pycache__``), the tag a
    hash of every file of the code they contain: two FMUs whose code differs (another
    version, a stand-in core) never share a module in one interpreter, while instances
    of FMUs with the same code do. The GUID hashes the code and the build data.
    """
    short, package = FMUS[model_id]
    code = tempfile.mkdtemp(dir=stage.parent, prefix="code_")
    code = Path(code)
    shutil.copyfile(REPO_FMUS / package / "fmu_slave.py", code / "slave.py")
    shutil.copytree(REPO_FMUS / "fmi_common", code / "fmi",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    _copy_package(core_dir, code / "core")
    import pythonfmu
    (code / "pythonfmu").mkdir()
    for f in sorted(Path(pythonfmu.__file__).parent.glob("*.py")):
        shutil.copyfile(f, code / "pythonfmu" / f.name)
    code_digest = hashlib.sha256()
    for f in sorted(p for p in code.rglob("*") if p.is_file()):
        code_digest.update(f.relative_to(code).as_posix().encode() + b"\0")
        code_digest.update(f.read_bytes())
    prefix = f"aefmu_{short}_{code_digest.hexdigest()[:10]}"
    slave_module = f"{prefix}_slave"
    shutil.move(code / "slave.py", stage / f"{slave_module}.py")
    shutil.move(code / "fmi", stage / f"{prefix}_fmi")
    shutil.move(code / "core", stage / f"{prefix}_core")
    shutil.move(code / "pythonfmu", stage / "pythonfmu")
    code.rmdir()
    (stage / "slavemodule.txt").write_text(slave_module)
    digest = hashlib.sha256(code_digest.digest())
    digest.update(json.dumps(build_data, sort_keys=True).encode())
    guid = str(uuid.UUID(bytes=digest.digest()[:16], version=4))
    build_data = dict(build_data, guid=guid)
    (stage / f"aefmu_{short}_build.json").write_text(json.dumps(build_data, sort_keys=True,
                                                                indent=1))
    return slave_module


def _model_description(stage: Path, slave_module: str) -> bytes:
    """Instantiate the staged slave (cheap ``__init__``) and render its XML."""
    prefix = slave_module[:-len("slave")]

    def purge():
        for name in [m for m in sys.modules if m.startswith(prefix)]:
            del sys.modules[name]

    purge()
    sys.path.insert(0, str(stage))
    try:
        spec = importlib.util.spec_from_file_location(slave_module, stage / f"{slave_module}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        from pythonfmu import Fmi2Slave
        classes = [c for c in vars(module).values()
                   if isinstance(c, type) and issubclass(c, Fmi2Slave) and c is not Fmi2Slave]
        if len(classes) != 1:
            raise FmuError(f"{slave_module}: expected one Fmi2Slave subclass, found "
                           f"{[c.__name__ for c in classes]}")
        instance = classes[0](instance_name="build", resources=str(stage))
        xml = instance.to_xml({"canGetAndSetFMUstate": True, "canSerializeFMUstate": True,
                               "canHandleVariableCommunicationStepSize": True,
                               "needsExecutionTool": True})
    finally:
        sys.path.remove(str(stage))
        purge()
    return parseString(tostring(xml, "UTF-8")).toprettyxml(encoding="UTF-8")


def _write_zip(fmu_path: Path, entries: Mapping[str, bytes]) -> None:
    """Write the archive under a temporary name of this writer's own, then rename it over
    ``fmu_path``: two processes building into one folder at once (two ``aefmu build
    --out`` of the same folder) each write their own file, and the last rename wins with
    a complete FMU (a shared ``.part`` name let one rename take the other's file away)."""
    tmp = fmu_path.with_name(f".{fmu_path.name}.{os.getpid()}-{secrets.token_hex(4)}.part")
    try:
        with open(tmp, "xb") as fh, zipfile.ZipFile(fh, "w") as zf:
            for name in sorted(entries):
                info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                info.create_system = 3
                zf.writestr(info, entries[name])
        tmp.replace(fmu_path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def build_fmu(model_id: str, build_data: dict, out_dir: Path,
              core_dir: Path | None = None) -> Path:
    """Build one FMU from the data its adapter reads; returns the ``.fmu`` path."""
    short, package = FMUS[model_id]
    core_dir = Path(core_dir) if core_dir is not None else REPO_FMUS / package
    import pythonfmu
    binaries = Path(pythonfmu.__file__).parent / "resources" / "binaries"
    with tempfile.TemporaryDirectory(prefix=f"aefmu_{short}_") as tmp:
        stage = Path(tmp) / "resources"
        stage.mkdir()
        slave_module = _stage(model_id, build_data, stage, core_dir)
        xml = _model_description(stage, slave_module)
        entries = {"modelDescription.xml": xml}
        for f in sorted(p for p in stage.rglob("*") if p.is_file()):
            entries[f"resources/{f.relative_to(stage).as_posix()}"] = f.read_bytes()
        for lib in sorted(binaries.rglob("*")):
            if lib.suffix in (".so", ".dll", ".dylib"):
                platform = lib.parent.name
                image = lib.read_bytes()
                if platform == "linux64":
                    image = fix_pythonfmu_binary(image)
                entries[f"binaries/{platform}/{model_id}{lib.suffix}"] = image
    fmu_path = _prepare_out_dir(Path(out_dir)) / f"{model_id}.fmu"
    try:
        _write_zip(fmu_path, entries)
    except OSError as err:
        raise FmuError(f"cannot write {fmu_path}: {err.strerror or err}") from None
    log.info("wrote %s (%.1f MB)", fmu_path, fmu_path.stat().st_size / 1e6)
    return fmu_path


def build_fmus(config: Config, out_dir: str | Path, interface_nodes_csv: str | Path | None = None,
               *, core_dirs: Mapping[str, Path] | None = None) -> dict[str, Path]:
    """Build ``shell_structure.fmu`` and ``vlm_aero.fmu`` into ``out_dir`` from one config.

    Both FMUs use the same wing configuration, so by default the aero FMU's interface
    nodes are exactly the shell mesh nodes. ``interface_nodes_csv`` builds the aero FMU
    for another node cloud (see :func:`read_interface_nodes`). ``core_dirs`` maps a model
    identifier to a replacement core package (tests use small stand-ins).

    Everything the FMUs would refuse later is refused first, before any FMU is written:
    raises :class:`ConfigError` for an output folder that cannot be written, a bad CSV or
    interface nodes the aero FMU would reject (and removes the folders it created for
    ``out_dir``), and :class:`FmuError` if assembly fails.
    """
    created: list[Path] = []
    out_dir = _prepare_out_dir(Path(out_dir), created)
    core_dirs = dict(core_dirs or {})
    try:
        interface_xy = read_interface_nodes(interface_nodes_csv) if interface_nodes_csv else None
        log.info("preparing the build data")
        data = {"shell_structure": _shell_build_data(config),
                "vlm_aero": _aero_build_data(config, interface_xy)}
    except BaseException:
        for folder in reversed(created):          # a refused build leaves no folder behind
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    paths = {}
    for model_id in FMUS:
        log.info("building %s.fmu", model_id)
        paths[model_id] = build_fmu(model_id, data[model_id], out_dir, core_dirs.get(model_id))
    return paths
