"""The report's convergence in the time step (master/report/time_step.py): the onsets at
the study's step and extrapolated, the claims on the converged numbers, results without a
time-step study, and the LCO at three steps."""

from __future__ import annotations

import json

import pytest
from study_fakes import (DT_SHIFT, NOT_MONOTONE, _run, case_grid, fake_flutter_dt, onset)

from master.report import claims
from master.report.time_step import (CONVERGED_TOL, converged_onset, lco_step_rows,
                                     onset_rows)


@pytest.fixture(scope="module")
def dt_study_folder(tmp_path_factory):
    """The fake study, its flutter analyses with their (stand-in) time-step studies."""
    out = tmp_path_factory.mktemp("dt_study")
    _run(case_grid(), out, run_flutter=fake_flutter_dt)
    return out, json.loads((out / "results.json").read_text())


def test_results_json_carries_each_analysis_time_step_study(dt_study_folder):
    out, results = dt_study_folder
    for entry in results["flutter_analysis"]:
        written = json.loads((out / "flutter" / f"{entry['name']}.json").read_text())
        assert entry["dt_extrapolated"] == written["dt_extrapolated"]


def test_the_onset_table_gives_the_study_step_and_the_extrapolated_onset(dt_study_folder):
    out, results = dt_study_folder
    rows = {r["name"]: r for r in onset_rows(results)}
    a0 = rows["corotational-fixed-a0"]
    uf, f0 = onset("corotational", "fixed", 0.0)
    assert a0["flutter_speed"] == uf and a0["study_step"] == (5e-4, 5e-4)
    assert [(label, dt) for label, dt, _ in a0["steps"]] == [("2h", 1e-3), ("h", 5e-4),
                                                             ("h/2", 2.5e-4)]
    assert a0["steps"][1][2] == pytest.approx(uf)
    c = a0["converged"]
    assert c["status"] == "extrapolated" and c["order"] == pytest.approx(1.5)
    assert c["flutter_speed"] == pytest.approx(uf + DT_SHIFT)
    readme = (out / "README.md").read_text()
    assert "### Linearised onsets converged in the time step" in readme
    line = next(x for x in readme.splitlines()
                if x.startswith("| corotational-fixed-a0 | 0.0005"))
    assert (f"| {uf:.4g} | {f0:.4g} | 2h = 0.001 s: " in line and f"| {uf + DT_SHIFT:.4g} ± "
            in line and "| 1.5 |" in line)
    # not monotone: said so with the three values, and no number
    bad = rows[NOT_MONOTONE]["converged"]
    assert bad["flutter_speed"] is None and bad["order"] is None
    assert bad["status"].startswith("not in the asymptotic range: the values ")
    line = next(x for x in readme.splitlines() if x.startswith(f"| {NOT_MONOTONE} | 0.0005"))
    assert "not in the asymptotic range: the values" in line and "are not monotone" in line
    # no onset at the steps (von Kármán fixed above 100 m/s): said so
    assert rows["von_karman-fixed-a3"]["converged"]["status"] == \
        "no flutter onset at one of the steps"


def test_the_claims_compare_the_converged_number_with_the_paper_and_say_so(dt_study_folder):
    _, results = dt_study_folder
    rows = {r["claim"]: r for r in claims(results)}
    speed = rows["von Kármán, fixed, α = 1°: flutter speed"]
    assert speed["verdict"] == (f"agree (linearised, extrapolated in the time step: "
                                f"{100 * DT_SHIFT / 36.0:+.1f} %)")
    assert speed["ours"].startswith("ramp 36 m/s, linearised 36 m/s at the study's step, "
                                    "extrapolated in the time step 37 m/s (± ")
    assert "converged" in speed["criterion"]
    freq = rows["von Kármán, fixed, α = 2°: flutter frequency"]
    assert freq["verdict"].startswith("agree (linearised, extrapolated in the time step: ")
    fig18 = rows["corotational, fixed, α = 4°: flutter speed implied by Fig. 18's caption"]
    assert fig18["verdict"] == "agree (linearised, extrapolated in the time step)"
    assert "27 m/s at the study's step, extrapolated in the time step 28 m/s" in fig18["ours"]
    above = rows["von Kármán, fixed, α > 2°: flutter speed"]
    assert above["verdict"] == "agree" and "no flutter up to 110 m/s" in above["ours"]


def test_results_of_the_older_code_still_render(dt_study_folder, tmp_path):
    """A results.json without ``dt_extrapolated`` (or ``lco_steps``): the onset at the
    study's step, the extrapolation "not computed", the claims on the ramps as before."""
    _, results = dt_study_folder
    older = json.loads(json.dumps(results))
    for entry in older["flutter_analysis"]:
        del entry["dt_extrapolated"]
    del older["lco_steps"]
    rows = {r["name"]: r for r in onset_rows(older)}
    a0 = rows["corotational-fixed-a0"]
    assert a0["flutter_speed"] == onset("corotational", "fixed", 0.0)[0]
    assert a0["steps"] == [] and a0["study_step"] is None
    assert a0["converged"]["status"] == ("not computed (the analysis ran without its "
                                         "time-step study)")
    verdicts = {r["claim"]: r["verdict"] for r in claims(older)}
    assert verdicts["von Kármán, fixed, α = 1°: flutter speed"].startswith("agree (ramp: ")
    from master.report.markdown import _lco_steps, _onsets_in_the_step
    text = "\n".join(_onsets_in_the_step(older))
    assert "not computed (the analysis ran without its time-step study)" in text
    assert "\n".join(_lco_steps(older.get("lco_steps"))).endswith(
        "not computed (`aefmu study --lco-steps`).")
    assert converged_onset(None)["flutter_speed"] is None


def test_the_lco_rows_say_which_quantities_are_converged_and_to_how_much():
    def q(values, value, error, order=1.0, reason=""):
        return {"values": values, "relative_differences": [0.01, 0.005], "value": value,
                "error_estimate": error, "order": order, "reason": reason,
                "converged_within": None if value is None else error / value}

    table = {"cases": [{"alpha_deg": 4.0, "U": 26.0, "quantities": {
        "fundamental": q([1.9, 1.92, 1.93], 1.94, 0.01),
        "tip_vz_amplitude": q([2.9, 2.4, 2.3], 2.2, 0.1),
        "third_harmonic": q([0.05, 0.06, 0.055], None, None, None,
                            "not in the asymptotic range: the values 0.05, 0.06, 0.055 "
                            "are not monotone")}}]}
    rows = {r["key"]: r for r in lco_step_rows(table)}
    assert rows["fundamental"]["verdict"].startswith("converged: the finest step within 0.52 %")
    assert 0.01 / 1.94 <= CONVERGED_TOL < 0.1 / 2.2
    assert rows["tip_vz_amplitude"]["verdict"].startswith("converging: the finest step "
                                                          "within 4.5 %")
    assert rows["third_harmonic"]["verdict"].startswith("not in the asymptotic range")
    assert lco_step_rows(None) == []
