"""The report's verdicts against the paper (master.report.claims) over a whole fake study
and on small hand-made results."""

from __future__ import annotations

import json
import shutil

import pytest

from master.report.claims import (Numbers, _inplane_rows, claims, subcritical_branches,
                                  tolerance_rows)
from master.report.collect import collect, results_json
from master.report.markdown import _tolerance

from study_fakes import *  # noqa: F401,F403 - the full_study fixture
from study_fakes import THICKNESS, VERDICTS  # noqa: F401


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


def test_lco_points_follow_the_ramps_verdicts_where_known(full_study, tmp_path):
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


def test_the_flat_plate_in_plane_ratio_is_listed_not_judged():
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
