"""master.experiments.folder: the one reader and writer of a run folder."""

import numpy as np
import pytest

from master.coupling.engine import FIELDS, TIP_CHANNELS, StepRecord
from master.experiments.folder import History, RunFolder
from master.files import FileFormatError


def _record(t: float) -> StepRecord:
    return StepRecord(t=t, h=5e-4, U=20.0, iterations=2, rejections=0,
                      tips={k: t * (i + 1) for i, k in enumerate(TIP_CHANNELS)},
                      lift=1.5, residuals={f: 1e-7 for f in FIELDS})


def test_a_run_folder_reads_back_what_it_wrote(tmp_path):
    folder = RunFolder(tmp_path / "run")
    assert not folder.is_run() and folder.summary_or_none() is None
    folder.write_run({"options": {"speeds": [20.0]}})
    folder.write_summary({"flutter_speed": float("nan"), "points": []})
    folder.write_points([{"U": 20.0}])
    history = History()
    for k in range(3):
        history.append(_record(k * 5e-4))
    folder.write_history(history)
    assert folder.is_run() and folder.has_summary() and folder.has_history()
    assert folder.run_options() == {"options": {"speeds": [20.0]}}
    assert folder.summary() == {"flutter_speed": None, "points": []}
    assert folder.points() == [{"U": 20.0}]
    h = folder.history()
    np.testing.assert_array_equal(h["t"], [0.0, 5e-4, 1e-3])
    np.testing.assert_array_equal(h["tip_uz"], history.array("tip_uz"))
    assert (folder.path / "tip.csv").is_file() and (folder.path / "diagnostics.csv").is_file()


def test_a_checkpoint_round_trips(tmp_path):
    folder = RunFolder(tmp_path)
    assert not folder.has_checkpoint()
    folder.save_checkpoint(b"aero", b"shell", {"x": np.arange(3.0)}, {"speed_index": 1})
    assert folder.has_checkpoint()
    aero, shell, master, meta = folder.load_checkpoint()
    assert (aero, shell, meta) == (b"aero", b"shell", {"speed_index": 1})
    np.testing.assert_array_equal(master["x"], np.arange(3.0))


def test_a_damaged_history_is_refused_with_its_file_name(tmp_path):
    folder = RunFolder(tmp_path)
    (tmp_path / "history.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(FileFormatError, match="history.npz"):
        folder.history()
    assert folder.history_or_none() is None
