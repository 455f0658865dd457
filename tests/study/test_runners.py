"""The study's default tasks (master/study/runners.py): the ramp of a case, resumed or
run afresh, and the wing built from the configuration the case carries."""

from __future__ import annotations

import dataclasses
import json

import pytest
from study_fakes import Quiet, _grid_named, _run

from master.study import runners
from master.study.grid import CaseSpec, with_speeds


def test_a_checkpoint_of_other_fmu_builds_is_run_afresh_not_resumed(tmp_path, monkeypatch):
    from master.experiments import ramp as ramp_module
    calls = []

    class StandInRamp:
        def __init__(self, *args, **kwargs):
            pass

        def run(self, resume=False, same_fmus=False):
            calls.append((resume, same_fmus))
            if resume:
                raise ramp_module.CheckpointMismatch("saved by other FMU builds")
            return {"fresh": True}

    monkeypatch.setattr(ramp_module, "Ramp", StandInRamp)
    spec = dataclasses.replace(with_speeds(_grid_named("corotational-fixed-a0")[0], None),
                               resume=True)
    (tmp_path / "run.json").write_text(json.dumps({"options": {"speeds": spec.speeds}}))
    assert runners.run_ramp_case(spec, tmp_path) == {"fresh": True}
    assert calls == [(True, True), (False, False)]
    assert "not resumed: saved by other FMU builds; starting afresh" in \
        (tmp_path / "progress.log").read_text()


#: the tests' coarse wing, at the paper's steps (5e-4 s, the default before 2.5e-4 s)
COARSE_TOML = ("[structure]\nn_chord_elements = 8\nmax_substep = 5e-4\n\n"
               "[aero]\nn_chord = 8\nn_span = 8\ndt = 5e-4\n")


@pytest.mark.slow
def test_real_ramp_runs_and_is_kept_on_a_rerun(tmp_path):
    pytest.importorskip("fmpy")
    config = tmp_path / "coarse.toml"
    config.write_text(COARSE_TOML)
    spec = CaseSpec("coarse-a0", "time_history", 0.0, "fixed", "corotational",
                    speeds=(20.0, 24.0), config_path=str(config), dwell=0.05)
    progress = Quiet()
    first = _run([spec], tmp_path / "out", run_case=None, progress=progress)
    assert not first.errors, first.errors
    summary = first.cases["coarse-a0"]
    assert [p["U"] for p in summary["points"]] == [20.0, 24.0]
    assert summary["simulated_seconds"] >= 0.1 - 1e-9
    case_dir = tmp_path / "out" / "cases" / "coarse-a0"
    assert (case_dir / "checkpoint" / "meta.json").is_file()
    assert (case_dir / "progress.log").read_text().strip()
    again = _run([spec], tmp_path / "out", run_case=None)
    assert again.ran == [] and again.skipped == ["coarse-a0"]


def test_the_wing_is_built_from_the_configuration_the_case_carries(tmp_path, monkeypatch):
    from master.config import Config, load_config
    from master.errors import ConfigError
    from master.study.grid import with_config_texts

    monkeypatch.chdir(tmp_path)
    (tmp_path / "coarse.toml").write_text(COARSE_TOML)
    plain = CaseSpec("coarse-a0", "ramp", 0.0, "fixed", "corotational")
    spec = with_config_texts([dataclasses.replace(plain, config_path="coarse.toml")])[0]
    expected = load_config("coarse.toml")
    assert expected != Config()
    (tmp_path / "coarse.toml").unlink()          # as on a worker in another folder
    assert runners.case_config(spec) == expected
    assert runners.case_config(plain) == Config()
    with pytest.raises(ConfigError, match="coarse.toml: not valid TOML"):
        runners.case_config(dataclasses.replace(spec, config_text="[structure\n"))
    with pytest.raises(ConfigError, match="coarse.toml: .*unknown field"):
        runners.case_config(dataclasses.replace(spec, config_text="[aero]\nn_cord = 8\n"))


def test_the_flutter_task_without_its_time_step_study_gives_the_entry_it_gave_before(
        tmp_path):
    """``dt_study`` None: the analysis alone, the summary of before (the contract's keys,
    the crossings and the primary instability), bitwise; no ``dt_extrapolated``. The
    centred study: the same entry and its time-step study at 2h, h, h/2, whose middle row is
    that analysis (not run again) and whose extrapolation is :func:`richardson` of the
    three. The study's default is the refined one, h, h/2, h/4."""
    from master.flutter import dt_study
    from master.flutter.sweep import flutter
    from master.study.grid import DT_STUDY, with_config_texts

    (tmp_path / "coarse.toml").write_text(COARSE_TOML)
    spec = with_config_texts([CaseSpec("coarse-a0", "flutter", 0.0, "fixed", "corotational",
                                       flutter_speeds="18:24:2", modes=8,
                                       config_path=str(tmp_path / "coarse.toml"),
                                       dt_study=None)])[0]
    alone = runners.run_flutter_analysis(spec)
    result = flutter(runners.case_config(spec), 0.0, "fixed", "corotational", "18:24:2", 8)
    assert alone == result.summary() | result.details()
    assert "dt_extrapolated" not in alone

    assert DT_STUDY == "centred" and CaseSpec("x", "ramp", 0.0, "fixed",
                                              "corotational").dt_study == DT_STUDY
    entry = runners.run_flutter_analysis(dataclasses.replace(spec, dt_study="centred"))
    study = entry.pop("dt_extrapolated")
    assert entry == alone
    assert study["refinements"] == [0.5, 1, 2]
    assert [s["aero_dt"] for s in study["steps"]] == [1e-3, 5e-4, 2.5e-4]
    assert [s["structure_dt"] for s in study["steps"]] == [1e-3, 5e-4, 2.5e-4]
    assert study["steps"][1]["flutter_speed"] == entry["primary"]["flutter_speed"]
    onsets = [s["flutter_speed"] for s in study["steps"]]
    expected = dt_study.richardson(onsets)
    assert study["flutter_speed"] == expected["value"] and study["order"] == expected["order"]
    assert study["reason"] == expected["reason"]
    assert study["paper_steps"]["structure_dt"] == 3.3e-5


def test_a_case_sets_its_steps_over_its_configuration(tmp_path):
    spec = CaseSpec("x", "ramp", 0.0, "fixed", "corotational", aero_dt=5e-4)
    config = runners.case_config(spec)
    assert (config.aero.dt, config.structure.max_substep) == (5e-4, 2.5e-4)
    spec = dataclasses.replace(spec, structure_dt=1e-4)
    config = runners.case_config(spec)
    assert (config.aero.dt, config.structure.max_substep) == (5e-4, 1e-4)
