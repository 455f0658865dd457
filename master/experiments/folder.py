"""A run folder on disk, the one place that reads and writes it: the run's options, its
summary and points, time histories, per-step diagnostics and checkpoints for resume.

Everything is written atomically (:mod:`master.files`: to a temporary name, then
renamed), so a run that is interrupted — Ctrl-C or a killed process — leaves every file
it wrote readable:

``run.json``         what the run was asked to do (options, configuration, FMU builds)
``summary.json``     the ``--json`` summary; ``points.json`` every hold's full summary

``history.npz``      every accepted step: t, h, U, branch, tip channels, lift,
                     subiterations, rejections, final residual per field
``tip.csv``          the tip channels (t, U, tip_ux, tip_uy, tip_uz, tip_vz, tip_az, lift)
``diagnostics.csv``  per step: t, h, U, subiterations, rejections, residual_uz/vz/p
``checkpoint/``      the FMU states (serialized), the master's history and the schedule
                     position after the last completed speed (``aefmu ramp --resume``)
``checkpoint.prev/`` the checkpoint before it, offered when the last one is damaged
``failure_state/``   the same, of the last accepted step before a coupled step failed

A checkpoint is one unit: its parts (``aero.state``, ``structure.state``, ``master.npz``)
and last its manifest ``meta.json`` (the schedule position, and each part's size and
SHA-256) are written into a temporary sibling folder, synced, and the folder is renamed
into place; the checkpoint it replaces, if intact, becomes ``checkpoint.prev``. A kill at
any moment leaves the last checkpoint whole. :func:`load_checkpoint` verifies every part
against the manifest before anything reaches an FMU, and refuses a missing, damaged or
mixed checkpoint with a :class:`CheckpointError` naming the file and what is wrong (and
an older intact checkpoint, if one exists: it is offered, never used). A checkpoint of an
earlier version (no manifest in its ``meta.json``) is still read, with the checks that
are possible without one: its JSON and its npz are readable, its history ends where its
meta says.
"""

from __future__ import annotations

import csv
import hashlib
import io
import logging
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np

from master.coupling.engine import FIELDS, TIP_CHANNELS, StepRecord
from master.files import (FileFormatError, atomic_write, dumps, read_json, read_json_or_none,
                          write_json)

log = logging.getLogger(__name__)

HISTORY_KEYS = ("t", "h", "U", "branch", "iterations", "rejections") + TIP_CHANNELS + (
    "lift",) + tuple(f"residual_{f}" for f in FIELDS)


class History:
    """Accepted steps as columns (lists while running, arrays on demand)."""

    def __init__(self) -> None:
        self.columns: dict[str, list] = {k: [] for k in HISTORY_KEYS}

    def __len__(self) -> int:
        return len(self.columns["t"])

    def append(self, record: StepRecord, branch: int = 0) -> None:
        c = self.columns
        c["t"].append(record.t)
        c["h"].append(record.h)
        c["U"].append(record.U)
        c["branch"].append(branch)
        c["iterations"].append(record.iterations)
        c["rejections"].append(record.rejections)
        for name in TIP_CHANNELS:
            c[name].append(record.tips[name])
        c["lift"].append(record.lift)
        for f in FIELDS:
            c[f"residual_{f}"].append(record.residuals[f])

    def array(self, key: str, start: int = 0) -> np.ndarray:
        return np.asarray(self.columns[key][start:], dtype=float)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: self.array(k) for k in HISTORY_KEYS}

    def load(self, arrays) -> None:
        self.columns = {k: np.asarray(arrays[k]).tolist() for k in HISTORY_KEYS}


def _csv(rows, header) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def write_history(out: Path, history: History) -> None:
    """history.npz, tip.csv and diagnostics.csv of everything accepted so far."""
    a = history.arrays()
    buffer = io.BytesIO()
    np.savez(buffer, **a)
    atomic_write(out / "history.npz", buffer.getvalue())
    tip_keys = ("t", "U") + TIP_CHANNELS + ("lift",)
    atomic_write(out / "tip.csv", _csv(
        zip(*(np.char.mod("%.10g", a[k]) for k in tip_keys)), tip_keys))
    diag_keys = ("t", "h", "U", "iterations", "rejections") + tuple(
        f"residual_{f}" for f in FIELDS)
    atomic_write(out / "diagnostics.csv", _csv(
        zip(*(np.char.mod("%.10g", a[k]) for k in diag_keys)), diag_keys))


