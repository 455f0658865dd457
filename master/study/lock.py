"""One writer per study folder: ``<out>/.study.lock`` holds the pid of the study that
writes the folder; a second study on it is refused, a stale lock (its process gone) taken
over. The lock file also marks the folder for the workers: a worker that does not see it
under the output folder is not looking at the study's folder (:func:`check_study_folder`).
"""

from __future__ import annotations

import math
import os
import socket
import time
from pathlib import Path

from master.study.grid import StudyError

LOCK_NAME = ".study.lock"


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:              # exists, owned by someone else
        return True
    return True


class StudyLock:
    """An exclusive claim on a study folder, ``<out>/.study.lock`` holding the owner's pid.

    Two studies writing one folder would run the same case twice and overwrite each
    other's summaries and report. A lock whose process is gone (a killed study) is taken
    over; one held by this process is re-entered (the command holds it around
    :func:`run_study`, which takes it too).
    """

    def __init__(self, out: Path) -> None:
        self.path = Path(out) / LOCK_NAME
        self.owned = False

    def _holder(self) -> int | None:
        try:
            return int(self.path.read_text().split()[0])
        except (OSError, ValueError, IndexError):
            return None

    def _age(self) -> float:
        try:
            return time.time() - self.path.stat().st_mtime
        except OSError:
            return math.inf

    def __enter__(self) -> "StudyLock":
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise StudyError(f"--out {self.path.parent}: cannot create the folder: "
                             f"{err.strerror}") from None
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pid = self._holder()
                if pid == os.getpid():
                    return self
                if pid is None and self._age() < 5.0:
                    pid = -1                                 # just created, pid not written
                if pid == -1 or (pid is not None and _process_alive(pid)):
                    raise StudyError(
                        f"--out {self.path.parent}: another aefmu study "
                        f"({'starting' if pid == -1 else f'pid {pid}'}) is "
                        f"writing to this folder; wait for it, stop it, or use another "
                        f"--out (if no such study runs, delete {self.path})") from None
                self.path.unlink(missing_ok=True)          # stale: its process is gone
                continue
            with os.fdopen(fd, "w") as stream:
                stream.write(f"{os.getpid()}\n")
            self.owned = True
            return self
        raise StudyError(f"--out {self.path.parent}: cannot take {self.path}")

    def __exit__(self, *exc) -> None:
        if self.owned:
            self.path.unlink(missing_ok=True)
            self.owned = False


def check_study_folder(out: Path) -> None:
    """Refuse, in a worker, to run a case into ``out`` unless ``out`` is the study's folder
    as the process that started the study sees it (it holds the study's lock) and this
    worker can write there: a worker on another machine must see the output folder on a
    shared file system, else the case's files would land on its own disk, apart from the
    study's."""
    out = Path(out)
    host = socket.gethostname()
    if not (out / LOCK_NAME).is_file():
        raise StudyError(
            f"worker on {host}: the study folder {out} is not visible here (no "
            f"{out / LOCK_NAME}): the workers need the output folder on a file system "
            f"shared with the machine that runs aefmu study (or run without --scheduler)")
    probe = out / f".write_probe_{host}_{os.getpid()}"
    try:
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise StudyError(f"worker on {host}: cannot write to the study folder {out} "
                         f"({err.strerror or err}): the workers need write access to the "
                         f"output folder") from None
