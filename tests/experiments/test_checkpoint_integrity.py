"""Checkpoints as one unit (master/experiments/folder.py and the resume of
master/experiments/ramp.py): written into a temporary folder and renamed, verified against
their manifest before anything reaches an FMU, a damaged, mixed or missing one refused
naming the file, an older intact one offered and never used unasked; checkpoints of the
earlier format (no manifest) still read, with the checks they allow.

The ramps are the coarse wing's (tests/fmu_fixtures.py): three speeds of 0.03 s, a few
seconds each."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from checkpoint_runs import (CASE, OPTIONS, SETTINGS, assert_same_results,  # noqa: F401
                             fmus, interrupted_at, ramp, ramps, runs, stopped_run,
                             truncate)
from fmu_fixtures import REPO, TEST_CONFIG, aero_fmu, shell_fmu  # noqa: F401
from master.experiments import folder as folder_module
from master.experiments.folder import HISTORY_KEYS, CheckpointError, RunFolder
from master.experiments.ramp import Ramp

# -- the unit on disk ------------------------------------------------------------------

def save(folder: RunFolder, k: int) -> None:
    folder.save_checkpoint(f"aero {k}".encode(), f"shell {k}".encode(),
                           {"x": np.arange(float(k))}, {"index": k})


def test_a_checkpoint_is_renamed_into_place_with_its_manifest_and_the_one_before_kept(
        tmp_path):
    folder = RunFolder(tmp_path)
    save(folder, 1)
    save(folder, 2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint", "checkpoint.prev"]
    assert sorted(p.name for p in folder.checkpoint_folder.iterdir()) == [
        "aero.state", "master.npz", "meta.json", "structure.state"]
    manifest = json.loads((folder.checkpoint_folder / "meta.json").read_text())
    assert manifest["format"] == 2 and manifest["index"] == 2
    assert manifest["parts"]["aero.state"]["size"] == len(b"aero 2")
    assert len(manifest["parts"]["structure.state"]["sha256"]) == 64
    aero, shell, master, meta = folder.load_checkpoint()
    assert (aero, shell, meta) == (b"aero 2", b"shell 2", {"index": 2})
    np.testing.assert_array_equal(master["x"], np.arange(2.0))
    assert folder.load_checkpoint(folder.previous_checkpoint_folder)[3] == {"index": 1}


KILLED_WRITER = """
import os, sys
import numpy as np
from master.experiments import folder as folder_module
from master.experiments.folder import RunFolder

real_write = folder_module.atomic_write

def write_then_die(path, data):
    if path.name == "structure.state":
        os._exit(9)                          # a SIGKILL: no cleanup, no finally
    real_write(path, data)

folder_module.atomic_write = write_then_die
RunFolder(sys.argv[1]).save_checkpoint(b"aero 2", b"shell 2", {"x": np.arange(2.0)},
                                       {"index": 2})
"""


def test_a_kill_between_two_parts_leaves_the_last_checkpoint_whole(tmp_path):
    folder = RunFolder(tmp_path)
    save(folder, 1)
    done = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(tmp_path)], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 9, done.stderr
    # the killed write left its temporary folder, with one part of the new checkpoint
    (stale,) = tmp_path.glob("checkpoint.tmp-*")
    assert (stale / "aero.state").read_bytes() == b"aero 2"
    aero, shell, master, meta = folder.load_checkpoint()
    assert (aero, shell, meta) == (b"aero 1", b"shell 1", {"index": 1})
    # the next checkpoint clears it away
    save(folder, 3)
    assert not list(tmp_path.glob("checkpoint.tmp-*"))
    assert folder.load_checkpoint()[3] == {"index": 3}
    assert folder.load_checkpoint(folder.previous_checkpoint_folder)[3] == {"index": 1}


def test_a_write_that_fails_midway_changes_nothing(tmp_path, monkeypatch):
    folder = RunFolder(tmp_path)
    save(folder, 1)
    save(folder, 2)
    before = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*")
              if p.is_file()}
    real_write = folder_module.atomic_write

    def fail_on_the_second_part(path, data):
        if path.name == "structure.state":
            raise OSError(28, "No space left on device")
        real_write(path, data)

    monkeypatch.setattr(folder_module, "atomic_write", fail_on_the_second_part)
    with pytest.raises(OSError, match="No space left"):
        save(folder, 3)
    after = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*")
             if p.is_file()}
    assert after == before


@pytest.mark.parametrize("part", ["aero.state", "structure.state", "master.npz"])
def test_a_part_of_another_checkpoint_is_refused_naming_it(tmp_path, part):
    folder = RunFolder(tmp_path)
    save(folder, 1)
    save(folder, 2)
    shutil.copyfile(folder.previous_checkpoint_folder / part, folder.checkpoint_folder / part)
    with pytest.raises(CheckpointError) as info:
        folder.load_checkpoint()
    message = str(info.value)
    assert message.startswith(str(folder.checkpoint_folder / part) + ": ")
    assert "meta.json" in message and "\n" not in message
    # the one before is intact, and is still what it was
    assert folder.load_checkpoint(folder.previous_checkpoint_folder)[3] == {"index": 1}


def test_a_missing_part_or_manifest_is_refused(tmp_path):
    folder = RunFolder(tmp_path)
    with pytest.raises(CheckpointError, match="no checkpoint") as info:
        folder.load_checkpoint()
    assert info.value.missing
    save(folder, 1)
    (folder.checkpoint_folder / "aero.state").unlink()
    with pytest.raises(CheckpointError, match=r"aero\.state: missing: the checkpoint is "
                                              r"incomplete"):
        folder.load_checkpoint()
    (folder.checkpoint_folder / "meta.json").unlink()
    with pytest.raises(CheckpointError, match=r"no complete checkpoint \(meta\.json "
                                              r"missing\)"):
        folder.load_checkpoint()


def save_resumable(folder: RunFolder, k: int) -> None:
    """A checkpoint a ramp's resume accepts: k speeds done, a history ending at 0.01 k s."""
    t = 0.01 * k
    master = {f"history.{key}": np.array([t]) for key in HISTORY_KEYS}
    folder.save_checkpoint(b"aero", b"shell", master, {
        "index": k, "points": [{"U": 18.0}] * k, "t": t, "reason": "speed completed"})