#: the parts of a checkpoint beside its manifest, in the order they are written
CHECKPOINT_PARTS = ("aero.state", "structure.state", "master.npz")
#: the manifest: the schedule position (the meta) and each part's size and checksum
CHECKPOINT_META = "meta.json"
#: the manifest's format (absent in a checkpoint of an earlier version: no checksums)
CHECKPOINT_FORMAT = 2
#: why a checkpoint at the end of a speed was written (a resume continues from there)
SPEED_COMPLETED = "speed completed"


class CheckpointError(FileFormatError):
    """A checkpoint that is missing, incomplete, damaged or mixed from two checkpoints; the
    message (one line) names the file and what is wrong. ``older`` is the folder of an older
    intact checkpoint of the same run, or None; it is named in the message and never used
    unless asked for. ``missing`` is True where there is no checkpoint at all."""

    def __init__(self, message: str, older: Path | None = None,
                 missing: bool = False) -> None:
        super().__init__(message)
        self.older = older
        self.missing = missing


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _fsync_folder(folder: Path) -> None:
    """Make the names in ``folder`` (created, renamed) durable."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:                    # a system without directory handles
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def previous_folder(folder: Path) -> Path:
    """Where the checkpoint before ``folder``'s is kept: ``checkpoint.prev`` beside it."""
    return folder.with_name(folder.name + ".prev")


def save_checkpoint(folder: Path, aero_blob: bytes, structure_blob: bytes,
                    master: dict[str, np.ndarray], meta: dict,
                    keep_previous: bool = False) -> Path:
    """Write a checkpoint as one unit into ``folder`` and return it: the parts and, last,
    the manifest into ``<folder>.tmp-<pid>``, synced, then renamed to ``folder``. With
    ``keep_previous`` the checkpoint it replaces becomes ``<folder>.prev`` if it is intact
    (a damaged one is moved to ``<folder>.damaged``); else it is removed."""
    folder = Path(folder)
    parent = folder.parent
    parent.mkdir(parents=True, exist_ok=True)
    for pattern in (".tmp-*", ".old-*"):               # of a process killed mid-write
        for stale in parent.glob(folder.name + pattern):
            shutil.rmtree(stale, ignore_errors=True)
    tmp = parent / f"{folder.name}.tmp-{os.getpid()}"
    tmp.mkdir()
    parts = dict(zip(CHECKPOINT_PARTS, (aero_blob, structure_blob, _npz_bytes(master))))
    try:
        for name, data in parts.items():
            atomic_write(tmp / name, data)
        manifest = dict(meta, format=CHECKPOINT_FORMAT,
                        parts={name: {"size": len(data), "sha256": _sha256(data)}
                               for name, data in parts.items()})
        atomic_write(tmp / CHECKPOINT_META, dumps(manifest))
        _fsync_folder(tmp)
        if folder.exists():
            _set_aside(folder, keep_previous)
        tmp.rename(folder)
    except BaseException:
        if tmp.is_dir() and (tmp / CHECKPOINT_META).is_file() and not folder.exists():
            try:                        # complete, and the old one set aside: finish it
                tmp.rename(folder)
            except OSError:
                pass
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync_folder(parent)
    return folder


def _set_aside(folder: Path, keep_previous: bool) -> None:
    """Move the checkpoint in ``folder`` out of the way of a new one."""
    if keep_previous:
        try:
            load_checkpoint(folder)
            target = previous_folder(folder)
        except CheckpointError as err:
            target = folder.with_name(folder.name + ".damaged")
            log.warning("%s; moved to %s, the new checkpoint replaces it", err, target.name)
    else:
        target = folder.with_name(f"{folder.name}.old-{os.getpid()}")
    shutil.rmtree(target, ignore_errors=True)
    folder.rename(target)
    if not keep_previous:
        shutil.rmtree(target, ignore_errors=True)


def _read_part(folder: Path, name: str, manifest: dict | None) -> bytes:
    path = folder / name
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"{path}: missing: the checkpoint is incomplete") from None
    except OSError as err:
        raise CheckpointError(f"{path}: cannot read it ({err.strerror or err})") from None
    if manifest is None:
        return data
    entry = manifest.get(name)
    if not isinstance(entry, dict) or not {"size", "sha256"} <= set(entry):
        raise CheckpointError(f"{path.parent / CHECKPOINT_META}: the manifest has no size "
                              f"and checksum of {name}: it is damaged")
    if len(data) != entry["size"]:
        raise CheckpointError(f"{path}: {len(data)} bytes, the manifest {CHECKPOINT_META} "
                              f"says {entry['size']}: the file is truncated or damaged")
    if _sha256(data) != entry["sha256"]:
        raise CheckpointError(f"{path}: its SHA-256 differs from the one in the manifest "
                              f"{CHECKPOINT_META}: the file is damaged or from another "
                              f"checkpoint")
    return data


