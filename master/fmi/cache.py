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

Several processes may share the cache at once (two terminals, two users' ramps). The
rules that keep that safe:

- A build is made in a private folder ``.build-<key>-<pid>-<random>`` of the cache and
  renamed to ``<key>`` when complete, its manifest (:data:`MANIFEST`, the size and
  SHA-256 of each FMU) written last. Renaming a folder is atomic, and a folder is found
  only by its key, so no process ever sees a half-built entry under that name. Of two
  processes that build the same key at once, one rename wins. The loser removes its
  own build and uses the winner's. The two are byte-identical anyway: the build is
  deterministic.
- An entry counts only if its manifest matches its files (checked on every use), so a
  damaged entry, or one left by an older version without a manifest, is built again
  and replaced.
- A process that uses an entry holds a shared ``flock`` on the entry's folder until it
  exits. Pruning, or replacing a damaged entry, takes an exclusive lock without waiting
  and renames the entry to ``.trash-...`` before deleting it. So an entry in use by any
  process is never removed, however long the process has been running, and no process
  ever sees a half-deleted one. A user that locks a folder then checks that it is still
  the folder named by the key.
- Staging folders that crashed builds left behind are removed once unlocked and older
  than :data:`STAGING_MAX_AGE_S`; trash is removed at once.

On a file system without ``flock`` (some network mounts) builds stay safe but nothing is
pruned: an entry that cannot be locked is never removed.
"""

from __future__ import annotations

import dataclasses
import errno
import fcntl
import hashlib
import json
import logging
import math
import os
import re
import secrets
import shutil
import tempfile
import time
from pathlib import Path

from master.config import Config
from master.errors import ConfigError, FmuError
from master.files import FileFormatError, read_json, write_json

log = logging.getLogger(__name__)

_ROOT = Path(__file__).resolve().parents[2]
_SOURCES = ("fmus", "master/fmi/build.py", "master/models.py", "master/config.py")


#: days a build may go unused before a new build removes it (``$AEFMU_CACHE_DAYS``)
DEFAULT_KEEP_DAYS = 60.0
USED_MARKER = ".last_used"
#: written last into a build, the size and SHA-256 of each FMU; an entry counts only if it matches
MANIFEST = ".manifest.json"
MODEL_IDS = ("shell_structure", "vlm_aero")
#: a build's private folder left this long unlocked (its builder died) is removed by a prune
STAGING_MAX_AGE_S = 3600.0
_KEY_FOLDER = re.compile(r"[0-9a-f]{16}")
_STAGING_PREFIX = ".build-"
_TRASH_PREFIX = ".trash-"
_RENAME_ATTEMPTS = 20

#: entry folder -> descriptor holding a shared flock on it for this process's lifetime
_held: dict[Path, int] = {}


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


# ----------------------------------------------------------------------------- locks


def _lock(folder: Path, operation: int) -> int | None:
    """A descriptor of ``folder`` locked with ``fcntl.flock(operation)``, or None if the
    folder is gone or (with ``LOCK_NB``) locked by another process."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, operation)
    except OSError:                       # held elsewhere, or no flock on this file system
        os.close(fd)
        return None
    return fd


def _names(folder: Path, fd: int) -> bool:
    """Whether ``folder`` still names the folder that ``fd`` was opened on."""
    try:
        now, locked = os.stat(folder), os.fstat(fd)
    except OSError:
        return False
    return (now.st_dev, now.st_ino) == (locked.st_dev, locked.st_ino)


def _hold(folder: Path) -> bool:
    """Lock ``folder`` shared for this process's lifetime (pruning then passes it by);
    False if the folder is gone, or was just renamed away by a prune."""
    fd = _held.get(folder)
    if fd is not None and _names(folder, fd):
        return True
    _release(folder)
    fd = _lock(folder, fcntl.LOCK_SH)
    if fd is None:
        if not folder.is_dir():
            return False
        # a file system without flock: use the entry unlocked (a prune cannot lock it either)
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    if not _names(folder, fd):
        os.close(fd)
        return False
    _held[folder] = fd
    return True


def _release(folder: Path) -> None:
    fd = _held.pop(folder, None)
    if fd is not None:
        os.close(fd)


def _retire(folder: Path, still_wanted) -> bool:
    """Remove ``folder`` unless another process (or this one) holds a lock on it, or
    ``still_wanted(folder)`` says, under the exclusive lock, to keep it. The folder is
    renamed to ``.trash-...`` first, so no process finds it half-deleted."""
    fd = _lock(folder, fcntl.LOCK_EX | fcntl.LOCK_NB)
    if fd is None:
        return False
    try:
        if not _names(folder, fd) or still_wanted(folder):
            return False
        trash = folder.with_name(f"{_TRASH_PREFIX}{folder.name}-{os.getpid()}-"
                                 f"{secrets.token_hex(4)}")
        os.rename(folder, trash)
    except OSError:
        return False
    finally:
        os.close(fd)
    shutil.rmtree(trash, ignore_errors=True)
    return True


# ----------------------------------------------------------------------------- entries


def _fmu_paths(folder: Path) -> dict[str, Path]:
    return {m: folder / f"{m}.fmu" for m in MODEL_IDS}


def _digest(path: Path) -> dict:
    data = path.read_bytes()
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def write_manifest(folder: str | Path) -> None:
    """Record the size and SHA-256 of the FMUs in ``folder`` (the last write of a build)."""
    folder = Path(folder)
    write_json(folder / MANIFEST,
               {"files": {p.name: _digest(p) for p in _fmu_paths(folder).values()}})


def is_complete(folder: str | Path) -> bool:
    """Whether ``folder`` holds both FMUs exactly as its manifest records them."""
    folder = Path(folder)
    try:
        files = read_json(folder / MANIFEST)["files"]
        return all(files[p.name] == _digest(p) for p in _fmu_paths(folder).values())
    except (FileFormatError, OSError, KeyError, TypeError):
        return False


def _used_since(folder: Path) -> float:
    """When ``folder`` was last used (its marker, else its own time), epoch seconds."""
    marker = folder / USED_MARKER
    return (marker if marker.exists() else folder).stat().st_mtime


def _mark_used(folder: Path) -> None:
    try:
        (folder / USED_MARKER).touch()
    except OSError:                           # a read-only cache still serves its builds
        pass


def _use(folder: Path) -> dict[str, Path] | None:
    """The FMUs of a complete entry, now held and marked used; None if there is none."""
    if not _hold(folder):
        return None
    if not is_complete(folder):
        _release(folder)
        return None
    _mark_used(folder)
    return _fmu_paths(folder)


def prune(root: str | Path, days: float, keep: str | None = None) -> list[Path]:
    """Remove the build folders of ``root`` (16 hex digits each) unused for more than
    ``days`` days (by their ``.last_used`` marker, else the folder's own time), except
    ``keep`` and any that a process is using (see the module docstring); returns the
    removed folders. ``days`` 0 removes no build. Also removes what crashed builds left
    behind (their private folders, once unlocked and older than
    :data:`STAGING_MAX_AGE_S`, and trash)."""
    root = Path(root)
    now = time.time()
    cutoff = now - days * 86400.0
    removed = []
    for folder in sorted(root.iterdir()) if root.is_dir() else []:
        if folder.name.startswith(_TRASH_PREFIX):
            shutil.rmtree(folder, ignore_errors=True)
        elif folder.name.startswith(_STAGING_PREFIX):
            _retire(folder, lambda f: f.stat().st_mtime > now - STAGING_MAX_AGE_S)
        elif (days > 0.0 and folder.name != keep and _KEY_FOLDER.fullmatch(folder.name)
              and folder.is_dir()):
            try:
                stale = _used_since(folder) < cutoff
            except OSError:                   # removed meanwhile by another process
                continue
            if stale and _retire(folder, lambda f: _used_since(f) >= cutoff):
                removed.append(folder)
    if removed:
        log.info("removed %d FMU build(s) from %s unused for more than %g days",
                 len(removed), root, days)
    return removed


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


def _staging_folder(base: Path, key: str) -> Path:
    """A new private folder in the cache for one build (the usual permissions, unlike
    ``mkdtemp``'s 0700, so a shared cache stays readable)."""
    try:
        base.mkdir(parents=True, exist_ok=True)
        while True:
            staging = base / f"{_STAGING_PREFIX}{key}-{os.getpid()}-{secrets.token_hex(4)}"
            try:
                staging.mkdir()
                return staging
            except FileExistsError:
                continue
    except OSError as err:
        raise ConfigError(f"FMU cache folder {str(base)!r} cannot be written: "
                          f"{err.strerror or err}; set $AEFMU_CACHE to a writable "
                          f"folder") from None


def _build_entry(config: Config, base: Path, folder: Path) -> dict[str, Path]:
    """Build into a private folder, then rename it to ``folder``; if another process got
    there first with a complete build, use that one instead."""
    from master.fmi.build import build_fmus

    staging = _staging_folder(base, folder.name)
    try:
        if not _hold(staging):
            raise FmuError(f"FMU build folder {staging} vanished while building")
        build_fmus(config, staging)
        write_manifest(staging)
        _mark_used(staging)
    except BaseException:
        _release(staging)
        shutil.rmtree(staging, ignore_errors=True)
        raise
    try:
        for _ in range(_RENAME_ATTEMPTS):
            try:
                os.rename(staging, folder)
            except OSError as err:
                if err.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise FmuError(f"cannot move the new FMU build {staging} to {folder}: "
                                   f"{err.strerror or err}") from None
            else:
                _release(folder)
                _held[folder] = _held.pop(staging)      # the lock moves with the folder
                return _fmu_paths(folder)
            theirs = _use(folder)
            if theirs is not None:
                log.info("another process built %s first; using its build", folder)
                return theirs
            # what is there is damaged or was left by an older version: replace it, unless
            # it is being replaced or removed already (then try again)
            if not _retire(folder, is_complete):
                time.sleep(0.05)
        raise FmuError(f"cannot move the new FMU build {staging} to {folder}: that folder "
                       f"stays incomplete and locked by another process")
    finally:
        if staging in _held:
            _release(staging)
            shutil.rmtree(staging, ignore_errors=True)


def cached_fmus(config: Config, root: str | Path | None = None) -> dict[str, Path]:
    """Paths of ``shell_structure.fmu`` and ``vlm_aero.fmu`` for ``config``, building
    them first if the cache has no complete build for this configuration and code. Safe
    with other processes using, building and pruning the same cache at once."""
    days = keep_days()
    base = Path(root) if root is not None else cache_root()
    folder = base / cache_key(config)
    paths = _use(folder)
    if paths is not None:
        return paths
    log.info("building the FMUs for this configuration into %s", folder)
    paths = _build_entry(config, base, folder)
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