def test_an_interrupt_while_swapping_still_puts_the_new_checkpoint_in_place(
        tmp_path, monkeypatch):
    folder = RunFolder(tmp_path)
    save_resumable(folder, 1)
    real_set_aside = folder_module._set_aside

    def set_aside_then_interrupt(*args):
        real_set_aside(*args)
        raise KeyboardInterrupt

    monkeypatch.setattr(folder_module, "_set_aside", set_aside_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        save_resumable(folder, 2)
    assert folder.resume_checkpoint()[3]["index"] == 2
    assert folder.load_checkpoint(folder.previous_checkpoint_folder)[3]["index"] == 1
    assert not list(tmp_path.glob("checkpoint.tmp-*"))


def test_a_checkpoint_lost_between_the_two_renames_offers_the_one_before(tmp_path):
    """A kill after the last checkpoint became checkpoint.prev and before the new one
    took its place: no checkpoint/, and the one before is offered, not used."""
    folder = RunFolder(tmp_path)
    save_resumable(folder, 1)
    save_resumable(folder, 2)
    shutil.rmtree(folder.checkpoint_folder)
    with pytest.raises(CheckpointError) as info:
        folder.resume_checkpoint()
    assert str(info.value) == (
        f"{folder.checkpoint_folder}: missing (the run stopped as it replaced it); an "
        f"older intact checkpoint is {folder.previous_checkpoint_folder} (1 speed(s) done, "
        f"t = 0.01 s)")
    assert info.value.older == folder.previous_checkpoint_folder
    assert folder.resume_checkpoint(folder.previous_checkpoint_folder)[3]["index"] == 1


# -- the ramp's resume -----------------------------------------------------------------

def test_a_ramp_killed_while_writing_a_checkpoint_resumes_from_the_one_before(
        runs, fmus, tmp_path, monkeypatch):
    """The checkpoint after the second speed dies between two parts: the one after the
    first stays whole, and resuming from it gives the uninterrupted ramp's numbers."""
    out = tmp_path / "killed"
    real_write = folder_module.atomic_write
    checkpoints = []

    def die_in_the_second_checkpoint(path, data):
        if path.name == "aero.state" and ".tmp-" in path.parent.name:
            checkpoints.append(path)
        if len(checkpoints) == 2 and path.name == "structure.state":
            raise KeyboardInterrupt             # the kill, as close as a test gets
        real_write(path, data)

    monkeypatch.setattr(folder_module, "atomic_write", die_in_the_second_checkpoint)
    with pytest.raises(KeyboardInterrupt):
        ramp(out, fmus).run()
    monkeypatch.setattr(folder_module, "atomic_write", real_write)
    meta = RunFolder(out).load_checkpoint()[3]
    assert meta["index"] == 1 and len(meta["points"]) == 1
    assert not RunFolder(out).previous_checkpoint_folder.exists()
    resumed = ramp(out, fmus).run(resume=True)
    assert_same_results(runs["whole"], resumed, runs["whole_dir"], out)


@pytest.mark.parametrize("part, size", [("master.npz", 50000), ("meta.json", 300),
                                        ("structure.state", 100000)])
def test_a_truncated_part_is_refused_before_any_fmu_and_the_older_checkpoint_offered(
        runs, tmp_path, part, size):
    out = stopped_run(runs, tmp_path)
    truncate(out / "checkpoint" / part, size)
    history = (out / "history.npz").read_bytes()
    # no FMUs given: a checkpoint refused before any FMU is opened needs none
    with pytest.raises(CheckpointError) as info:
        Ramp(TEST_CONFIG, CASE, OPTIONS, SETTINGS, out,
             fmus={"shell_structure": tmp_path / "none.fmu",
                   "vlm_aero": tmp_path / "none.fmu"}).run(resume=True)
    message = str(info.value)
    assert message.startswith(str(out / "checkpoint" / part) + ": ")
    reason = {"master.npz": "the manifest meta.json says", "meta.json": "not valid JSON",
              "structure.state": "the file is truncated or damaged"}[part]
    assert reason in message
    assert f"an older intact checkpoint is {out / 'checkpoint.prev'} (1 speed(s) done" in \
        message
    assert info.value.older == out / "checkpoint.prev"
    assert (out / "history.npz").read_bytes() == history       # nothing restarted


def test_resuming_from_the_offered_older_checkpoint_gives_the_same_numbers(
        runs, fmus, tmp_path):
    out = stopped_run(runs, tmp_path)
    truncate(out / "checkpoint" / "master.npz", 50000)
    with pytest.raises(CheckpointError):
        ramp(out, fmus).run(resume=True)
    resumed = ramp(out, fmus).run(resume=True, checkpoint=out / "checkpoint.prev")
    assert_same_results(runs["whole"], resumed, runs["whole_dir"], out)
    # the damaged checkpoint was set aside, not taken for the one before
    assert (out / "checkpoint.damaged" / "master.npz").is_file()
    assert RunFolder(out).load_checkpoint(out / "checkpoint.prev")[3]["index"] == 2


def test_a_checkpoint_of_the_earlier_format_still_resumes_to_the_same_numbers(
        runs, fmus, tmp_path):
    out = stopped_run(runs, tmp_path, legacy=True)
    resumed = ramp(out, fmus).run(resume=True)
    assert_same_results(runs["whole"], resumed, runs["whole_dir"], out)
    # its next checkpoint has a manifest; the earlier one is kept as the one before
    assert "parts" in json.loads((out / "checkpoint" / "meta.json").read_text())
    assert RunFolder(out).load_checkpoint(out / "checkpoint.prev")[3]["index"] == 2


@pytest.mark.parametrize("part, size, reason", [
    ("master.npz", 50000, "not a readable npz (BadZipFile"),
    ("meta.json", 300, "not valid JSON (Unterminated string"),
    ("structure.state", 100000, "the structure FMU cannot restore it"),
    ("aero.state", 100000, "the aero FMU cannot restore it"),
])
def test_a_damaged_checkpoint_of_the_earlier_format_is_refused_naming_the_file(
        runs, fmus, tmp_path, part, size, reason):
    out = stopped_run(runs, tmp_path, legacy=True)
    truncate(out / "checkpoint" / part, size)
    with pytest.raises(CheckpointError) as info:
        ramp(out, fmus).run(resume=True)
    message = str(info.value)
    assert message.startswith(str(out / "checkpoint" / part) + ": "), message
    assert reason in message and message.endswith("; no older intact checkpoint")
    assert info.value.older is None


def test_a_mixed_checkpoint_of_the_earlier_format_is_refused(runs, tmp_path):
    """The earlier format wrote its parts one by one: a kill between them left the
    meta of one speed beside the history of the next."""
    out = stopped_run(runs, tmp_path, legacy=True)
    older = json.loads((runs["part"] / "checkpoint.prev" / "meta.json").read_text())
    del older["format"], older["parts"]
    (out / "checkpoint" / "meta.json").write_text(json.dumps(older))
    with pytest.raises(CheckpointError, match=r"master\.npz: its history ends at t = 0\.06 "
                                              r"s, meta\.json says t = 0\.03 s: the two "
                                              r"come from different checkpoints"):
        RunFolder(out).resume_checkpoint()


def test_resume_without_a_checkpoint_or_from_a_failure_state_is_refused(
        runs, fmus, tmp_path):
    out = tmp_path / "early"
    interrupted_at(out, fmus, 18.0)              # stopped before its first speed ended
    with pytest.raises(CheckpointError, match=r": no checkpoint yet") as info:
        ramp(out, fmus).run(resume=True)
    assert info.value.missing and info.value.older is None
    failed = stopped_run(runs, tmp_path)
    shutil.copytree(failed / "checkpoint", failed / "failure_state")
    meta_path = failed / "failure_state" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["reason"] = "step at t = 0.061 s failed"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="not the end of a speed"):
        ramp(failed, fmus).run(resume=True, checkpoint=failed / "failure_state")
