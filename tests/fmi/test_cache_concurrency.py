"""The FMU build cache shared by processes at once (master.fmi.cache): concurrent first
builds, the loser of the race using the winner's build, entries that are not complete,
and pruning beside builds and uses.

Most tests replace the real build with a cheap one that still writes each FMU through
the real archive writer (:func:`master.fmi.build._write_zip`) and slowly, one FMU after
the other, so that an entry stays half-built for a while. One test runs the real build
in three processes.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import multiprocessing
import os
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from master.config import config_from_dict
from master.fmi import build as fmu_build
from master.fmi import cache as fmu_cache

PROCESSES = 3
TRIALS = 5
#: how long the cheap build takes per FMU, s: long enough that processes started at once
#: all miss the cache and build
BUILD_SLEEP_S = 0.3
WAIT_S = 120.0
REPO = Path(__file__).resolve().parents[2]
_FORK = multiprocessing.get_context("fork")


def _entries(model_id: str) -> dict[str, bytes]:
    return {"modelDescription.xml": f'<fmiModelDescription modelName="{model_id}"/>'.encode(),
            "resources/payload.bin": bytes(range(256)) * 400}


def _cheap_build(log: Path):
    """A stand-in for build_fmus that appends its output folder to ``log``."""

    def build_fmus(config, out_dir, *args, **kwargs):
        out_dir = Path(out_dir)
        with open(log, "a") as fh:
            fh.write(f"{out_dir}\n")
        paths = {}
        for model_id in fmu_cache.MODEL_IDS:
            time.sleep(BUILD_SLEEP_S)
            paths[model_id] = out_dir / f"{model_id}.fmu"
            fmu_build._write_zip(paths[model_id], _entries(model_id))
        return paths

    return build_fmus


def _expected_digests(tmp_path: Path) -> dict[str, str]:
    """The SHA-256 of each FMU as the cheap build writes it (deterministic archives)."""
    reference = tmp_path / "reference"
    reference.mkdir()
    digests = {}
    for model_id in fmu_cache.MODEL_IDS:
        fmu_build._write_zip(reference / f"{model_id}.fmu", _entries(model_id))
        digests[model_id] = hashlib.sha256((reference / f"{model_id}.fmu").read_bytes()).hexdigest()
    return digests


def _use_cache(root, barrier, results, config_data, keep_using_s):
    """One process: start with the others, get the FMUs, keep using them a while (they
    must stay there and unchanged), report paths and digests."""
    try:
        barrier.wait(timeout=WAIT_S)
        paths = fmu_cache.cached_fmus(config_from_dict(config_data), root)
        first = {m: hashlib.sha256(p.read_bytes()).hexdigest() for m, p in paths.items()}
        time.sleep(keep_using_s)
        later = {m: hashlib.sha256(p.read_bytes()).hexdigest() for m, p in paths.items()}
        if later != first:
            raise AssertionError(f"the FMUs changed while in use: {first} -> {later}")
        results.put(("ok", {m: (str(p), first[m]) for m, p in paths.items()}))
    except BaseException as err:              # reported to the test, which fails on it
        results.put(("error", f"{type(err).__name__}: {err}"))


def _prune_until(root, barrier, stop, results, days):
    """One process: prune ``root`` again and again until ``stop`` is set."""
    try:
        barrier.wait(timeout=WAIT_S)
        rounds = 0
        while not stop.is_set():
            fmu_cache.prune(root, days)
            rounds += 1
        results.put(("pruned", rounds))
    except BaseException as err:
        results.put(("error", f"{type(err).__name__}: {err}"))


def _hold_entry(root, config_data, ready, stop, old_stamp):
    """One process: use an entry, then make it look unused for long (a run that goes on
    longer than the keep days), and keep using it until ``stop`` is set."""
    paths = fmu_cache.cached_fmus(config_from_dict(config_data), root)
    folder = next(iter(paths.values())).parent
    for path in (folder / fmu_cache.USED_MARKER, folder):
        os.utime(path, (old_stamp, old_stamp))
    ready.set()
    stop.wait(WAIT_S)


def _join(processes, results, expected):
    """Join the processes; return the ``expected`` results they put (failing on errors)."""
    got = [results.get(timeout=WAIT_S) for _ in range(expected)]
    for process in processes:
        process.join(WAIT_S)
        assert process.exitcode == 0, f"process {process.pid}: exit code {process.exitcode}"
    errors = [message for kind, message in got if kind == "error"]
    assert not errors, errors
    return got


def _aged_entry(folder: Path, days_ago: float) -> Path:
    """A complete entry of the cheap build's FMUs, unused for ``days_ago`` days."""
    folder.mkdir(parents=True)
    for model_id in fmu_cache.MODEL_IDS:
        fmu_build._write_zip(folder / f"{model_id}.fmu", _entries(model_id))
    fmu_cache.write_manifest(folder)
    stamp = time.time() - days_ago * 86400.0
    os.utime(folder, (stamp, stamp))
    return folder


