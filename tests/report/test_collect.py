"""What the report reads from a study folder (master.report.collect): results.json's
contract, the time history of Figs. 18-20 and its decimated copy."""

from __future__ import annotations

import json

import numpy as np
import pytest

from master.experiments.folder import RunFolder
from master.report.collect import FLUTTER_KEYS, RAMP_KEYS, speed_holds, tip_history

from study_fakes import *  # noqa: F401,F403 - the full_study fixture
from study_fakes import THICKNESS, VERDICTS  # noqa: F401


def test_results_json_has_the_contract_shape(full_study):
    out, result = full_study
    results = json.loads((out / "results.json").read_text())
    # the contract's keys, and the extensions of issue 22: the integrator candidates and
    # the robustness cases (empty lists where the study folder holds none); of issue 23:
    # the LCO at three steps (None where the folder holds none)
    assert set(results) == {"cases", "flutter_analysis", "convergence", "wall_seconds",
                            "integrators", "robustness", "resolution", "lco_steps"}
    assert results["integrators"] == [] and results["robustness"] == []
    assert results["lco_steps"] is None
    # issue 23's resolution: the steps and meshes the cases ran at (here the default wing)
    assert results["resolution"] == {"aero_dt": 2.5e-4, "structure_dt": 2.5e-4,
                                     "n_chord_elements": 33, "lattice": [30, 30],
                                     "wake_chords": 4.0}
    assert len(results["cases"]) == 15 and len(results["flutter_analysis"]) == 17
    for c in results["cases"]:
        assert set(c) == set(RAMP_KEYS) | {"name", "error"}
        assert c["error"] is None
        assert set(c["points"][0]) == {"U", "branch", "mean_tip_uz", "tip_vz_amplitude",
                                       "tip_uz_amplitude_over_h", "frequency_hz",
                                       "inplane_frequency_hz", "damping_ratio",
                                       "subiterations_mean", "rejected_steps"}
    for f in results["flutter_analysis"]:
        assert set(f) == set(FLUTTER_KEYS) | {"name", "error", "primary", "crossings",
                                              "dt_extrapolated"}
        assert f["dt_extrapolated"] is None     # the fake analyses have no time-step study
    runs = json.loads((out / "study_runs.json").read_text())
    assert set(runs[0]["task_wall_seconds"]) == {c["name"] for c in results["cases"]} | {
        f"flutter {f['name']}" for f in results["flutter_analysis"]}
    assert "Task wall time (summed over workers and attempts)" in \
        (out / "README.md").read_text()
    assert results["wall_seconds"] == pytest.approx(sum(r["wall_seconds"] for r in runs),
                                                    abs=1e-3)
    simulated = sum(c["simulated_seconds"] for c in results["cases"])
    assert (f"The 15 finished cases simulated {simulated:.1f} s of flight in 15 s of worker "
            f"time: 0 s of wall time per simulated second") in (out / "README.md").read_text()
    # each ramp is centred on its flutter analysis's onset
    a2 = next(c for c in results["cases"] if c["name"] == "von_karman-fixed-a2")
    ups = [p["U"] for p in a2["points"] if p["branch"] == "up"]
    assert ups[0] == pytest.approx(0.8 * 57.0) and ups[-1] == pytest.approx(1.2 * 57.0)


def test_the_time_history_marks_each_smooth_speed_change_once(tmp_path):
    """A ramp's recorded U changes over consecutive samples (``--transition``): one speed
    each, marked where its change began, with the speed it reached; a step is one sample;
    a history cut at a speed starts where the change to it began."""
    U = np.array([20.0] * 4 + [20.2, 20.8] + [21.0] * 4 + [22.0] * 3)
    assert speed_holds(U) == [(0, 0), (4, 6), (10, 10)]
    t = 0.01 * np.arange(1, len(U) + 1)
    zeros = np.zeros_like(t)
    np.savez(tmp_path / "history.npz", t=t, U=U, tip_ux=zeros, tip_uy=zeros, tip_uz=zeros)
    h = tip_history(RunFolder(tmp_path).history())
    assert h["steps"] == [(0.01, 20.0), (0.05, 21.0), (0.11, 22.0)]
    h = tip_history(RunFolder(tmp_path).history(), from_speed=21.0)
    assert h["t"][0] == pytest.approx(0.05) and h["U"][0] == 20.2
    assert h["steps"] == [(pytest.approx(0.05), 21.0), (pytest.approx(0.11), 22.0)]
    assert tip_history(RunFolder(tmp_path).history(), from_speed=23.0) is None


