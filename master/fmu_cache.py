"""FMUs built on demand: ``aefmu run``/``ramp`` load the two FMUs from a cache folder,
built by :func:`master.build.build_fmus` when missing or stale.

The cache key hashes the configuration and every source file that goes into an FMU (the
cores, the adapters, the builder, pythonfmu's version), so editing any of them, or
changing the wing, builds afresh. The folder is ``$AEFMU_CACHE`` or
``~/.cache/aefmu/fmus``; each key gets its own sub-folder, which also keeps each FMU
extracted once (:func:`extracted`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import shutil
import tempfile
from pathlib import Path

from .config import Config

log = logging.getLogger(__name__)

_ROOT = Path(__file__).resolve().parent.parent
_SOURCES = ("fmus", "master/build.py", "master/models.py", "master/config.py")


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
    from .build import build_fmus

    folder = Path(root) if root is not None else cache_root()
    folder = folder / cache_key(config)
    paths = {m: folder / f"{m}.fmu" for m in ("shell_structure", "vlm_aero")}
    if all(p.is_file() for p in paths.values()):
        return paths
    log.info("building the FMUs for this configuration into %s", folder)
    return build_fmus(config, folder)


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