def test_processes_started_at_once_on_an_empty_cache_all_get_one_complete_build(
        tmp_path, monkeypatch):
    """Issue 22 item 7: the first use of the cache by several processes at once. Each
    trial: all succeed, all get the same paths and the same bytes, the entry is complete,
    and nothing else is left in the cache (the losers' builds are removed)."""
    log = tmp_path / "builds.log"
    monkeypatch.setattr(fmu_build, "build_fmus", _cheap_build(log))
    expected = _expected_digests(tmp_path)
    config = {"aero": {"n_chord": 6}}
    key = fmu_cache.cache_key(config_from_dict(config))
    builds = 0
    for trial in range(TRIALS):
        root = tmp_path / f"cache{trial}"
        barrier, results = _FORK.Barrier(PROCESSES), _FORK.Queue()
        processes = [_FORK.Process(target=_use_cache, args=(root, barrier, results, config, 0.0))
                     for _ in range(PROCESSES)]
        for process in processes:
            process.start()
        got = [paths for _, paths in _join(processes, results, PROCESSES)]
        assert got == [{m: (str(root / key / f"{m}.fmu"), expected[m])
                        for m in fmu_cache.MODEL_IDS}] * PROCESSES, f"trial {trial}"
        assert fmu_cache.is_complete(root / key)
        assert sorted(p.name for p in root.iterdir()) == [key], f"trial {trial}"
        assert sorted(p.name for p in (root / key).iterdir()) == sorted(
            [fmu_cache.MANIFEST, fmu_cache.USED_MARKER, "shell_structure.fmu", "vlm_aero.fmu"])
        trial_builds = log.read_text().splitlines()
        builds += len(trial_builds)
        assert all(Path(b).parent == root and Path(b).name.startswith(f".build-{key}-")
                   for b in trial_builds), trial_builds
        log.unlink()
    # the race was run: in some trial more than one process built, and lost to another
    assert builds > TRIALS


def _damage_no_manifest(folder):
    (folder / fmu_cache.MANIFEST).unlink()


def _damage_truncated_fmu(folder):
    path = folder / "shell_structure.fmu"
    path.write_bytes(path.read_bytes()[:1000])


def _damage_missing_fmu(folder):
    (folder / "vlm_aero.fmu").unlink()


def _damage_manifest_not_json(folder):
    (folder / fmu_cache.MANIFEST).write_text('{"files": {"shell_')


def _damage_same_size_other_bytes(folder):
    path = folder / "vlm_aero.fmu"
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("damage", [_damage_no_manifest, _damage_truncated_fmu,
                                    _damage_missing_fmu, _damage_manifest_not_json,
                                    _damage_same_size_other_bytes])
