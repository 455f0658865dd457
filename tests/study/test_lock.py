"""One writer per study folder (master/study/lock.py)."""

from __future__ import annotations

import os

import pytest
from study_fakes import _grid_named, _run

from master.study import lock
from master.study.grid import StudyError


def test_a_second_study_on_the_same_folder_is_refused_and_a_stale_lock_taken_over(tmp_path):
    import subprocess
    import sys
    cases = _grid_named("corotational-fixed-a0")
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / lock.LOCK_NAME).write_text(f"{holder.pid}\n")
        with pytest.raises(StudyError, match=rf"another aefmu study \(pid {holder.pid}\)"):
            _run(cases, tmp_path)
        assert not (tmp_path / "cases" / "corotational-fixed-a0").exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is stale, taken over and released at the end
    result = _run(cases, tmp_path)
    assert result.ran == ["corotational-fixed-a0"]
    assert not (tmp_path / lock.LOCK_NAME).exists()


def test_a_lock_being_created_is_not_taken_for_a_stale_one(tmp_path):
    (tmp_path / lock.LOCK_NAME).write_text("")      # created, its pid not yet written
    with pytest.raises(StudyError, match="another aefmu study \\(starting\\)"):
        _run(_grid_named("corotational-fixed-a0"), tmp_path)


def test_a_worker_sees_the_study_folder_by_its_lock(tmp_path):
    with pytest.raises(StudyError, match="not visible here.*file system shared"):
        lock.check_study_folder(tmp_path)
    with lock.StudyLock(tmp_path):
        lock.check_study_folder(tmp_path)
        assert sorted(p.name for p in tmp_path.iterdir()) == [lock.LOCK_NAME]  # no probe
        if os.geteuid() != 0:                    # root writes anywhere
            tmp_path.chmod(0o500)
            try:
                with pytest.raises(StudyError, match="cannot write to the study folder"):
                    lock.check_study_folder(tmp_path)
            finally:
                tmp_path.chmod(0o700)
