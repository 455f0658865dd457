"""The study's report (master.report) over a whole fake study: results.json's contract,
the claims' verdicts, the sections and figures."""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import math
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from master.study import run as study
from master.report.report import FLUTTER_KEYS, RAMP_KEYS, claims, write_report
from master.study.executors import make_executor
from master.study.grid import (CaseSpec, StudyError, case_grid, ramp_speeds, select_cases,
                               with_speeds)
from master.study.run import run_study

from study_fakes import *  # noqa: F401,F403
from study_fakes import THICKNESS, VERDICTS, _run, full_study  # noqa: F401


def test_results_json_has_the_contract_shape(full_study):
    out, result = full_study
    results = json.loads((out / "results.json").read_text())
    assert set(results) == {"cases", "flutter_analysis", "convergence", "wall_seconds"}
    assert len(results["cases"]) == 15 and len(results["flutter_analysis"]) == 17
    for c in results["cases"]:
        assert set(c) == set(RAMP_KEYS) | {"name", "error"}
        assert c["error"] is None
        assert set(c["points"][0]) == {"U", "branch", "mean_tip_uz", "tip_vz_amplitude",
                                       "tip_uz_amplitude_over_h", "frequency_hz",
                                       "inplane_frequency_hz", "damping_ratio",
                                       "subiterations_mean", "rejected_steps"}
    for f in results["flutter_analysis"]:
        assert set(f) == set(FLUTTER_KEYS) | {"name", "error", "primary", "crossings"}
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


def test_the_cost_split_of_a_saved_coupled_benchmark_is_reported(full_study, tmp_path):
    out, _ = full_study
    folder = tmp_path / "study"
    shutil.copytree(out, folder)
    bench = {"case": {"alpha_deg": 4.0, "bc": "fixed", "U": 28.0, "tol": 1e-6,
                      "n_chord_elements": 33},
             "schemes": [{"method": "iqn-ils", "subiterations_mean": 3.0,
                          "wall_seconds_per_simulated_second": 100.0,
                          "wall_per_simulated_second_split": {"aero": 25.0, "structure": 60.0,
                                                              "exchange": 10.0,
                                                              "master": 5.0}}]}
    (folder / "benchmark_coupled.json").write_text(json.dumps(bench))
    write_report(folder, draw_figures=False)
    text = (folder / "README.md").read_text()
    assert ("one simulated second costs 100.0 s of wall time on one core: structure 60 s "
            "(60 %), aero 25 s (25 %), exchange 10 s (10 %), master 5 s (5 %)") in text


def test_every_claim_has_a_computed_verdict(full_study):
    out, _ = full_study
    results = json.loads((out / "results.json").read_text())
    rows = {r["claim"]: r for r in claims(results)}
    readme = (out / "README.md").read_text()
    for claim, row in rows.items():
        assert claim in readme
        assert row["verdict"].split(" (")[0] in VERDICTS, row
    v = {k: r["verdict"] for k, r in rows.items()}
    # the synthetic wing was built to agree with the paper everywhere but two places
    assert v["corotational: flutter speed vs root in-plane condition"] == "agree"
    assert v["corotational: LCO amplitude vs root in-plane condition"] == "agree"
    assert v["corotational: fixed/springs LCO difference against α"] == "agree"
    assert v["von_karman: flutter speed vs root in-plane condition"] == "agree"
    # von Kármán fixed and springs ramps share no speed: compared against U/U_f
    assert v["von_karman: LCO amplitude vs root in-plane condition"] == "agree"
    assert rows["von_karman: LCO amplitude vs root in-plane condition"]["ours"] == \
        f"α = 2°: {100 * (1 - 0.5 * 24 * 1.025 / (0.5 * 57)):.1f} % (against U/U_f)"
    assert v["von Kármán, fixed, α = 1°: flutter speed"].startswith("agree (ramp")
    assert v["von Kármán, fixed, α = 2°: flutter frequency"].startswith("agree (ramp")
    assert v["von Kármán, fixed, α > 2°: flutter speed"] == "agree"
    assert v["corotational, fixed, α = 4°: flutter speed implied by Fig. 18's caption"] == \
        "agree (ramp)"
    assert v["LCO amplitude against speed"] == "agree"
    assert v["LCO frequency against speed"] == "agree"
    assert v["corotational: in-plane vs out-of-plane tip frequency"] == "agree"
    assert v["von_karman: in-plane vs out-of-plane tip frequency"] == "agree"
    assert v["subiterations per step"] == "disagree (fewer than the paper)"
    assert "2.20" in rows["subiterations per step"]["ours"]
    for section in ("Structural mesh", "VLM mesh", "Time step", "Wake length",
                    "Spring stiffness", "load transfer"):
        assert section in readme
    assert "Attar, Dowell & White" in readme and "../shared" not in readme
    assert "not computed" in readme          # convergence data: none in this folder
    # the synthetic flutter analyses have one unstable branch; ramps went up and down
    assert "No linearised analysis shows a second unstable branch." in readme
    assert "None of the 15 cases ramped down" in readme