def test_an_entry_that_is_not_complete_is_never_used_and_is_replaced(tmp_path, monkeypatch,
                                                                      damage):
    """A half-built entry (an older version's interrupted build: FMUs without a manifest,
    a short FMU) or a damaged one is built again and replaced, never returned."""
    log = tmp_path / "builds.log"
    monkeypatch.setattr(fmu_build, "build_fmus", _cheap_build(log))
    config = config_from_dict({})
    root = tmp_path / "cache"
    folder = _aged_entry(root / fmu_cache.cache_key(config), 0)
    damage(folder)
    assert not fmu_cache.is_complete(folder)
    paths = fmu_cache.cached_fmus(config, root)
    assert len(log.read_text().splitlines()) == 1
    assert fmu_cache.is_complete(folder)
    assert paths == {m: folder / f"{m}.fmu" for m in fmu_cache.MODEL_IDS}
    expected = _expected_digests(tmp_path)
    assert {m: hashlib.sha256(p.read_bytes()).hexdigest() for m, p in paths.items()} == expected
    assert sorted(p.name for p in root.iterdir()) == [folder.name]
    fmu_cache.cached_fmus(config, root)                 # now a hit: no second build
    assert len(log.read_text().splitlines()) == 1


def test_pruning_beside_concurrent_builds_and_a_long_use(tmp_path, monkeypatch):
    """Two processes prune as fast as they can, with keep days so short that every
    unlocked build is stale, while three build and use one key at once and a fourth uses
    an old build. No build in use is removed, no process fails; the unused stale build
    goes, and once its user has exited, so does the old one."""
    log = tmp_path / "builds.log"
    monkeypatch.setattr(fmu_build, "build_fmus", _cheap_build(log))
    monkeypatch.setenv("AEFMU_CACHE_DAYS", "10")
    tiny_days = 1e-6                                     # 0.09 s
    config, other = {}, {"aero": {"n_chord": 6}}
    key = fmu_cache.cache_key(config_from_dict(config))
    other_key = fmu_cache.cache_key(config_from_dict(other))
    expected = _expected_digests(tmp_path)
    old_stamp = time.time() - 30 * 86400.0
    for trial in range(3):
        root = tmp_path / f"cache{trial}"
        stale = _aged_entry(root / "0123456789abcdef", 30)
        _aged_entry(root / other_key, 30)
        ready, stop_holder = _FORK.Event(), _FORK.Event()
        holder = _FORK.Process(target=_hold_entry,
                               args=(root, other, ready, stop_holder, old_stamp))
        holder.start()
        assert ready.wait(WAIT_S)
        barrier, results, stop = _FORK.Barrier(PROCESSES + 2), _FORK.Queue(), _FORK.Event()
        users = [_FORK.Process(target=_use_cache, args=(root, barrier, results, config, 0.5))
                 for _ in range(PROCESSES)]
        pruners = [_FORK.Process(target=_prune_until,
                                 args=(root, barrier, stop, results, tiny_days))
                   for _ in range(2)]
        for process in users + pruners:
            process.start()
        got = [results.get(timeout=WAIT_S) for _ in range(PROCESSES)]
        stop.set()
        got += _join(users + pruners, results, 2)
        assert not [message for kind, message in got if kind == "error"], got
        assert [paths for kind, paths in got if kind == "ok"] == [
            {m: (str(root / key / f"{m}.fmu"), expected[m])
             for m in fmu_cache.MODEL_IDS}] * PROCESSES, f"trial {trial}"
        assert all(rounds > 0 for kind, rounds in got if kind == "pruned")
        assert not stale.exists()
        assert fmu_cache.is_complete(root / other_key)   # in use, however old it looks
        stop_holder.set()
        holder.join(WAIT_S)
        assert holder.exitcode == 0
        # every process has exited, so nothing holds a build any more: the old build goes
        # now (the new one may have gone already, pruned after its users had exited and
        # before the pruners stopped)
        removed = {p.name for p in fmu_cache.prune(root, tiny_days)}
        assert other_key in removed and removed <= {key, other_key}
        assert list(root.iterdir()) == []


def test_a_prune_passes_by_a_locked_build_and_removes_it_once_unlocked(tmp_path):
    root = tmp_path
    entry = _aged_entry(root / "0123456789abcdef", 30)
    fd = os.open(entry, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)          # what a process using the build holds
        assert fmu_cache.prune(root, 10) == []
        assert fmu_cache.is_complete(entry)
    finally:
        os.close(fd)
    assert fmu_cache.prune(root, 10) == [entry]
    assert list(root.iterdir()) == []


