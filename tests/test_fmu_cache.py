"""The build cache's one-time extraction of each FMU (master.fmu_cache.extracted)."""

from __future__ import annotations

import os
import zipfile

import pytest

from master import fmu_cache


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