def load_checkpoint(folder: Path) -> tuple[bytes, bytes, dict, dict]:
    """The checkpoint in ``folder``: (aero state, structure state, the master's arrays,
    the meta as saved), every part verified against the manifest; :class:`CheckpointError`
    naming the file and what is wrong where it is missing, incomplete, damaged or mixed."""
    folder = Path(folder)
    meta_path = folder / CHECKPOINT_META
    if not folder.is_dir():
        raise CheckpointError(f"{folder}: no checkpoint", missing=True)
    if not meta_path.is_file():
        raise CheckpointError(f"{folder}: no complete checkpoint ({CHECKPOINT_META} "
                              f"missing)")
    try:
        meta = read_json(meta_path)
    except FileFormatError as err:
        raise CheckpointError(str(err)) from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"{meta_path}: not a checkpoint's meta (a JSON object)")
    manifest = None
    if "format" in meta:
        if meta["format"] != CHECKPOINT_FORMAT or not isinstance(meta.get("parts"), dict):
            raise CheckpointError(f"{meta_path}: format {meta['format']!r} with parts "
                                  f"{type(meta.get('parts')).__name__}: not a manifest this "
                                  f"version reads (format {CHECKPOINT_FORMAT})")
        manifest = meta["parts"]
    aero, structure, npz = (_read_part(folder, name, manifest) for name in CHECKPOINT_PARTS)
    npz_path = folder / "master.npz"
    try:
        with np.load(io.BytesIO(npz), allow_pickle=False) as arrays:
            master = {k: np.array(arrays[k]) for k in arrays.files}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        raise CheckpointError(f"{npz_path}: not a readable npz ({type(err).__name__}: "
                              f"{err})") from None
    if manifest is not None:
        meta = {k: v for k, v in meta.items() if k not in ("format", "parts")}
    return aero, structure, master, meta


def check_resumable(folder: Path, master: dict, meta: dict) -> None:
    """What a ramp's resume needs of a loaded checkpoint in ``folder``: the schedule
    position in the meta, the history's columns, and (what catches a mix of two
    checkpoints of an earlier version, which has no checksums) a history that ends where
    the meta says; :class:`CheckpointError` naming the file otherwise."""
    meta_path, npz_path = folder / CHECKPOINT_META, folder / "master.npz"
    for key, kind, what in (("index", int, "an integer"), ("points", list, "a list"),
                            ("t", (int, float), "a number")):
        value = meta.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise CheckpointError(f"{meta_path}: {key!r} missing or not {what}")
    if meta.get("reason", SPEED_COMPLETED) != SPEED_COMPLETED:
        raise CheckpointError(f"{folder}: the state before a failed step "
                              f"({meta.get('reason')}), not the end of a speed: a ramp "
                              f"resumes only from the end of a speed")
    missing = [k for k in HISTORY_KEYS if f"history.{k}" not in master]
    if missing:
        raise CheckpointError(f"{npz_path}: no history column(s) {', '.join(missing)}")
    t = np.asarray(master["history.t"], dtype=float)
    if t.size and float(t[-1]) != float(meta["t"]):
        raise CheckpointError(f"{npz_path}: its history ends at t = {float(t[-1]):.9g} s, "
                              f"{CHECKPOINT_META} says t = {float(meta['t']):.9g} s: the "
                              f"two come from different checkpoints")