def test_a_prune_removes_what_crashed_builds_left_and_not_builds_under_way(tmp_path):
    root = tmp_path
    old = time.time() - 2 * fmu_cache.STAGING_MAX_AGE_S
    crashed = root / ".build-0123456789abcdef-1-aaaaaaaa"
    crashed.mkdir()
    (crashed / "shell_structure.fmu").write_text("half")
    os.utime(crashed, (old, old))
    just_made = root / ".build-0123456789abcdef-2-bbbbbbbb"
    just_made.mkdir()                            # its builder has not locked it yet
    under_way = root / ".build-0123456789abcdef-3-cccccccc"
    under_way.mkdir()
    os.utime(under_way, (old, old))
    trash = root / ".trash-0123456789abcdef-4-dddddddd"
    (trash / "sub").mkdir(parents=True)
    fd = os.open(under_way, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)           # a long build, still running
        assert fmu_cache.prune(root, 0.0) == []  # 0 keeps the builds, not the leftovers
    finally:
        os.close(fd)
    assert sorted(p.name for p in root.iterdir()) == sorted([just_made.name, under_way.name])


def test_an_entry_renamed_away_while_being_locked_is_not_used(tmp_path, monkeypatch):
    """A prune renames the entry away between our open and our lock: the lock then holds
    a folder that is no longer the key's, so the entry is built anew."""
    log = tmp_path / "builds.log"
    monkeypatch.setattr(fmu_build, "build_fmus", _cheap_build(log))
    config = config_from_dict({})
    root = tmp_path / "cache"
    folder = _aged_entry(root / fmu_cache.cache_key(config), 0)
    real_lock = fmu_cache._lock
    pruned = []

    def lock_after_a_prune(path, operation):
        fd = real_lock(path, operation)
        if path == folder and not pruned:
            os.rename(folder, root / ".trash-by-another-process")
            pruned.append(path)
        return fd

    monkeypatch.setattr(fmu_cache, "_lock", lock_after_a_prune)
    paths = fmu_cache.cached_fmus(config, root)
    assert pruned and len(log.read_text().splitlines()) == 1
    assert paths["shell_structure"].parent == folder and fmu_cache.is_complete(folder)


_REAL_BUILD = """
import hashlib, json, sys
from master.config import load_config
from master.fmi.cache import cached_fmus
paths = cached_fmus(load_config("configs/study_reduced.toml"))
print(json.dumps({m: [str(p), hashlib.sha256(p.read_bytes()).hexdigest()]
                  for m, p in paths.items()}))
"""


def test_three_real_builds_started_at_once_give_one_complete_entry(tmp_path):
    """The real build of the reduced study's FMUs, in three processes at once on an empty
    cache (the issue's reproduction without the run)."""
    root = tmp_path / "cache"
    env = dict(os.environ, AEFMU_CACHE=str(root))
    processes = [subprocess.Popen([sys.executable, "-c", _REAL_BUILD], cwd=REPO, env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for _ in range(PROCESSES)]
    outputs = [process.communicate(timeout=600) for process in processes]
    for process, (out, err) in zip(processes, outputs):
        assert process.returncode == 0, err
    got = [json.loads(out) for out, _ in outputs]
    assert got[1:] == got[:1] * (PROCESSES - 1)
    keys = [p.name for p in root.iterdir()]
    assert len(keys) == 1 and fmu_cache.is_complete(root / keys[0])
    for model_id, (path, digest) in got[0].items():
        path = Path(path)
        assert path == root / keys[0] / f"{model_id}.fmu"
        assert hashlib.sha256(path.read_bytes()).hexdigest() == digest
        with zipfile.ZipFile(path) as archive:
            assert archive.testzip() is None
            assert f'modelName="{model_id}"' in archive.read("modelDescription.xml").decode()
