"""The report's README.md and its sections (master.report.markdown) over a whole fake study
and on small hand-made data."""

from __future__ import annotations

import json
import shutil

from master.report import write_report
from master.report.markdown import first_bending_torsion, rerun_command

from study_fakes import *  # noqa: F401,F403 - the full_study fixture
from study_fakes import THICKNESS, VERDICTS  # noqa: F401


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
    # the sign of the change is said: the last row's value minus the one before, over the last
    assert ("Change over the last two rows with a value, 100 × (last − the one before) / "
            f"last: primary onset {100 * (27.1 - 27.4) / 27.1:+.2f} %") in readme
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


def test_the_regenerate_command_has_the_settings_of_the_widest_run():
    wide = {"ran": ["a", "b", "c"], "skipped": [], "settings": {
        "config_path": "configs/study_reduced.toml", "n_speeds": 7, "dwell": 1.5,
        "down": False, "tol": 1e-6, "modes": 16}}
    narrow = {"ran": ["c"], "skipped": [], "settings": {"n_speeds": 7, "down": True}}
    assert rerun_command({"runs": [wide, narrow], "out": "docs/study/reduced_mesh"}) == (
        "aefmu study --config configs/study_reduced.toml --tol 1e-06 "
        "--out docs/study/reduced_mesh")
    assert rerun_command({"runs": [{"ran": ["a"]}], "out": "docs/study"}) == \
        "aefmu study --out docs/study"
