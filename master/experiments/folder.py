"""Results on disk: time histories, per-step diagnostics, checkpoints for resume.

Everything is written atomically (to a temporary name, then renamed), so a run that is
interrupted — Ctrl-C or a killed process — leaves every file it wrote readable:

``history.npz``      every accepted step: t, h, U, branch, tip channels, lift,
                     subiterations, rejections, final residual per field
``tip.csv``          the tip channels (t, U, tip_ux, tip_uy, tip_uz, tip_vz, tip_az, lift)
``diagnostics.csv``  per step: t, h, U, subiterations, rejections, residual_uz/vz/p
``checkpoint/``      the FMU states (serialized), the master's history and the schedule
                     position after the last completed speed (``aefmu ramp --resume``)
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

from master.coupling.engine import FIELDS, TIP_CHANNELS, StepRecord

HISTORY_KEYS = ("t", "h", "U", "branch", "iterations", "rejections") + TIP_CHANNELS + (
    "lift",) + tuple(f"residual_{f}" for f in FIELDS)


def atomic_write(path: Path, data: bytes | str) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as fh:
        fh.write(data.encode() if isinstance(data, str) else data)
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)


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


def write_json(path: Path, data) -> None:
    atomic_write(path, json.dumps(data, indent=1, allow_nan=False) + "\n")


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
    meta = json.loads(meta_path.read_text())
    with np.load(folder / "master.npz", allow_pickle=False) as npz:
        master = {k: np.array(npz[k]) for k in npz.files}
    return ((folder / "aero.state").read_bytes(), (folder / "structure.state").read_bytes(),
            master, meta)
