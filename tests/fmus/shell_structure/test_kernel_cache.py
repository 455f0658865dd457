"""The shell core's compiled kernels are cached by the core's content, not by its path.

An FMU host extracts the FMU to a new folder on each run; the kernels compiled by one
extraction must be loaded, not compiled again, by the next one, and a changed core must
not load them. Each case imports a copy of the core in a fresh interpreter (numba's
dispatcher statistics say whether a kernel was compiled or loaded).
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

CORE = Path(__file__).resolve().parents[3] / "fmus" / "shell_structure"

PROBE = """
import importlib, json, sys
sys.path.insert(0, sys.argv[1])
cr = importlib.import_module(sys.argv[2] + ".corotational")
cr.prepare_compiled_residual()
stats = cr._compiled_loop.stats
print(json.dumps({"path": stats.cache_path, "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values())}))
"""


def copy_core(where: Path, name: str = "core_copy") -> Path:
    shutil.copytree(CORE, where / name, ignore=shutil.ignore_patterns("__pycache__"))
    return where


def probe(folder: Path, cache_dir, name: str = "core_copy") -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), PYTHONDONTWRITEBYTECODE="1")
    out = subprocess.run([sys.executable, "-c", PROBE, str(folder), name], env=env,
                         check=True, capture_output=True, text=True, timeout=300)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_kernels_compiled_in_one_folder_are_loaded_from_another(tmp_path):
    cache = tmp_path / "cache"
    first = probe(copy_core(tmp_path / "run1"), cache)
    second = probe(copy_core(tmp_path / "run2"), cache)
    assert (first["misses"], first["hits"]) == (1, 0)
    assert (second["misses"], second["hits"]) == (0, 1)
    assert first["path"] == second["path"]
    assert Path(first["path"]).parent == cache
    assert Path(first["path"]).name.startswith("shell-core-")
    # nothing written beside the extracted sources
    assert not list((tmp_path / "run2" / "core_copy").glob("__pycache__/*.nbi"))


def test_a_changed_core_compiles_into_its_own_folder(tmp_path):
    cache = tmp_path / "cache"
    first = probe(copy_core(tmp_path / "run1"), cache)
    changed = copy_core(tmp_path / "run2")
    rotations = changed / "core_copy" / "rotations.py"
    rotations.write_text(rotations.read_text() + "\n# a change elsewhere in the core\n")
    second = probe(changed, cache)
    assert second["misses"] == 1 and second["hits"] == 0
    assert second["path"] != first["path"]


def test_the_same_core_under_another_import_name_compiles_its_own(tmp_path):
    """A cached kernel refers to its module by name: the same code imported under another
    name (an FMU whose bundled modules carry another tag) must not load it (it would try
    to import the first name, and fail)."""
    cache = tmp_path / "cache"
    first = probe(copy_core(tmp_path / "run1", "core_one"), cache, "core_one")
    second = probe(copy_core(tmp_path / "run2", "core_two"), cache, "core_two")
    again = probe(copy_core(tmp_path / "run3", "core_two"), cache, "core_two")
    assert (first["misses"], second["misses"], again["misses"]) == (1, 1, 0)
    assert first["path"] != second["path"] == again["path"]


def test_an_unwritable_cache_root_falls_back_to_numba(tmp_path):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    result = probe(copy_core(tmp_path / "run"), blocker)
    assert result["misses"] == 1
    assert not result["path"].startswith(str(blocker))


def _aged(folder: Path, days: float) -> Path:
    folder.mkdir(parents=True)
    (folder / "kernel.nbi").write_text("")
    stamp = folder.stat().st_mtime - days * 86400.0
    os.utime(folder, (stamp, stamp))
    return folder


def test_kernel_folders_unused_for_the_keep_days_are_removed(tmp_path, monkeypatch):
    """mark_and_prune marks this core's folder and removes the other core folders whose
    last use is older than $AEFMU_CACHE_DAYS (a marker's time, else the folder's);
    anything that is not a core folder stays."""
    from fmus.shell_structure import kernel_cache as kc

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("AEFMU_CACHE_DAYS", "30")
    old = _aged(tmp_path / "shell-core-0000000000000001", 31)
    recent = _aged(tmp_path / "shell-core-0000000000000002", 29)
    used = _aged(tmp_path / "shell-core-0000000000000003", 90)
    (used / ".last_used").touch()                      # used today, made long ago
    other = _aged(tmp_path / "someone-else", 400)
    assert kc.mark_and_prune() == [old]
    assert not old.exists() and recent.is_dir() and used.is_dir() and other.is_dir()
    assert (kc.cache_folder() / ".last_used").is_file()
    # 0 (and a value that is not a number, which the master reports) keeps them all
    for days in ("0", "soon"):
        monkeypatch.setenv("AEFMU_CACHE_DAYS", days)
        assert kc.mark_and_prune(now=recent.stat().st_mtime + 1e9) == []
    assert recent.is_dir()