def _smooth_ramp(speeds, samples_per_hold=400, samples_per_change=25, dt=5e-4):
    """A recorded ramp's columns: holds at ``speeds`` joined by smooth (cosine) changes,
    tip channels oscillating at 16 Hz."""
    U = [np.full(samples_per_hold, speeds[0])]
    for a, b in zip(speeds[:-1], speeds[1:]):
        s = np.arange(1, samples_per_change + 1) / samples_per_change
        U += [a + (b - a) * 0.5 * (1 - np.cos(np.pi * s)), np.full(samples_per_hold, b)]
    U = np.concatenate(U)
    t = dt * np.arange(1, len(U) + 1)
    return {"t": t, "h": np.full_like(t, dt), "U": U,
            "tip_ux": -1e-3 * np.sin(2 * np.pi * 32 * t),
            "tip_uy": 2e-3 * np.sin(2 * np.pi * 16 * t + 0.3),
            "tip_uz": 0.05 + 0.02 * np.sin(2 * np.pi * 16 * t)}


def test_the_decimated_history_marks_the_same_speeds_from_the_same_sample():
    from master.report.collect import decimate_history

    columns = _smooth_ramp((18.0, 19.5, 21.0, 22.5, 24.0))
    full = tip_history(columns, from_speed=21.0)
    kept = decimate_history(columns, 21.0, max_samples=100)
    cut = tip_history(kept, from_speed=21.0)
    assert cut["steps"] == full["steps"] and len(full["steps"]) == 3
    assert cut["t"][0] == full["t"][0] and cut["t"][-1] == full["t"][-1]
    # every 13th sample or so, and each kept sample is one of the full history's
    assert 100 <= len(kept["t"]) <= 100 + 3 * 5
    index = np.searchsorted(columns["t"], kept["t"])
    for k in ("U", "tip_ux", "tip_uy", "tip_uz"):
        assert np.array_equal(kept[k], columns[k][index])
    # it starts one sample before the change to 21 m/s began
    assert kept["U"][0] == 19.5 and kept["U"][1] > 19.5
    assert decimate_history(columns, 25.0) is None


def test_the_time_history_file_is_written_from_the_full_history(tmp_path):
    from master.report.collect import (TIME_HISTORY_FILE, TIME_HISTORY_SAMPLES, time_history,
                                       write_time_history)
    from master.study.grid import TIME_HISTORY_CASE

    assert time_history(tmp_path) == (None, None)
    columns = _smooth_ramp((18.41, 19.95, 21.0, 22.5, 24.0, 25.5, 27.0, 28.5),
                           samples_per_hold=1200)
    case = tmp_path / "cases" / TIME_HISTORY_CASE
    case.mkdir(parents=True)
    np.savez(case / "history.npz", **columns)
    found, source = time_history(tmp_path)
    assert source == f"cases/{TIME_HISTORY_CASE}/history.npz"
    path = write_time_history(tmp_path, found)
    assert path == tmp_path / TIME_HISTORY_FILE
    lines = path.read_text().splitlines()
    assert lines[0] == "t,U,tip_ux,tip_uy,tip_uz"
    assert len(lines) - 1 <= TIME_HISTORY_SAMPLES + 3 * 8
    assert path.stat().st_size < 300_000
    # without the full history the report reads the file, to the same figure
    (case / "history.npz").unlink()
    from_file, source = time_history(tmp_path)
    assert source == TIME_HISTORY_FILE
    full, cut = tip_history(columns, 21.0), tip_history(from_file, 21.0)
    assert [u for _, u in cut["steps"]] == [u for _, u in full["steps"]]
    assert [t for t, _ in cut["steps"]] == pytest.approx([t for t, _ in full["steps"]],
                                                         abs=1e-12)
    for k in ("tip_ux", "tip_uy", "tip_uz"):         # within 0.5 % of the range drawn
        assert np.interp(full["t"], cut["t"], cut[k]) == pytest.approx(
            full[k], abs=0.005 * np.ptp(full[k]))
    # a full history that does not reach the figure's speeds leaves no file behind
    short = {k: v[:2000] for k, v in columns.items()}          # 18.41 and 19.95 m/s
    assert write_time_history(tmp_path, short) is None
    assert not path.exists() and time_history(tmp_path) == (None, None)


def test_an_unreadable_time_history_file_is_none(tmp_path):
    from master.report.collect import read_time_history_file

    assert read_time_history_file(tmp_path / "missing.csv") is None
    (tmp_path / "a.csv").write_text("t,U,tip_ux\n0.1,20,0\n")        # a column missing
    assert read_time_history_file(tmp_path / "a.csv") is None
    (tmp_path / "b.csv").write_text("t,U,tip_ux,tip_uy,tip_uz\n0.1,20,x,0,0\n")
    assert read_time_history_file(tmp_path / "b.csv") is None


def test_the_report_keeps_the_decimated_history_beside_it(full_study):
    from master.report.collect import TIME_HISTORY_FILE

    out, result = full_study
    assert result.report["time_history"] == out / TIME_HISTORY_FILE
    assert (out / TIME_HISTORY_FILE).read_text().startswith("t,U,tip_ux,tip_uy,tip_uz\n")
