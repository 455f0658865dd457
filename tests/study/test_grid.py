"""The study's grid (master/study/grid.py): its cases, their speeds about the onset, the
order they run in, when a case folder holds a finished case, and the inputs recorded
beside a case."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from study_fakes import Quiet, _grid_named

from master.study import grid as study_grid
from master.study.grid import (CaseSpec, StudyError, case_default, case_grid, changed_inputs,
                               differing_inputs,
                               flutter_inputs,
                               ramp_speeds, run_inputs, select_cases, spec_record,
                               with_config_texts, with_speeds)
from master.study.run import run_study

COARSE_TOML = "[structure]\nn_chord_elements = 8\n\n[aero]\nn_chord = 8\nn_span = 8\n"


def test_grid_has_the_papers_cases():
    names = [c.name for c in case_grid()]
    expected = [f"corotational-{bc}-a{a}" for bc in ("fixed", "springs") for a in range(5)]
    expected += [f"von_karman-springs-a{a}" for a in (0, 2, 4)]
    expected += [f"von_karman-fixed-a{a}" for a in (1, 2)]
    expected += ["von_karman-fixed-a3", "von_karman-fixed-a4"]
    assert names == expected
    assert [c.kind for c in case_grid()].count("flutter") == 2


def test_the_alpha_4_fixed_ramp_holds_the_speeds_of_figs_18_to_20():
    """Figs. 18-20 step 21 -> 28.5 m/s by 1.5 m/s at alpha = 4 deg, fixed: that ramp keeps
    its flutter-derived speeds below 21 m/s and then holds the figures' six."""
    grid = {c.name: c for c in case_grid()}
    th = with_speeds(grid[study_grid.TIME_HISTORY_CASE], {"flutter_speed": 23.0})
    assert (th.kind, th.alpha_deg, th.bc, th.theory) == ("ramp", 4.0, "fixed", "corotational")
    assert th.speeds == (18.4, 19.93) + study_grid.TIME_HISTORY_SPEEDS
    assert th.speeds[2:] == (21.0, 22.5, 24.0, 25.5, 27.0, 28.5)
    assert "Figs. 18-20" in th.onset_source
    other = with_speeds(grid["corotational-springs-a4"], {"flutter_speed": 23.0})
    assert other.speeds == study_grid.ramp_speeds(23.0)


def test_selection_by_name_and_glob_keeps_grid_order():
    grid = case_grid()
    chosen = select_cases(grid, ["von_karman-fixed-a2", "corotational-springs-*"])
    assert [c.name for c in chosen] == [f"corotational-springs-a{a}" for a in range(5)] + \
        ["von_karman-fixed-a2"]
    assert select_cases(grid, []) == grid


def test_unknown_case_is_refused_with_the_valid_names(tmp_path):
    with pytest.raises(StudyError) as err:
        select_cases(case_grid(), ["corotational-fixed-a2", "kirchhoff-*"])
    text = str(err.value)
    assert "kirchhoff-*" in text and "corotational-fixed-a2" not in text.split(";")[0]
    assert all(c.name in text for c in case_grid())


def test_ramp_speeds_span_twenty_percent_about_the_onset():
    speeds = ramp_speeds(30.0)
    assert len(speeds) == study_grid.N_SPEEDS == 7
    assert speeds[0] == 24.0 and speeds[-1] == 36.0 and speeds[3] == 30.0
    assert np.allclose(np.diff(speeds), 2.0)
    spec = case_grid()[0]
    assert with_speeds(spec, {"flutter_speed": 30.0}).speeds == speeds
    # a weak branch crossing first does not move the ramp off the primary instability
    weak_first = {"flutter_speed": 18.4, "primary": {"flutter_speed": 30.0}}
    assert with_speeds(spec, weak_first).speeds == speeds
    fallback = with_speeds(spec, {"flutter_speed": None})
    assert fallback.speeds == ramp_speeds(study_grid.NOMINAL_ONSET)
    assert "nominal" in fallback.onset_source
    vk = _grid_named("von_karman-fixed-a2")[0]
    assert with_speeds(vk, None).speeds == ramp_speeds(57.0)


