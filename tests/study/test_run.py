"""The study's run (master/study/run.py) with stand-in tasks: failures, resume, cases kept
or rerun by their inputs, the order of the phases."""

from __future__ import annotations

import dataclasses
import io
import json

import pytest
from study_fakes import (Quiet, _grid_named, _run, failing_ramp, interrupting_ramp,
                         recording_ramp)

from master.study import grid as study_grid
from master.study import run


def test_a_failing_case_is_reported_and_the_others_finish(tmp_path):
    cases = _grid_named("corotational-fixed-a[0-2]")
    stream = io.StringIO()
    result = _run(cases, tmp_path, run_case=failing_ramp,
                  progress=run.StudyProgress(stream))
    assert set(result.cases) == {"corotational-fixed-a0", "corotational-fixed-a2"}
    assert "diverged at t = 1.25 s" in result.errors["corotational-fixed-a1"]
    lines = stream.getvalue().splitlines()
    assert "study:  started corotational-fixed-a1: 7 speeds 20.4..30.6 m/s" in lines
    assert any(line.startswith("study:   failed corotational-fixed-a1: after ") and
               line.endswith("RuntimeError: the coupling diverged at t = 1.25 s")
               for line in lines)
    assert any(line.startswith("study: finished corotational-fixed-a2: in ") and
               line.endswith("onset flutter 26 m/s, 20 Hz") for line in lines)
    results = json.loads((tmp_path / "results.json").read_text())
    by_name = {c["name"]: c for c in results["cases"]}
    assert by_name["corotational-fixed-a1"]["error"].startswith("RuntimeError: the coupling")
    assert by_name["corotational-fixed-a1"]["points"] == []
    assert by_name["corotational-fixed-a0"]["error"] is None
    readme = (tmp_path / "README.md").read_text()
    assert "failed: RuntimeError: the coupling diverged at t = 1.25 s" in readme
    regenerate = next(line for line in readme.splitlines() if line.startswith("Regenerate:"))
    assert f"--out {tmp_path}`" in regenerate and f"`{tmp_path}/cases/<name>/`" in regenerate
    assert "docs/study" not in regenerate          # the report's own folder, not the default
    not_run = next(line for line in readme.splitlines() if line.startswith("Not run yet: "))
    assert not_run.startswith("Not run yet: corotational-fixed-a3, corotational-fixed-a4, ")
    assert "von_karman-fixed-a3" in not_run and "corotational-fixed-a0" not in not_run
    # a re-run that succeeds clears the failure
    again = _run(cases, tmp_path)
    assert again.ran == ["corotational-fixed-a1"] and not again.errors
    assert not (tmp_path / "cases" / "corotational-fixed-a1" / "error.json").exists()


def test_resume_skips_finished_cases_and_resumes_the_interrupted_one(tmp_path):
    # up only, so that the three cost alike and start in the grid's order
    cases = [dataclasses.replace(c, down=False) for c in _grid_named("corotational-fixed-a[0-2]")]
    with pytest.raises(KeyboardInterrupt):
        _run(cases, tmp_path, run_case=interrupting_ramp)
    progress = Quiet()
    result = _run(cases, tmp_path, run_case=interrupting_ramp, progress=progress)
    calls = [json.loads(line) for line in (tmp_path / "calls.jsonl").read_text().split("\n")
             if line]
    assert calls == [{"name": "corotational-fixed-a0", "resume": False},
                     {"name": "corotational-fixed-a1", "resume": False},
                     {"name": "corotational-fixed-a1", "resume": True},
                     {"name": "corotational-fixed-a2", "resume": False}]
    assert result.skipped == ["corotational-fixed-a0"]
    runs = json.loads((tmp_path / "study_runs.json").read_text())
    assert [r["interrupted"] for r in runs] == [True, False]
    assert runs[0]["ran"] == ["corotational-fixed-a0"]
    assert ("kept", "flutter corotational-fixed-a0") in [e[:2] for e in progress.lines]
    summary = json.loads((tmp_path / "cases" / "corotational-fixed-a1" / "summary.json")
                         .read_text())
    assert len(summary["points"]) == study_grid.N_SPEEDS
    # a third run has nothing left to do
    third = _run(cases, tmp_path, run_case=interrupting_ramp)
    assert third.ran == [] and len(third.skipped) == 3
    # a flutter analysis is reused only for the same inputs
    progress = Quiet()
    wider = [dataclasses.replace(c, flutter_speeds="10:40:2.5") for c in cases[:1]]
    fourth = _run(wider, tmp_path, run_case=interrupting_ramp, progress=progress)
    assert ("finished", "flutter corotational-fixed-a0") in [e[:2] for e in progress.lines]
    assert fourth.skipped == ["corotational-fixed-a0"]      # same onset: same speeds


