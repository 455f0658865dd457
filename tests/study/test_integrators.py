"""The integrator candidates' measurements (master/study/integrators.py) and the study's
integrator fields: the tasks, the rows and their criterion, recorded inputs that older
records still match, and the report's table."""

from __future__ import annotations

import json

import pytest

from master.files import write_json
from master.report.markdown import _integrators
from master.study import integrators
from master.config import load_config
from master.study.grid import (CaseSpec, command_line, differing_inputs, flutter_inputs,
                               run_inputs)
from master.study.runners import case_config


def test_each_candidate_has_its_four_measurements():
    names = [name for name, _ in integrators.CANDIDATES]
    assert names == ["rho1", "rho0.95", "rho0.9", "rho0.8", "gamma0.005"]
    tasks = integrators.tasks_of("gamma0.005", {"amplitude_decay": 0.005})
    assert [t.name for t in tasks] == ["gamma0.005-a0", "gamma0.005-a4", "gamma0.005-reduced",
                                       "gamma0.005-lco26"]
    assert {t.amplitude_decay for t in tasks} == {0.005}
    assert tasks[0].dt_study is None and tasks[1].dt_study is None   # the onsets alone
    reduced, lco = tasks[2], tasks[3]
    assert reduced.config_path == "configs/study_reduced.toml" and reduced.speeds[-1] == 28.5
    assert lco.speeds == (24.0, 26.0) and lco.alpha_deg == 4.0 and lco.bc == "fixed"
    assert lco.kind == "time_history" and lco.dwell == 2.5       # fixed-time holds


def test_a_case_records_the_integrator_it_runs_with():
    """The recorded inputs carry the effective integrator (the option's, else the
    configuration's, else the default), so that a record from before a change of the
    default integrator (no such entry) differs and the case reruns."""
    default = load_config().structure
    plain = CaseSpec("corotational-fixed-a4", "ramp", 4.0, "fixed", "corotational")
    assert run_inputs(plain)["integrator"] == {"rho_infinity": default.rho_infinity,
                                               "amplitude_decay": default.amplitude_decay}
    older = {k: v for k, v in run_inputs(plain).items() if k != "integrator"}
    assert differing_inputs(older, run_inputs(plain)) == ["integrator"]
    decaying = CaseSpec("corotational-fixed-a4", "ramp", 4.0, "fixed", "corotational",
                        amplitude_decay=0.005)
    expected = {"rho_infinity": 1.0, "amplitude_decay": 0.005}
    assert run_inputs(decaying)["integrator"] == expected
    assert flutter_inputs(decaying)["integrator"] == expected
    s = case_config(decaying).structure
    assert (s.rho_infinity, s.amplitude_decay) == (1.0, 0.005)
    from_file = CaseSpec("x", "ramp", 4.0, "fixed", "corotational", config_path="w.toml",
                         config_text="[structure]\nrho_infinity = 1.0\n")
    assert run_inputs(from_file)["integrator"] == {"rho_infinity": 1.0,
                                                   "amplitude_decay": 0.0}
    assert "--rho-infinity 0.9" in command_line({"rho_infinity": 0.9})
    assert "--rho-infinity" not in command_line({"rho_infinity": None})


def _fake_results(out, onsets, reduced_ok=("gamma0.005", "rho0.9")):
    folder = out / "integrators"
    for name, _ in integrators.CANDIDATES:
        for k, U in zip(("a0", "a4"), onsets[name]):
            write_json(folder / f"{name}-{k}.json", {"flutter_speed": U,
                                                    "flutter_frequency_hz": 16.0})
        points = [{"U": U} for U in integrators.REDUCED_SPEEDS]
        if name not in reduced_ok:
            points = points[:-1]
            write_json(folder / f"{name}-reduced" / "failure_state" / "meta.json",
                       {"t": 5.0626})
        write_json(folder / f"{name}-reduced" / "summary.json", {"points": points})
        lco = [{"U": 24.0}, {"U": 26.0, "tip_uz_amplitude_over_h": 8.5, "frequency_hz": 16.2,
                             "tip_vz_harmonics": [1.0, 0.01, 0.05]}]
        write_json(folder / f"{name}-lco26" / "summary.json", {"points": lco})
        write_json(folder / f"{name}-lco26" / "points.json", lco)


def test_rows_give_the_shifts_and_the_criterion(tmp_path):
    onsets = {"rho1": (21.0, 23.0), "rho0.95": (21.0, 23.0), "rho0.9": (21.00001, 23.00001),
              "rho0.8": (21.0, 23.0), "gamma0.005": (21.01, 23.03)}
    _fake_results(tmp_path, onsets)
    rows = {r["name"]: r for r in integrators.integrator_rows(tmp_path)}
    assert rows["rho1"]["shift_a0"] == 0.0 and not rows["rho1"]["meets_criterion"]
    assert rows["rho1"]["reduced_failed_at_s"] == 5.0626
    assert rows["gamma0.005"]["shift_a0"] == pytest.approx(0.01 / 21.0)
    assert rows["gamma0.005"]["shift_a4"] == pytest.approx(0.03 / 23.0)
    # 0.13 % at alpha = 4 deg: outside the 0.1 % of the criterion, though it finished
    assert rows["gamma0.005"]["reduced_completed"] and not rows["gamma0.005"]["meets_criterion"]
    assert rows["rho0.9"]["meets_criterion"]
    assert rows["rho0.9"]["lco26_vz_third"] == 0.05
    assert integrators.chosen(list(rows.values())) == ["rho0.9"]
    table = "\n".join(_integrators(list(rows.values())))
    assert "| generalized α, ρ∞ = 0.9 |" in table and "failed at t = 5.0626 s" in table
    assert "| Newmark, γ = 0.005 | 21.01 | +0.048 % |" in table


def test_run_integrators_runs_what_is_missing_and_records_errors(tmp_path):
    ran = []

    def flutter(spec):
        ran.append(spec.name)
        return {"flutter_speed": 21.0 if spec.alpha_deg == 0 else 23.0}

    def ramp(spec, folder):
        ran.append(spec.name)
        if spec.name == "rho0.8-reduced":
            raise RuntimeError("the structure ran away")
        speeds = spec.speeds
        write_json(folder / "summary.json", {"points": [{"U": U} for U in speeds]})
        return {"points": []}

    rows = integrators.run_integrators(tmp_path, workers=1, run_flutter=flutter,
                                       run_ramp=ramp)
    assert len(ran) == 4 * len(integrators.CANDIDATES)
    by_name = {r["name"]: r for r in rows}
    assert by_name["rho0.8"]["reduced_error"] == "RuntimeError: the structure ran away"
    assert json.loads((tmp_path / "integrators.json").read_text())[0]["name"] == "rho1"
    ran.clear()
    # a failure is a result too (the average acceleration's ramp fails): kept, and rerun
    # only when asked for by name
    integrators.run_integrators(tmp_path, workers=1, run_flutter=flutter, run_ramp=ramp)
    assert ran == []
    integrators.run_integrators(tmp_path, names=["rho0.8-red*"], workers=1,
                                run_flutter=flutter, run_ramp=ramp)
    assert ran == ["rho0.8-reduced"]
