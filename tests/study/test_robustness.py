"""The robustness cases (master/study/robustness.py): the list the issue names, a row per
case from its run folder, the runner's bookkeeping and the report's table."""

from __future__ import annotations

from master.files import write_json
from master.report.markdown import _robustness
from master.study import robustness


def test_the_cases_are_the_ones_that_failed_or_come_nearest():
    cases = {c.name: c for c in robustness.robustness_cases(amplitude_decay=0.005)}
    assert list(cases) == [
        "reduced-corotational-fixed-a4",
        "hold-corotational-fixed-a4-U30", "hold-corotational-springs-a4-U30",
        "hold-corotational-fixed-a4-U32", "hold-corotational-springs-a4-U32",
        "hold-corotational-fixed-a0-U30",
        "hold-von_karman-fixed-a4-U28", "hold-linear-fixed-a4-U28"]
    reduced = cases["reduced-corotational-fixed-a4"]
    assert not reduced.hold and reduced.spec.speeds[-1] == 28.5
    assert reduced.spec.config_path == "configs/study_reduced.toml"
    hold = cases["hold-corotational-springs-a4-U32"]
    assert hold.hold and hold.spec.speeds == (32.0,) and hold.spec.dwell == 3.0
    assert {c.spec.amplitude_decay for c in cases.values()} == {0.005}


def test_a_row_counts_subiterations_and_discarded_steps_from_the_diagnostics(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "diagnostics.csv").write_text(
        "t,h,U,iterations,rejections,residual_uz,residual_vz,residual_p\n"
        "0.0005,0.0005,30,3,0,0,0,0\n0.001,0.0005,30,5,2,0,0,0\n0.0015,0.0005,30,4,0,0,0,0\n")
    case = robustness.robustness_cases()[1]
    summary = {"simulated_seconds": 3.0,
               "points": [{"U": 30.0, "tip_uz_amplitude_over_h": 12.5, "frequency_hz": 16.4}]}
    row = robustness.row(case, {"ok": True, "value": summary, "wall": 321.0}, folder)
    assert row["completed"] and row["amplitude_over_h"] == 12.5
    assert (row["subiterations_mean"], row["subiterations_max"]) == (4.0, 5)
    assert row["discarded_steps"] == 2 and row["steps"] == 3
    failed = robustness.row(case, {"ok": False, "error": "CouplingError: ran away",
                                   "wall": 12.0}, folder)
    assert not failed["completed"] and failed["error"] == "CouplingError: ran away"
    assert failed["U"] == 30.0 and failed["discarded_steps"] == 2   # from the run's folder
    table = "\n".join(_robustness([row, failed]))
    assert "| corotational, fixed, alpha = 4 deg: 3 s at 30 m/s | finished | 30 | — | 12.5 |" \
        in table
    assert "failed: CouplingError: ran away" in table


def test_run_robustness_merges_rows_and_keeps_earlier_ones(tmp_path):
    seen = []

    def runner(case, folder):
        seen.append(case.name)
        folder.mkdir(parents=True, exist_ok=True)
        return {"out": str(folder), "points": [{"U": case.spec.speeds[-1]}]}

    rows = robustness.run_robustness(tmp_path, names=["hold-linear-*"], workers=1,
                                     runner=runner)
    assert seen == ["hold-linear-fixed-a4-U28"] and [r["name"] for r in rows] == seen
    rows = robustness.run_robustness(tmp_path, names=["reduced-*"], workers=1, runner=runner)
    assert [r["name"] for r in rows] == ["reduced-corotational-fixed-a4",
                                         "hold-linear-fixed-a4-U28"]
    assert robustness.robustness_rows(tmp_path) == rows
    write_json(tmp_path / robustness.ROBUSTNESS_FILE, {"not": "a list"})
    assert robustness.robustness_rows(tmp_path) == []