def test_the_dearest_ramps_start_first():
    grid = {c.name: c for c in case_grid()}
    flutter = {"flutter_speed": 23.0}
    th = with_speeds(grid[study_grid.TIME_HISTORY_CASE], flutter)   # 18.4, 19.93, 21..28.5
    down = with_speeds(grid["corotational-fixed-a0"], flutter)   # 7 up + 6 down
    plain = with_speeds(grid["corotational-fixed-a1"], flutter)  # 7 up, 4 at or above 23
    assert down.down and not plain.down
    assert study_grid.expected_cost(plain, flutter) == 3 * 1.0 + 4 * 3.0
    assert study_grid.expected_cost(down, flutter) == 15.0 + 3 * 1.0 + 3 * 3.0
    assert study_grid.expected_cost(th, flutter) == 4 * 1.0 + 4 * 3.0
    assert study_grid.expected_cost(plain, None) == 7.0              # no onset: all below


def test_a_way_down_that_ended_at_rest_is_a_finished_case(tmp_path):
    spec = dataclasses.replace(_grid_named("corotational-fixed-a0")[0],
                               speeds=(20.0, 22.0, 24.0, 26.0), down=True)
    schedule = [(u, "up") for u in spec.speeds] + [(24.0, "down"), (22.0, "down")]
    summary = {"alpha_deg": 0.0, "bc": "fixed", "theory": "corotational",
               "points": [{"U": u, "branch": b} for u, b in schedule]}
    (tmp_path / "summary.json").write_text(json.dumps(summary))

    def states(last):
        points = [{"U": u, "branch": b, "state": "lco"} for u, b in schedule]
        points[-1]["state"] = last
        (tmp_path / "points.json").write_text(json.dumps(points))

    states("damped")
    assert study_grid.finished_summary(spec, tmp_path) == summary
    states("decayed")
    assert study_grid.finished_summary(spec, tmp_path) == summary
    states("lco")                                  # stopped while still moving: not done
    assert study_grid.finished_summary(spec, tmp_path) is None
    (tmp_path / "points.json").unlink()
    assert study_grid.finished_summary(spec, tmp_path) is None
    up_only = dataclasses.replace(spec, down=False)
    assert study_grid.finished_summary(up_only, tmp_path) is None        # down points extra
    summary["points"] = summary["points"][:4]
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    assert study_grid.finished_summary(up_only, tmp_path) == summary
    assert study_grid.finished_summary(spec, tmp_path) is None           # no way down at all


def test_the_study_ramps_change_speed_as_the_ramp_does_by_default():
    from master.experiments.ramp import RampOptions
    assert study_grid.TRANSITION_S == RampOptions().transition_s
    assert all(c.transition_s == study_grid.TRANSITION_S for c in case_grid())


# -- the recorded inputs of the committed study ---------------------------------------------
REPO = Path(__file__).resolve().parents[2]
#: the committed studies and the --config each was run with
COMMITTED = [("docs/study", None), ("docs/study/reduced_mesh", "configs/study_reduced.toml")]
#: the committed studies ran with the code's defaults (integrator, steps, time-step study):
#: ``aefmu study --workers 2 --out docs/study``; their inputs record them, so that `aefmu
#: study` with another integrator or step reruns their cases (a setting that differs from
#: the default goes here, as the run's option, e.g. {"rho_infinity": 1.0})
COMMITTED_SETTINGS: dict = {}


@pytest.mark.parametrize("folder, config_path", COMMITTED)
def test_the_grids_inputs_are_those_recorded_by_the_committed_study(folder, config_path,
                                                                   monkeypatch):
    """``aefmu study`` keeps a case only where its inputs are those recorded beside it: the
    default grid's (speeds from the committed spec.json, where the flutter analysis gave
    them) must equal every committed inputs.json and flutter/*.inputs.json."""
    monkeypatch.chdir(REPO)                       # --config was given relative to the root
    out = Path(folder)
    grid = with_config_texts(case_grid(config_path=config_path, **COMMITTED_SETTINGS))
    for spec in grid:
        recorded = json.loads((out / "flutter" / f"{spec.flutter_key}.inputs.json").read_text())
        assert differing_inputs(recorded, flutter_inputs(spec)) == [], spec.flutter_key
        if spec.kind == "flutter":
            continue
        case_dir = out / "cases" / spec.name
        speeds = tuple(json.loads((case_dir / "spec.json").read_text())["speeds"])
        recorded = json.loads((case_dir / "inputs.json").read_text())
        inputs = run_inputs(dataclasses.replace(spec, speeds=speeds))
        assert differing_inputs(recorded, inputs) == [], spec.name
        # and the committed flutter summary centres the ramp on those speeds
        flutter = json.loads((out / "flutter" / f"{spec.flutter_key}.json").read_text())
        assert with_speeds(spec, flutter).speeds == speeds, spec.name


