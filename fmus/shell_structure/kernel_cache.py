"""Where numba keeps this core's compiled kernels: a folder named by the core's content.

numba caches a ``cache=True`` function next to its source file (``__pycache__``) or in a
folder derived from the source file's *path*. An FMU host extracts the FMU into a new
temporary folder on every run (fmpy's ``simulate_fmu`` does), so both places are new each
time and every run compiled the kernels again (about 8 s). :class:`CoreCacheLocator`
puts the kernels of the files of this package in ``<root>/shell-core-<digest>`` instead,
the digest a hash of the package's import name and of every module of the package: the
same core code finds its kernels wherever it was extracted, and any change of the code (a
kernel, or a global it freezes) or of the name it is imported under gives a new folder. numba's own index key (its version, the Python version, the CPU)
still decides whether a cached kernel is loaded.

``<root>`` is numba's ``NUMBA_CACHE_DIR`` where set, else ``$XDG_CACHE_HOME/aefmu/numba``
or ``~/.cache/aefmu/numba``. Where that folder cannot be written the locator steps aside
and numba falls back to its own locators (as before). The locator is registered in numba
once per core module (:func:`install`), and it only answers for this package's files.

:func:`install` also marks this core's folder as used (``.last_used``) and removes the
``shell-core-*`` folders beside it unused for ``$AEFMU_CACHE_DAYS`` days (default 60;
0 keeps them all; a value that is not a number >= 0 keeps them too, and the master,
which reads the same variable, reports it).
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import time
from pathlib import Path

try:                                   # optional: the compiled loops of this core
    import numba
except ImportError:                    # pragma: no cover - depends on the environment
    numba = None

try:
    from numba.core import caching as _caching
    # the list of locator classes numba tries in turn: CacheImpl's in recent numba (0.68),
    # _CacheImpl's in older ones; a numba without either keeps its own locators only
    _IMPL = getattr(_caching, "CacheImpl", None) or _caching._CacheImpl
    _caching._CacheLocator, _IMPL._locator_classes            # noqa: B018 - both needed
except (ImportError, AttributeError):  # pragma: no cover - depends on the environment
    _caching = None

CORE_DIR = Path(__file__).resolve().parent
KEEP_DAYS = 60.0
_digest: str | None = None
_marked = False


def core_digest() -> str:
    """16 hex digits of the SHA-256 of this package's import name and its modules (names
    and bytes). The import name counts because a cached kernel refers to its module by
    name: loaded under another one (an FMU whose bundled modules carry another tag, the
    same core code) it fails to load that module."""
    global _digest
    if _digest is None:
        h = hashlib.sha256((__package__ or "").encode() + b"\0")
        for f in sorted(CORE_DIR.glob("*.py")):
            h.update(f.name.encode() + b"\0" + f.read_bytes())
        _digest = h.hexdigest()[:16]
    return _digest


def cache_folder() -> Path:
    """The folder of this core's compiled kernels (see the module docstring)."""
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        base = Path(root)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = (Path(xdg) if xdg else Path.home() / ".cache") / "aefmu" / "numba"
    return base / f"shell-core-{core_digest()}"


if _caching is not None:
    class CoreCacheLocator(_caching._CacheLocator):
        """numba cache locator of the functions defined in this package's files."""

        def __init__(self, py_func, py_file):
            self._lineno = py_func.__code__.co_firstlineno
            self._path = str(cache_folder())

        def get_cache_path(self):
            return self._path

        def get_source_stamp(self):
            # the folder is already the core's content; the stamp repeats it so that an
            # index written by another core (a hash collision of 64 bits) is not trusted
            return core_digest()

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            try:
                if Path(py_file).resolve().parent != CORE_DIR:
                    return None
                locator = cls(py_func, py_file)
                locator.ensure_cache_path()
            except OSError:                    # no writable cache folder: numba's own
                return None
            return locator
else:                                  # pragma: no cover - depends on the environment
    CoreCacheLocator = None


def install() -> None:
    """Register :class:`CoreCacheLocator` first among numba's locators (idempotent), and
    mark and prune the kernel folders once per process (:func:`mark_and_prune`)."""
    if CoreCacheLocator is None:
        return
    classes = _IMPL._locator_classes
    if CoreCacheLocator not in classes:
        classes.insert(0, CoreCacheLocator)
    global _marked
    if not _marked:
        _marked = True
        mark_and_prune()


def mark_and_prune(now: float | None = None) -> list[Path]:
    """Touch ``.last_used`` in this core's kernel folder and remove the other
    ``shell-core-*`` folders beside it last used more than ``$AEFMU_CACHE_DAYS`` days
    before ``now`` (default: the time); returns the removed folders. Never raises: an
    unwritable cache is left as it is."""
    folder = cache_folder()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / ".last_used").touch()
    except OSError:
        return []
    raw = os.environ.get("AEFMU_CACHE_DAYS", "").strip()
    try:
        days = float(raw) if raw else KEEP_DAYS
    except ValueError:
        return []
    if not (math.isfinite(days) and days > 0.0):
        return []
    cutoff = (time.time() if now is None else now) - days * 86400.0
    removed = []
    for other in folder.parent.glob("shell-core-*"):
        marker = other / ".last_used"
        try:
            used = (marker if marker.exists() else other).stat().st_mtime
        except OSError:
            continue
        stale = other != folder and used < cutoff
        if stale and other.is_dir():
            shutil.rmtree(other, ignore_errors=True)
            removed.append(other)
    return removed


def compile_loop(function):
    """numba's njit of ``function`` (numba must be installed), cached on disk: in the
    core's kernel folder, else where numba finds a place for it."""
    install()
    try:
        return numba.njit(cache=True)(function)
    except RuntimeError:             # no cache location (e.g. a read-only install)
        return numba.njit(function)
