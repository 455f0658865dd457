"""Ramp folders with checkpoints for the tests of checkpoint integrity and resume
(tests/experiments/test_checkpoint_integrity.py, tests/cli/test_cli_resume.py): the coarse
wing's ramp of three 0.03 s speeds (tests/fmu_fixtures.py), uninterrupted and stopped at
its third speed, and copies of the stopped one to damage."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from fmu_fixtures import TEST_CONFIG
from master.coupling.engine import CouplingSettings
from master.experiments.case import Case
from master.experiments.folder import RunFolder
from master.experiments.ramp import Ramp, RampOptions

CASE = Case(alpha_deg=1.0)
OPTIONS = RampOptions(speeds=(18.0, 20.0, 22.0), dwell=0.03, min_dwell=0.03,
                      check_interval=0.01)
SETTINGS = CouplingSettings(tol=1e-6)


@pytest.fixture(scope="module")
def fmus(shell_fmu, aero_fmu):
    """The test build's two FMUs (the importing module imports ``shell_fmu`` and
    ``aero_fmu`` from fmu_fixtures)."""
    return {"shell_structure": shell_fmu, "vlm_aero": aero_fmu}


@pytest.fixture(scope="module")
def runs(fmus, tmp_path_factory):
    """The coarse wing's ramps of :func:`ramps`, once per module."""
    return ramps(fmus, tmp_path_factory)


def ramp(out: Path, fmus: dict) -> Ramp:
    return Ramp(TEST_CONFIG, CASE, OPTIONS, SETTINGS, out, fmus=fmus)


class Interrupt(Exception):
    pass


def interrupted_at(out: Path, fmus: dict, speed: float) -> None:
    """A ramp into ``out`` stopped as the hold at ``speed`` begins."""
    part = ramp(out, fmus)
    original_hold = part._hold

    def hold_then_stop(U, branch):
        if U == speed:
            raise Interrupt
        original_hold(U, branch)

    part._hold = hold_then_stop
    with pytest.raises(Interrupt):
        part.run()


_cache: dict[str, dict] = {}


def ramps(fmus: dict, tmp_path_factory) -> dict:
    """An uninterrupted ramp (``whole``: its summary, ``whole_dir``: its folder), and the
    folder of one stopped at the third speed (``part``: its checkpoint after the second
    speed, its checkpoint.prev after the first); run once per test session."""
    if "runs" not in _cache:
        root = tmp_path_factory.mktemp("checkpoints")
        whole = ramp(root / "whole", fmus).run()
        interrupted_at(root / "part", fmus, 22.0)
        _cache["runs"] = {"whole": whole, "whole_dir": root / "whole", "part": root / "part"}
    return _cache["runs"]


def stopped_run(runs, tmp_path: Path, legacy: bool = False) -> Path:
    """A copy of the interrupted ramp's folder; with ``legacy`` its checkpoint as the
    earlier version wrote it (meta.json without a manifest, no checkpoint.prev)."""
    out = tmp_path / "run"
    shutil.copytree(runs["part"], out)
    if legacy:
        shutil.rmtree(out / "checkpoint.prev")
        meta_path = out / "checkpoint" / "meta.json"
        meta = json.loads(meta_path.read_text())
        del meta["format"], meta["parts"]
        meta_path.write_text(json.dumps(meta, indent=1))
    return out


def truncate(path: Path, size: int) -> None:
    """``truncate -s size path``, shortened to half the file where it is smaller (the
    coarse wing's files are smaller than the paper's)."""
    os.truncate(path, min(size, path.stat().st_size // 2))


def assert_same_results(whole: dict, resumed: dict, whole_dir: Path, out: Path) -> None:
    keys = [k for k in whole["points"][0] if k != "subiterations_mean"]
    assert len(whole["points"]) == len(resumed["points"])
    for p_whole, p_resumed in zip(whole["points"], resumed["points"]):
        for k in keys:
            assert p_whole[k] == p_resumed[k], k
    a, b = RunFolder(whole_dir).history(), RunFolder(out).history()
    for k in ("t", "tip_uz", "tip_vz", "lift"):
        np.testing.assert_array_equal(a[k], b[k])
