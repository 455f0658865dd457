"""The build cache's one-time extraction of each FMU (master.fmi.cache.extracted)."""

from __future__ import annotations

import os
import zipfile

import pytest

from master.fmi import cache as fmu_cache


def _fake_fmu(folder, text="model"):
    path = folder / "shell_structure.fmu"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", text)
        z.writestr("resources/core.py", "x = 1\n")
    return path


def test_an_fmu_is_extracted_once_and_then_reused(tmp_path):
    fmu = _fake_fmu(tmp_path)
    first = fmu_cache.extracted(fmu)
    assert first == tmp_path / "shell_structure.fmu.unzipped"
    assert (first / "resources" / "core.py").read_text() == "x = 1\n"
    marker = first / "resources" / "__pycache__"
    marker.mkdir()                         # what the FMU's code caches beside itself
    assert fmu_cache.extracted(fmu) == first
    assert marker.is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shell_structure.fmu",
                                                          "shell_structure.fmu.unzipped"]


def test_a_concurrent_extraction_keeps_the_first_copy(tmp_path, monkeypatch):
    """Another process renames its copy into place between our check and our rename: ours
    is removed and theirs returned."""
    fmu = _fake_fmu(tmp_path)
    target = tmp_path / "shell_structure.fmu.unzipped"
    real_rename = os.rename

    def rename_after_the_other(src, dst):
        (target / "theirs").mkdir(parents=True)
        return real_rename(src, dst)

    monkeypatch.setattr(fmu_cache.os, "rename", rename_after_the_other)
    assert fmu_cache.extracted(fmu) == target
    assert (target / "theirs").is_dir() and not (target / "resources").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shell_structure.fmu",
                                                          "shell_structure.fmu.unzipped"]


def test_an_extraction_that_fails_for_another_reason_raises(tmp_path, monkeypatch):
    fmu = _fake_fmu(tmp_path)

    def no_space(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fmu_cache.os, "rename", no_space)
    with pytest.raises(OSError, match="No space"):
        fmu_cache.extracted(fmu)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shell_structure.fmu"]


def _build(folder, days_ago):
    """A complete cache entry (both FMUs and the manifest), last changed ``days_ago``."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("shell_structure.fmu", "vlm_aero.fmu"):
        (folder / name).write_text("")
    fmu_cache.write_manifest(folder)
    stamp = folder.stat().st_mtime - days_ago * 86400.0
    os.utime(folder, (stamp, stamp))
    return folder


def test_a_new_build_removes_the_builds_unused_for_the_keep_days(tmp_path, monkeypatch):
    """A hit marks its build as used; a build removes the other builds unused for more
    than $AEFMU_CACHE_DAYS days (here 10), and nothing else of the cache folder."""
    from master.config import config_from_dict

    config = config_from_dict({})
    monkeypatch.setenv("AEFMU_CACHE_DAYS", "10")
    stale = _build(tmp_path / "0123456789abcdef", 11)
    fresh = _build(tmp_path / "fedcba9876543210", 9)
    revived = _build(tmp_path / "00000000000000aa", 30)
    hit = _build(tmp_path / fmu_cache.cache_key(config), 50)
    unrelated = tmp_path / "notes"
    unrelated.mkdir()
    os.utime(unrelated, (0, 0))
    (revived / fmu_cache.USED_MARKER).touch()
    fmu_cache.cached_fmus(config, tmp_path)            # a hit: marks, removes nothing
    assert (hit / fmu_cache.USED_MARKER).is_file() and stale.is_dir()
    built = []

    def fake_build(config, folder):
        built.append(folder)
        return {m: _build(folder, 0) / f"{m}.fmu" for m in ("shell_structure",)}

    monkeypatch.setattr("master.fmi.build.build_fmus", fake_build)
    other = config_from_dict({"aero": {"n_chord": 12}})
    fmu_cache.cached_fmus(other, tmp_path)
    # built in a private folder of the cache, then renamed to the key
    assert len(built) == 1 and built[0].parent == tmp_path
    assert built[0].name.startswith(f".build-{fmu_cache.cache_key(other)}-")
    assert not built[0].exists()
    assert fmu_cache.is_complete(tmp_path / fmu_cache.cache_key(other))
    assert not stale.exists()
    assert fresh.is_dir() and revived.is_dir() and hit.is_dir() and unrelated.is_dir()


@pytest.mark.parametrize("value", ["-1", "never", "nan", "inf"])
def test_a_bad_keep_days_is_refused_before_anything_is_built(tmp_path, monkeypatch, value):
    from master.config import config_from_dict
    from master.errors import ConfigError

    monkeypatch.setenv("AEFMU_CACHE_DAYS", value)
    with pytest.raises(ConfigError, match="AEFMU_CACHE_DAYS"):
        fmu_cache.cached_fmus(config_from_dict({}), tmp_path)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setenv("AEFMU_CACHE_DAYS", "0")
    assert fmu_cache.prune(tmp_path, 0.0) == []