def test_verdicts_follow_the_numbers(full_study, tmp_path):
    out, _ = full_study
    results = json.loads((out / "results.json").read_text())
    for c in results["cases"]:
        if c["name"] == "von_karman-fixed-a1":
            c["flutter_speed"] = 36.0 * 1.15          # 15 % off the paper's 36 m/s
        if c["name"] == "corotational-springs-a2":
            c["flutter_speed"] *= 1.3                 # the root condition matters now
    v = {r["claim"]: r["verdict"] for r in claims(results)}
    assert v["von Kármán, fixed, α = 1°: flutter speed"] == "disagree (ramp: +15.0 %)"
    assert v["corotational: flutter speed vs root in-plane condition"] == "disagree"
    empty = {"cases": [], "flutter_analysis": [], "convergence": {}, "wall_seconds": 0}
    assert {r["verdict"] for r in claims(empty)} == {"not computed"}


def test_convergence_data_fills_its_section(full_study, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(full_study[0], out)
    conv = {"time_step": {"parameter": "structural substep (s)", "note": "alpha 4, fixed",
                          "rows": [{"value": 5e-4, "flutter_speed": 27.4,
                                    "lco_amplitude": 1.0},
                                   {"value": 1e-4, "flutter_speed": 27.1,
                                    "lco_amplitude": 0.98}]}}
    (out / "convergence.json").write_text(json.dumps(conv))
    written = write_report(out, thickness=THICKNESS, draw_figures=False)
    readme = written["readme"].read_text()
    results = json.loads(written["results"].read_text())
    assert results["convergence"] == conv
    assert "structural substep (s)" in readme
    assert f"primary onset {100 * (27.1 - 27.4) / 27.1:+.2f} %" in readme
    assert f"LCO amplitude {100 * (0.98 - 1.0) / 0.98:+.2f} %" in readme
    assert "alpha 4, fixed" in readme
    assert readme.count("not computed.") == 7   # the other seven studies


def test_lco_harmonics_section_lists_the_points_that_record_them(full_study, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(full_study[0], out)
    name = "corotational-fixed-a4"
    summary = json.loads((out / "cases" / name / "summary.json").read_text())
    points = [dict(p, state="lco" if p["tip_vz_amplitude"] else "damped",
                   tip_vz_harmonics=[0.8 * p["tip_vz_amplitude"], 0.01,
                                     0.3 * p["tip_vz_amplitude"]]
                   if p["tip_vz_amplitude"] else None) for p in summary["points"]]
    (out / "cases" / name / "points.json").write_text(json.dumps(points))
    readme = write_report(out, thickness=THICKNESS, draw_figures=False)["readme"].read_text()
    section = readme.split("## LCO tip-velocity amplitude and its harmonics")[1]
    row = next(line for line in section.splitlines() if line.startswith(f"| {name} "))
    lco = [p for p in points if p["tip_vz_harmonics"]]
    assert lco and row.count(" / ") == 2 * len(lco)
    first = lco[0]
    assert (f"{first['U']:g}: {first['tip_vz_amplitude']:.4g} / "
            f"{first['tip_vz_harmonics'][0]:.4g} / {first['tip_vz_harmonics'][2]:.4g}") in row
    # the other cases record none: they have no row
    assert "| corotational-fixed-a0 " not in section.split("## ")[0]


def test_mechanism_section_from_the_deformed_state_frequencies(full_study, tmp_path):
    from master.report.report import first_bending_torsion
    assert first_bending_torsion([3.0, 5.0, 9.0], ["in-plane", "bending", "torsion"]) \
        == (5.0, 9.0)
    assert first_bending_torsion([3.0, 5.0], ["mixed", "mixed"]) == (3.0, 5.0)
    out = tmp_path / "copy"
    shutil.copytree(full_study[0], out)
    mech = {"U": 22.0, "rows": [
        {"theory": "corotational", "bc": "fixed", "alpha_deg": a, "U": 22.0,
         "tip_uz_over_h": 10.0 * a, "frequencies_hz": [4.0, 15.0 + a, 30.0],
         "shapes": ["bending", "torsion", "bending"]} for a in (0.0, 4.0)]}
    (out / "mechanism.json").write_text(json.dumps(mech))
    readme = write_report(out, thickness=THICKNESS, draw_figures=False)["readme"].read_text()
    assert "| corotational | fixed | 4 | 40.00 | 4.00 | 19.00 | 15.00 |" in readme


def test_a_companion_study_is_set_beside_the_main_one(full_study, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(full_study[0], out)
    main = json.loads((out / "results.json").read_text())
    case = next(c for c in main["cases"] if c["name"] == "corotational-fixed-a4")
    other = dict(case, flutter_speed=23.02,
                 points=[dict(case["points"][-1], U=28.0, branch="up", tip_vz_amplitude=0.777)])
    (out / "finer").mkdir()
    (out / "finer" / "results.json").write_text(json.dumps(
        {"cases": [other], "flutter_analysis": [], "convergence": {}, "wall_seconds": 1.0}))
    readme = write_report(out, thickness=THICKNESS, draw_figures=False)["readme"].read_text()
    assert "## Companion study: `finer/`" in readme
    row = next(line for line in readme.splitlines()
               if line.startswith("| corotational-fixed-a4 | 23.02 |"))
    assert f"| {case['flutter_speed']:.4g} |" in row and "28: 0.777" in row


def test_figures_in_the_papers_layout(full_study):
    pytest.importorskip("master.plots")
    pytest.importorskip("matplotlib")
    out, result = full_study
    names = sorted(p.name for p in result.report["figures"])
    assert result.report["problems"] == []
    assert names == sorted(["flutter_vs_alpha.png", "time_history.png"]
                           + [f"lco_a{a}.png" for a in range(5)]
                           + [f"normalised_a{a}.png" for a in (0, 2, 4)])
    for name in names:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({name})" in (out / "README.md").read_text()


def test_lco_points_follow_the_ramps_verdicts_where_known(full_study, tmp_path):
    from master.report.report import Numbers, collect, results_json

    out = tmp_path / "copy"
    shutil.copytree(full_study[0], out)
    name = "corotational-springs-a0"
    summary = json.loads((out / "cases" / name / "summary.json").read_text())
    points = [dict(p, state="lco" if p["U"] >= 27.5 else "decayed")
              for p in summary["points"]]
    (out / "cases" / name / "points.json").write_text(json.dumps(points))
    (out / "cases" / "corotational-fixed-a0" / "points.json").write_text(
        json.dumps(points[:2]))                        # not this case's: ignored
    data = collect(out)
    assert set(data["states"]) == {name}
    numbers = Numbers(results_json(data), data["states"])
    expected = sorted(p["U"] for p in summary["points"]
                      if p["U"] >= 27.5 and p["branch"] == "up")
    assert [p["U"] for p in numbers.lco_points(numbers.ramp(name))] == expected == \
        [28.33, 30.0]
    # without verdicts: the points above the onset (25 m/s)
    assert [p["U"] for p in numbers.lco_points(numbers.ramp("corotational-fixed-a0"))] == \
        [26.67, 28.33, 30.0]


def test_the_regenerate_command_has_the_settings_of_the_widest_run():
    from master.report.report import _rerun
    wide = {"ran": ["a", "b", "c"], "skipped": [], "settings": {
        "config_path": "configs/study_reduced.toml", "n_speeds": 7, "dwell": 1.5,
        "down": False, "tol": 1e-6, "modes": 16}}
    narrow = {"ran": ["c"], "skipped": [], "settings": {"n_speeds": 7, "down": True}}
    assert _rerun({"runs": [wide, narrow], "out": "docs/study/reduced_mesh"}) == (
        "aefmu study --config configs/study_reduced.toml --tol 1e-06 "
        "--out docs/study/reduced_mesh")
    assert _rerun({"runs": [{"ran": ["a"]}], "out": "docs/study"}) == \
        "aefmu study --out docs/study"


def test_the_flat_plate_in_plane_ratio_is_listed_not_judged():
    from master.report.report import Numbers, _inplane_rows

    def case(name, alpha, ratio):
        pts = [{"U": U, "branch": "up", "tip_vz_amplitude": 0.5 * k + 0.5,
                "frequency_hz": 16.0, "inplane_frequency_hz": 16.0 * ratio}
               for k, U in enumerate((24.0, 25.0, 26.0))]
        return {"name": name, "theory": "corotational", "bc": "fixed", "alpha_deg": alpha,
                "flutter_speed": 23.0, "points": pts, "error": None}

    results = {"cases": [case("corotational-fixed-a0", 0.0, 2.0),
                         case("corotational-fixed-a4", 4.0, 1.0)], "flutter_analysis": []}
    row = _inplane_rows(Numbers(results))[0]
    assert row["verdict"] == "agree"
    assert "corotational-fixed-a4: 1.00" in row["ours"]
    assert "not judged, α = 0" in row["ours"] and "corotational-fixed-a0: 2.00" in row["ours"]


def test_subcritical_needs_a_decayed_up_point_and_the_flutter_mode():
    from master.report.report import subcritical_branches

    def pt(U, branch, amp, f, zeta):
        return {"U": U, "branch": branch, "tip_vz_amplitude": amp, "frequency_hz": f,
                "damping_ratio": zeta}

    case = {"name": "c", "flutter_frequency_hz": 15.0, "flutter_speed": 21.0, "points": [
        pt(20.0, "up", None, 15.5, 0.01), pt(22.0, "up", None, 15.0, -0.01),
        pt(24.0, "up", 1.0, 16.0, -0.04),
        pt(22.0, "down", 0.4, 15.5, 0.0),      # the up hold was still growing: no proof
        pt(20.0, "down", 0.3, 15.8, 0.0)]}     # the up hold decayed: subcritical
    n, lines = subcritical_branches({"cases": [case]})
    assert n == 1 and lines == ["c: the flutter-mode LCO persists on the way down at 20 m/s, "
                                "where the ramp up decayed: subcritical (hysteresis)"]
    case["points"][-1] = pt(20.0, "down", 1.2, 90.5, None)   # a 90 Hz mode left ringing
    n, lines = subcritical_branches({"cases": [case]})
    assert lines == ["c: on the way down an oscillation of another branch remains at "
                     "20 m/s at 90.5 Hz (not the flutter mode)"]


def test_the_coupling_tolerance_table_compares_speed_by_speed():
    from master.report.report import _tolerance, tolerance_rows

    def pt(U, branch, amplitude, f, subit):
        return {"U": U, "branch": branch, "tip_vz_amplitude": amplitude, "frequency_hz": f,
                "subiterations_mean": subit}

    now = {"cases": [{"name": "c", "tol": 1e-4, "flutter_speed": 22.01,
                      "flutter_speed_from_amplitude": 23.0, "wall_seconds": 400.0,
                      "points": [pt(20.0, "up", None, 17.0, 2.0), pt(24.0, "up", 1.01, 16.0, 3.0),
                                 pt(26.0, "up", 2.0, 16.2, 3.0),
                                 pt(24.0, "down", 1.0, 16.0, 3.0)]},
                     {"name": "failed", "error": "boom", "points": []}]}
    before = {"tol": 1e-6, "cases": [
        {"name": "c", "flutter_speed": 22.0, "flutter_speed_from_amplitude": 23.1,
         "wall_seconds": 500.0,
         "points": [pt(20.0, "up", None, 17.0, 3.0), pt(24.001, "up", 1.0, 16.16, 4.0),
                    pt(26.0, "up", None, 16.0, 4.0)]},
        {"name": "failed", "points": []}]}
    [row] = tolerance_rows(before, now)
    assert row["lco_speeds"] == 1                  # 26 m/s: no LCO before; no down before
    assert row["amplitude_change"] == pytest.approx(0.01)
    assert row["frequency_change"] == pytest.approx(0.16 / 16.16)
    assert row["subiterations"] == pytest.approx(2.75)
    assert row["subiterations_ref"] == pytest.approx(11 / 3)
    text = "\n".join(_tolerance(before, now))
    assert "coupling tolerance 0.0001" in text and "before at 1e-06" in text
    assert "onsets within 0.01 m/s" in text and "LCO amplitudes within 1 %" in text
    assert "400 s against 500 s" in text
    assert _tolerance(None, now) == []


def test_the_time_history_marks_each_smooth_speed_change_once(tmp_path):
    """A ramp's recorded U changes over consecutive samples (``--transition``): one speed
    each, marked where its change began, with the speed it reached; a step is one sample;
    a history cut at a speed starts where the change to it began."""
    from master.report.report import _history, _speed_holds
    U = np.array([20.0] * 4 + [20.2, 20.8] + [21.0] * 4 + [22.0] * 3)
    assert _speed_holds(U) == [(0, 0), (4, 6), (10, 10)]
    t = 0.01 * np.arange(1, len(U) + 1)
    zeros = np.zeros_like(t)
    np.savez(tmp_path / "history.npz", t=t, U=U, tip_ux=zeros, tip_uy=zeros, tip_uz=zeros)
    h = _history(tmp_path / "history.npz")
    assert h["steps"] == [(0.01, 20.0), (0.05, 21.0), (0.11, 22.0)]
    h = _history(tmp_path / "history.npz", from_speed=21.0)
    assert h["t"][0] == pytest.approx(0.05) and h["U"][0] == 20.2
    assert h["steps"] == [(pytest.approx(0.05), 21.0), (pytest.approx(0.11), 22.0)]
    assert _history(tmp_path / "history.npz", from_speed=23.0) is None