def _never(*args):
    raise AssertionError("a committed case or analysis was run again")


@pytest.mark.parametrize("folder, config_path", COMMITTED)
def test_a_study_over_the_committed_one_keeps_every_case(folder, config_path, tmp_path,
                                                        monkeypatch):
    monkeypatch.chdir(REPO)
    out = tmp_path / "study"
    for part in ("cases", "flutter"):
        shutil.copytree(Path(folder) / part, out / part)
    # with another integrator, or another step (the paper's 5e-4 s, the default before),
    # a case would run again: its inputs differ
    ramp = next(c for c in case_grid(config_path=config_path, **COMMITTED_SETTINGS)
                if c.kind == "ramp")
    speeds = tuple(json.loads((out / "cases" / ramp.name / "spec.json").read_text())["speeds"])
    kept = dataclasses.replace(ramp, speeds=speeds)
    assert changed_inputs(out / "cases" / ramp.name, run_inputs(kept)) == []
    for change, expected in (({"rho_infinity": 1.0}, ["integrator"]),
                             ({"aero_dt": 5e-4, "structure_dt": 5e-4}, ["steps"])):
        assert changed_inputs(out / "cases" / ramp.name, run_inputs(
            dataclasses.replace(kept, **change))) == expected, change
    # the flutter analyses: with another time-step study they run again
    recorded = json.loads((out / "flutter" / f"{ramp.flutter_key}.inputs.json").read_text())
    assert differing_inputs(recorded, flutter_inputs(ramp)) == []
    assert "dt_study" in differing_inputs(recorded, flutter_inputs(
        dataclasses.replace(ramp, dt_study="refined")))
    grid = case_grid(config_path=config_path, **COMMITTED_SETTINGS)
    # a case whose last attempt failed is not finished: it is run again, and only it (none
    # now: the reduced mesh's corotational-fixed-a4, which failed at 28.5 m/s, finishes
    # since the structure's guard refuses the apex's runaway steps)
    failed = {c.name for c in grid if (out / "cases" / c.name / "error.json").is_file()}
    progress = Quiet()
    result = run_study(grid, out, workers=1, run_case=_never, run_flutter=_never,
                       progress=progress)
    assert sorted(result.ran) == sorted(failed) and set(result.errors) == failed
    assert sorted(result.skipped) == sorted(c.name for c in grid if c.kind == "ramp"
                                            and c.name not in failed)
    assert sorted(result.flutter) == sorted({c.flutter_key for c in grid})
    assert not [e for e in progress.lines if e[0] == "rerun"]
    assert [e[1] for e in progress.lines if e[0] == "started"] == sorted(failed)


