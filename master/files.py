"""Files on disk: one atomic writer, one JSON reader and writer, one rule for numbers that
JSON cannot hold.

Every results file of the master is written through :func:`atomic_write` (a temporary
name beside the target, flushed and synced, then renamed over it), so an interrupted run
leaves each file either as it was or complete. :func:`write_json` writes non-finite floats
(NaN, inf) as ``null``, the one rule for every JSON file the master writes; numpy scalars
and arrays become plain numbers and lists.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from master.errors import AefmuError


class FileFormatError(AefmuError, ValueError):
    """A file the master reads back is missing, unreadable or not what it should be; the
    message names the file and what is wrong."""


def atomic_write(path: str | Path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` so that a reader sees the old file or the whole new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as fh:
        fh.write(data.encode() if isinstance(data, str) else data)
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)


def json_safe(value: Any) -> Any:
    """A copy that JSON holds exactly: non-finite floats become None, numpy scalars and
    arrays plain numbers and lists, tuples lists."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return [json_safe(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(data: Any) -> str:
    """The master's JSON text of ``data`` (see :func:`json_safe`), newline-terminated."""
    return json.dumps(json_safe(data), indent=1, allow_nan=False) + "\n"


def write_json(path: str | Path, data: Any) -> None:
    """``data`` as JSON at ``path``, atomically, non-finite numbers as null."""
    atomic_write(path, dumps(data))


def read_json(path: str | Path) -> Any:
    """The JSON at ``path``; :class:`FileFormatError` naming the file when it is missing,
    unreadable or not JSON."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileFormatError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise FileFormatError(f"{path}: cannot read it ({err})") from None
    try:
        return json.loads(text)
    except ValueError as err:
        raise FileFormatError(f"{path}: not valid JSON ({err})") from None


def read_json_or_none(path: str | Path) -> Any:
    """The JSON at ``path``, or None where it is missing or unreadable (for collecting what
    a folder holds, where an absent file is an answer, not an error)."""
    try:
        return read_json(path)
    except FileFormatError:
        return None