class RunFolder:
    """One run folder (``aefmu run``, ``aefmu ramp``, a study case): the names of its
    files and every read and write of them. Strict readers raise
    :class:`~master.files.FileFormatError` naming the file; the ``*_or_none`` readers
    answer None for a file that is missing or unreadable."""

    RUN = "run.json"
    SUMMARY = "summary.json"
    POINTS = "points.json"
    HISTORY = "history.npz"
    CHECKPOINT = "checkpoint"
    FAILURE = "failure_state"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    def file(self, name: str) -> Path:
        return self.path / name

    # -- what it holds ------------------------------------------------------------------
    def is_run(self) -> bool:
        return self.file(self.RUN).is_file()

    def has_summary(self) -> bool:
        return self.file(self.SUMMARY).is_file()

    def has_history(self) -> bool:
        return self.file(self.HISTORY).is_file()

    def has_checkpoint(self) -> bool:
        return (self.checkpoint_folder / "meta.json").is_file()

    @property
    def checkpoint_folder(self) -> Path:
        return self.path / self.CHECKPOINT

    @property
    def previous_checkpoint_folder(self) -> Path:
        return previous_folder(self.checkpoint_folder)

    @property
    def failure_folder(self) -> Path:
        return self.path / self.FAILURE

    # -- reading ------------------------------------------------------------------------
    def run_options(self) -> dict:
        return read_json(self.file(self.RUN))

    def summary(self) -> dict:
        return read_json(self.file(self.SUMMARY))

    def points(self) -> list:
        return read_json(self.file(self.POINTS))

    def summary_or_none(self):
        return read_json_or_none(self.file(self.SUMMARY))

    def points_or_none(self):
        return read_json_or_none(self.file(self.POINTS))

    def history(self) -> dict[str, np.ndarray]:
        """Every column of ``history.npz`` as an array."""
        path = self.file(self.HISTORY)
        try:
            with np.load(path, allow_pickle=False) as npz:
                return {k: np.array(npz[k]) for k in npz.files}
        except FileNotFoundError:
            raise FileFormatError(f"{path}: no such file") from None
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
            raise FileFormatError(f"{path}: cannot read it ({type(err).__name__}: {err})") \
                from None

    def history_or_none(self) -> dict[str, np.ndarray] | None:
        try:
            return self.history()
        except FileFormatError:
            return None

    # -- writing ------------------------------------------------------------------------
    def write_run(self, data: dict) -> None:
        write_json(self.file(self.RUN), data)

    def write_summary(self, summary: dict) -> None:
        write_json(self.file(self.SUMMARY), summary)

    def write_points(self, points: list) -> None:
        write_json(self.file(self.POINTS), points)

    def write_history(self, history: History) -> None:
        write_history(self.path, history)

    def save_checkpoint(self, aero_blob: bytes, structure_blob: bytes,
                        master: dict[str, np.ndarray], meta: dict) -> Path:
        """The resume checkpoint, as one unit; the one it replaces, if intact, is kept as
        ``checkpoint.prev``."""
        return save_checkpoint(self.checkpoint_folder, aero_blob, structure_blob, master,
                               meta, keep_previous=True)

    def save_failure_state(self, aero_blob: bytes, structure_blob: bytes,
                           master: dict[str, np.ndarray], meta: dict) -> Path:
        """A checkpoint of the last accepted state before a failed step, in
        ``failure_state/`` (the resume checkpoint stays as it was)."""
        return save_checkpoint(self.failure_folder, aero_blob, structure_blob, master, meta)

    def load_checkpoint(self, folder: Path | None = None) -> tuple[bytes, bytes, dict, dict]:
        """The checkpoint in ``folder`` (default ``checkpoint/``), verified
        (:func:`load_checkpoint`)."""
        return load_checkpoint(self.checkpoint_folder if folder is None else Path(folder))

    def resume_checkpoint(self, folder: Path | None = None) -> tuple[bytes, bytes, dict,
                                                                      dict]:
        """The checkpoint a ramp resumes from: ``folder`` (default ``checkpoint/``),
        verified and checked for what a resume needs (:func:`check_resumable`). A
        :class:`CheckpointError` for a missing or refused one says which older intact
        checkpoint of this folder exists, if any (its ``older``), and never uses it."""
        folder = self.checkpoint_folder if folder is None else Path(folder)
        try:
            loaded = load_checkpoint(folder)
            check_resumable(folder, loaded[2], loaded[3])
            return loaded
        except CheckpointError as err:
            message = str(err)
            if err.missing and folder == self.checkpoint_folder:
                message = (f"{self.path}: no checkpoint yet (one is written when a speed "
                           f"is completed)" if self.intact_checkpoint(folder) is None else
                           f"{folder}: missing (the run stopped as it replaced it)")
            raise self.refusal(message, exclude=folder, missing=err.missing) from None

    def refusal(self, message: str, exclude: Path | None = None,
                missing: bool = False) -> CheckpointError:
        """A :class:`CheckpointError` of ``message`` that names the newest intact
        checkpoint of this folder other than ``exclude`` (a resumable one: ``checkpoint/``
        or ``checkpoint.prev/``), or says there is none."""
        older = self.intact_checkpoint(exclude)
        if older is not None:
            _, _, _, meta = load_checkpoint(older)
            message += (f"; an older intact checkpoint is {older} ({len(meta['points'])} "
                        f"speed(s) done, t = {float(meta['t']):.6g} s)")
        elif not missing:
            message += "; no older intact checkpoint"
        return CheckpointError(message, older=older, missing=missing)

    def intact_checkpoint(self, exclude: Path | None = None) -> Path | None:
        """The newest resumable checkpoint folder other than ``exclude``, or None."""
        for folder in (self.checkpoint_folder, previous_folder(self.checkpoint_folder)):
            if exclude is not None and folder.resolve() == Path(exclude).resolve():
                continue
            try:
                _, _, master, meta = load_checkpoint(folder)
                check_resumable(folder, master, meta)
            except CheckpointError:
                continue
            return folder
        return None