def test_the_cases_carry_their_configurations_text(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("wing.toml").write_text(COARSE_TOML)
    grid = with_config_texts(case_grid(config_path="wing.toml"))
    assert {(c.config_path, c.config_text) for c in grid} == {("wing.toml", COARSE_TOML)}
    assert with_config_texts(case_grid()) == case_grid()          # the paper's wing: none
    spec = with_speeds(grid[0], None)
    assert run_inputs(spec)["config"] == COARSE_TOML == flutter_inputs(spec)["config"]
    assert "config_text" not in spec_record(spec) and "config_text" not in run_inputs(spec)
    Path("wing.toml").write_text(COARSE_TOML + "# edited\n")   # read once, where it starts
    assert run_inputs(spec)["config"] == COARSE_TOML
    with pytest.raises(StudyError, match="--config missing.toml: cannot read"):
        with_config_texts(case_grid(config_path="missing.toml"))


def test_the_cli_defaults_are_the_cases():
    assert case_default("modes") == case_grid()[0].modes
    assert case_default("dwell") == study_grid.DWELL
    from master.experiments.ramp import RampOptions
    assert case_default("damped_zeta") == RampOptions().damped_zeta


def test_a_configuration_edited_only_in_its_comments_is_the_same_input():
    from master.study.grid import differing_inputs
    text = "# a wing\n[structure]\nn_chord_elements = 16\n"
    assert differing_inputs({"config": text}, {"config": "# reworded\n" + text}) == []
    assert differing_inputs({"config": text},
                            {"config": text.replace("16", "17")}) == ["config"]
    assert differing_inputs({"config": text}, {"config": "not [toml"}) == ["config"]


def test_a_case_records_the_steps_it_runs_with(tmp_path, monkeypatch):
    """The recorded inputs carry the effective steps (the case's own, else its
    configuration's, else the code's defaults), so that a record from before a change of
    the default step (no such entry, or another value) differs and the case reruns; the
    flutter task's inputs carry its time-step study too, and a record from before it (no
    entry) is the same input as none."""
    from master.config import AeroConfig, StructureConfig

    defaults = {"aero_dt": AeroConfig().dt, "structure_dt": StructureConfig().max_substep}
    plain = CaseSpec("corotational-fixed-a4", "ramp", 4.0, "fixed", "corotational")
    assert study_grid.effective_steps(plain) == defaults
    assert run_inputs(plain)["steps"] == defaults == flutter_inputs(plain)["steps"]
    older = {k: v for k, v in run_inputs(plain).items() if k != "steps"}
    assert differing_inputs(older, run_inputs(plain)) == ["steps"]
    for name in ("aero_dt", "structure_dt", "dt_study"):
        assert name not in run_inputs(plain)             # acting through "steps" / the onset
    finer = dataclasses.replace(plain, aero_dt=1.25e-4, structure_dt=1.25e-4)
    assert run_inputs(finer)["steps"] == {"aero_dt": 1.25e-4, "structure_dt": 1.25e-4}
    assert differing_inputs(run_inputs(plain), run_inputs(finer)) == ["steps"]
    monkeypatch.chdir(tmp_path)
    Path("wing.toml").write_text("[aero]\ndt = 1e-3\n")
    from_file = with_config_texts([dataclasses.replace(plain, config_path="wing.toml")])[0]
    assert run_inputs(from_file)["steps"] == {"aero_dt": 1e-3,
                                              "structure_dt": defaults["structure_dt"]}
    assert run_inputs(dataclasses.replace(from_file, aero_dt=5e-4))["steps"]["aero_dt"] == 5e-4
    # a configuration not readable here: the case's own steps only
    elsewhere = dataclasses.replace(plain, config_path="/nowhere/wing.toml", aero_dt=2.5e-4)
    assert run_inputs(elsewhere)["steps"] == {"aero_dt": 2.5e-4}
    # the flutter task's time-step study
    assert flutter_inputs(plain)["dt_study"] == study_grid.DT_STUDY == "centred"
    off = dataclasses.replace(plain, dt_study=None)
    before = {k: v for k, v in flutter_inputs(off).items() if k != "dt_study"}
    assert differing_inputs(before, flutter_inputs(off)) == []
    assert differing_inputs(before, flutter_inputs(plain)) == ["dt_study"]


def test_bad_steps_or_time_step_studies_are_refused_when_the_case_is_built():
    with pytest.raises(StudyError, match=r"dt_study = 'quartered': must be one of centred, "
                                         r"refined, or None \(off\)"):
        CaseSpec("x", "ramp", 0.0, "fixed", "corotational", dt_study="quartered")
    with pytest.raises(StudyError, match=r"aero_dt = -0.001: must be a step > 0 s"):
        CaseSpec("x", "ramp", 0.0, "fixed", "corotational", aero_dt=-1e-3)
    with pytest.raises(StudyError, match=r"structure_dt = nan"):
        CaseSpec("x", "ramp", 0.0, "fixed", "corotational", structure_dt=float("nan"))


def test_the_regenerate_command_carries_the_steps_and_the_time_step_study():
    line = study_grid.command_line({"aero_dt": 2.5e-4, "structure_dt": 2.5e-4,
                                    "dt_study": None})
    assert "--aero-dt 0.00025 --structure-dt 0.00025 --dt-study off" in line
    assert "--dt-study" not in study_grid.command_line({"dt_study": "centred"})
    assert "--dt-study refined" in study_grid.command_line({"dt_study": "refined"})
    assert "--aero-dt" not in study_grid.command_line({})
