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
``failure_state/``   the same, of the last accepted step before a coupled step failed
"""

from __future__ import annotations

import csv
import io
import zipfile
from pathlib import Path

import numpy as np

from master.coupling.engine import FIELDS, TIP_CHANNELS, StepRecord
from master.files import FileFormatError, atomic_write, read_json, read_json_or_none, write_json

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


def save_checkpoint(folder: Path, aero_blob: bytes, structure_blob: bytes,
                    master: dict[str, np.ndarray], meta: dict) -> Path:
    """Write a checkpoint folder (meta.json last: a checkpoint without it is incomplete)."""
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write(folder / "aero.state", aero_blob)
    atomic_write(folder / "structure.state", structure_blob)
    buffer = io.BytesIO()
    np.savez(buffer, **master)
    atomic_write(folder / "master.npz", buffer.getvalue())
    write_json(folder / "meta.json", meta)
    return folder


def load_checkpoint(folder: Path) -> tuple[bytes, bytes, dict, dict]:
    meta_path = folder / "meta.json"
    if not meta_path.is_file():
        raise FileNotFoundError(f"{folder}: no complete checkpoint (meta.json missing)")
    meta = read_json(meta_path)
    with np.load(folder / "master.npz", allow_pickle=False) as npz:
        master = {k: np.array(npz[k]) for k in npz.files}
    return ((folder / "aero.state").read_bytes(), (folder / "structure.state").read_bytes(),
            master, meta)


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
        return save_checkpoint(self.checkpoint_folder, aero_blob, structure_blob, master,
                               meta)

    def save_failure_state(self, aero_blob: bytes, structure_blob: bytes,
                           master: dict[str, np.ndarray], meta: dict) -> Path:
        """A checkpoint of the last accepted state before a failed step, in
        ``failure_state/`` (the resume checkpoint stays as it was)."""
        return save_checkpoint(self.failure_folder, aero_blob, structure_blob, master, meta)

    def load_checkpoint(self) -> tuple[bytes, bytes, dict, dict]:
        return load_checkpoint(self.checkpoint_folder)
