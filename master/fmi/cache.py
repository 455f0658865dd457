"""FMUs built on demand: ``aefmu run``/``ramp`` load the two FMUs from a cache folder,
built by :func:`master.fmi.build.build_fmus` when missing or stale.

The cache key hashes the configuration and every source file that goes into an FMU (the
cores, the adapters, the builder, pythonfmu's version), so editing any of them, or
changing the wing, builds afresh. The folder is ``$AEFMU_CACHE`` or
``~/.cache/aefmu/fmus``; each key gets its own sub-folder, which also keeps each FMU
extracted once (:func:`extracted`).

Each use of a build marks its folder (``.last_used``), and every new build removes the
builds that have gone unused for ``$AEFMU_CACHE_DAYS`` days (default
:data:`DEFAULT_KEEP_DAYS`; 0 keeps every build): each edit of the code or each wing
variant (a convergence study makes some thirty) leaves a build of about 2 MB behind.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import re
import shutil
import tempfile
import time
from pathlib import Path

from master.config import Config
from master.errors import ConfigError

log = logging.getLogger(__name__)

_ROOT = Path(__file__).resolve().parents[2]
_SOURCES = ("fmus", "master/fmi/build.py", "master/models.py", "master/config.py")


#: days a build may go unused before a new build removes it (``$AEFMU_CACHE_DAYS``)
DEFAULT_KEEP_DAYS = 60.0
USED_MARKER = ".last_used"
_KEY_FOLDER = re.compile(r"[0-9a-f]{16}")


def keep_days() -> float:
    """``$AEFMU_CACHE_DAYS`` as a number of days (0: keep every build); ConfigError
    unless it is a finite number >= 0."""
    raw = os.environ.get("AEFMU_CACHE_DAYS", "").strip()
    if not raw:
        return DEFAULT_KEEP_DAYS
    try:
        days = float(raw)
    except ValueError:
        days = math.nan
    if not (math.isfinite(days) and days >= 0.0):
        raise ConfigError(f"AEFMU_CACHE_DAYS = {raw!r}: must be a number of days >= 0 "
                          f"(0 keeps every cached FMU build)")
    return days


def prune(root: str | Path, days: float, keep: str | None = None) -> list[Path]:
    """Remove the build folders of ``root`` (16 hex digits each) unused for more than
    ``days`` days (by their ``.last_used`` marker, else the folder's own time), except
    ``keep``; returns the removed folders. ``days`` 0 removes nothing."""
    if days <= 0.0:
        return []
    root = Path(root)
    cutoff = time.time() - days * 86400.0
    removed = []
    for folder in sorted(root.iterdir()) if root.is_dir() else []:
        if folder.name == keep or not (folder.is_dir() and _KEY_FOLDER.fullmatch(folder.name)):
            continue
        marker = folder / USED_MARKER
        try:
            used = (marker if marker.exists() else folder).stat().st_mtime
        except OSError:                       # removed meanwhile by another process
            continue
        if used < cutoff:
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    if removed:
        log.info("removed %d FMU build(s) from %s unused for more than %g days",
                 len(removed), root, days)
    return removed


def _mark_used(folder: Path) -> None:
    try:
        (folder / USED_MARKER).touch()
    except OSError:                           # a read-only cache still serves its builds
        pass


def cache_root() -> Path:
    env = os.environ.get("AEFMU_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "aefmu" / "fmus"


def cache_key(config: Config) -> str:
    import pythonfmu
    digest = hashlib.sha256()
    digest.update(json.dumps(dataclasses.asdict(config), sort_keys=True).encode())
    digest.update(pythonfmu.__version__.encode())
    for source in _SOURCES:
        path = _ROOT / source
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        for f in files:
            digest.update(f.relative_to(_ROOT).as_posix().encode() + b"\0")
            digest.update(f.read_bytes())
    return digest.hexdigest()[:16]


def cached_fmus(config: Config, root: str | Path | None = None) -> dict[str, Path]:
    """Paths of ``shell_structure.fmu`` and ``vlm_aero.fmu`` for ``config``, building
    them first if the cache has none for this configuration and code."""
    from master.fmi.build import build_fmus

    days = keep_days()
    base = Path(root) if root is not None else cache_root()
    folder = base / cache_key(config)
    paths = {m: folder / f"{m}.fmu" for m in ("shell_structure", "vlm_aero")}
    if all(p.is_file() for p in paths.values()):
        _mark_used(folder)
        return paths
    log.info("building the FMUs for this configuration into %s", folder)
    paths = build_fmus(config, folder)
    _mark_used(folder)
    prune(base, days, keep=folder.name)
    return paths


def extracted(fmu: str | Path) -> Path:
    """The folder ``<fmu>.unzipped`` beside a cached FMU, extracted from it once.

    Every run of a cached build then loads the same files and skips the unzipping (the
    shell's compiled kernels persist anyway, by the core's content:
    ``fmus/shell_structure/kernel_cache.py``). The extraction goes to a temporary
    folder first and is renamed into place, so a folder that exists is complete; of two
    processes extracting at once, one rename wins and the other's copy is removed.
    """
    from fmpy import extract

    fmu = Path(fmu)
    target = fmu.with_name(fmu.name + ".unzipped")
    if target.is_dir():
        return target
    staging = Path(tempfile.mkdtemp(prefix=f".{fmu.stem}_", dir=fmu.parent))
    extract(str(fmu), str(staging))
    try:
        os.rename(staging, target)
    except OSError:                       # another process put its copy there first
        shutil.rmtree(staging, ignore_errors=True)
        if not target.is_dir():
            raise
    return target