def test_a_case_run_with_other_inputs_is_run_again_not_kept_or_resumed(tmp_path):
    cases = _grid_named("corotational-fixed-a[01]")
    with pytest.raises(KeyboardInterrupt):      # a0 finishes, a1 leaves a checkpoint
        _run(cases, tmp_path, run_case=interrupting_ramp)
    longer = [dataclasses.replace(c, dwell=c.dwell + 0.5) for c in cases]
    progress = Quiet()
    result = _run(longer, tmp_path, run_case=recording_ramp, progress=progress)
    calls = [json.loads(line) for line in (tmp_path / "calls.jsonl").read_text().split("\n")
             if line]
    assert calls[-2:] == [{"name": "corotational-fixed-a0", "resume": False},
                          {"name": "corotational-fixed-a1", "resume": False}]
    assert result.skipped == [] and sorted(result.ran) == [c.name for c in cases]
    reruns = [e for e in progress.lines if e[0] == "rerun"]
    assert [e[1] for e in reruns] == ["corotational-fixed-a0", "corotational-fixed-a1"]
    assert all("(dwell)" in e[2] for e in reruns)
    # unchanged inputs again: both kept
    again = _run(longer, tmp_path, run_case=recording_ramp)
    assert again.ran == [] and len(again.skipped) == 2


def test_a_case_ramped_up_and_down_is_kept_by_a_study_of_the_way_up(tmp_path):
    # (a case the default grid ramps down already: made an up-only one here)
    cases = [dataclasses.replace(c, down=False) for c in _grid_named("corotational-fixed-a0")]
    both = [dataclasses.replace(c, down=True) for c in cases]
    first = _run(both, tmp_path, run_case=recording_ramp)
    assert first.ran == ["corotational-fixed-a0"]
    up_only = _run(cases, tmp_path, run_case=recording_ramp)
    assert up_only.ran == [] and up_only.skipped == ["corotational-fixed-a0"]
    branches = {p["branch"] for p in up_only.cases["corotational-fixed-a0"]["points"]}
    assert branches == {"up", "down"}
    # the other way round the down branch is missing: run again
    _run(cases, tmp_path / "up", run_case=recording_ramp)
    again = _run(both, tmp_path / "up", run_case=recording_ramp)
    assert again.ran == ["corotational-fixed-a0"]


def test_the_flutter_only_analyses_run_after_the_ramps(tmp_path):
    """The analyses no ramp is centred on come last, where they fill the slots the longest
    ramps leave idle; their summaries are stored and reported as the others'."""
    cases = _grid_named("corotational-fixed-a1", "von_karman-fixed-a3", "von_karman-fixed-a4")
    progress = Quiet()
    result = _run(cases, tmp_path, progress=progress)
    started = [name for what, name, _ in progress.lines if what == "started"]
    assert started == ["flutter corotational-fixed-a1", "corotational-fixed-a1",
                       "flutter von_karman-fixed-a3", "flutter von_karman-fixed-a4"]
    assert set(result.flutter) == {"corotational-fixed-a1", "von_karman-fixed-a3",
                                   "von_karman-fixed-a4"}
    for key in ("von_karman-fixed-a3", "von_karman-fixed-a4"):
        assert (tmp_path / "flutter" / f"{key}.json").is_file()
        assert f"flutter {key}" in result.task_walls
    # a rerun keeps all of them
    progress = Quiet()
    _run(cases, tmp_path, progress=progress)
    assert not [e for e in progress.lines if e[0] == "started"]


def test_a_time_step_study_too_fine_for_the_lattice_is_refused_before_anything_runs(
        tmp_path):
    """At an aero step of 4e-5 s the centred study's finest step, 2e-5 s, is fine at 10 m/s
    (7620 wake rows); the refined one's, 1e-5 s, is not (15240 rows > 10000): refused, with
    the case and the way out, before a task runs or the folder is claimed."""
    cases = [dataclasses.replace(c, aero_dt=4e-5, dt_study="centred")
             for c in _grid_named("corotational-fixed-a0")]
    refined = [dataclasses.replace(c, dt_study="refined") for c in cases]
    with pytest.raises(study_grid.StudyError,
                       match=r"corotational-fixed-a0: --dt-study: the finest aero step 1e-05 s "
                             r"at 10 m/s makes 15240 wake rows .* \(or switch the time-step "
                             r"study off: --dt-study off\)"):
        _run(refined, tmp_path / "refused", report=False)
    assert not (tmp_path / "refused").exists()
    run.check_dt_studies(cases)                                  # the centred one: fine
    run.check_dt_studies([dataclasses.replace(c, dt_study=None) for c in refined])
