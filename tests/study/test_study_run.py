"""The study machinery (``aefmu study``) and its report, with fake case runners.

The fakes stand for the ramp and the flutter analysis: deterministic summaries in the
exact ``aefmu ramp --json`` / ``aefmu flutter --json`` shapes, built from a synthetic onset
table. They are module-level functions so that spawned workers can unpickle them.
"""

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
from study_fakes import *  # noqa: F401,F403
from study_fakes import Quiet, _grid_named, _run, _speeds, _without_out, full_study  # noqa: F401

from master.study import run as study
from master.report import FLUTTER_KEYS, RAMP_KEYS, claims, write_report
from master.study.run import (CaseSpec, StudyError, case_grid, make_executor, ramp_speeds,
                          run_study, select_cases, with_speeds)




# -- the grid --------------------------------------------------------------------------------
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
    th = with_speeds(grid[study.TIME_HISTORY_CASE], {"flutter_speed": 23.0})
    assert (th.kind, th.alpha_deg, th.bc, th.theory) == ("ramp", 4.0, "fixed", "corotational")
    assert th.speeds == (18.4, 19.93) + study.TIME_HISTORY_SPEEDS
    assert th.speeds[2:] == (21.0, 22.5, 24.0, 25.5, 27.0, 28.5)
    assert "Figs. 18-20" in th.onset_source
    other = with_speeds(grid["corotational-springs-a4"], {"flutter_speed": 23.0})
    assert other.speeds == study.ramp_speeds(23.0)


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
    assert len(speeds) == study.N_SPEEDS == 7
    assert speeds[0] == 24.0 and speeds[-1] == 36.0 and speeds[3] == 30.0
    assert np.allclose(np.diff(speeds), 2.0)
    spec = case_grid()[0]
    assert with_speeds(spec, {"flutter_speed": 30.0}).speeds == speeds
    # a weak branch crossing first does not move the ramp off the primary instability
    weak_first = {"flutter_speed": 18.4, "primary": {"flutter_speed": 30.0}}
    assert with_speeds(spec, weak_first).speeds == speeds
    fallback = with_speeds(spec, {"flutter_speed": None})
    assert fallback.speeds == ramp_speeds(study.NOMINAL_ONSET)
    assert "nominal" in fallback.onset_source
    vk = _grid_named("von_karman-fixed-a2")[0]
    assert with_speeds(vk, None).speeds == ramp_speeds(57.0)


@pytest.mark.parametrize("workers", [0, -2, 1.5, True])
def test_bad_worker_counts_are_refused(workers):
    with pytest.raises(StudyError, match="--workers"):
        make_executor(workers)


def test_blas_threads_times_workers_within_cores():
    for cores in (1, 2, 8):
        for workers in (1, 2, 3, 8, 16):
            threads = study.blas_threads(workers, cores)
            assert threads >= 1 and (workers * threads <= cores or threads == 1)


# -- execution -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pool():
    executor = study._Local(2)
    yield executor
    executor.close()


def test_pool_workers_limit_blas_threads(monkeypatch):
    for name in study.BLAS_VARIABLES:       # what the parent would hand down otherwise
        monkeypatch.setenv(name, "4")
    executor = study._Local(2)
    try:
        results = [f.result() for f in [executor.submit(blas_probe) for _ in range(4)]]
    finally:
        executor.close()
    threads = study.blas_threads(2)
    assert threads * 2 <= max(2, os.cpu_count())
    assert all(r == (str(threads), threads) for r in results)


def test_pool_restores_the_parents_environment(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "7")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    executor = study._Local(2)
    try:
        assert os.environ["OPENBLAS_NUM_THREADS"] == str(study.blas_threads(2))
    finally:
        executor.close()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "7" and "MKL_NUM_THREADS" not in os.environ


def test_two_local_workers_give_the_serial_results(tmp_path, pool):
    cases = _grid_named("corotational-fixed-a[0-2]", "von_karman-fixed-a3")
    serial = _run(cases, tmp_path / "serial", workers=1)
    parallel = _run(cases, tmp_path / "parallel", executor=pool)
    assert sorted(serial.ran) == sorted(parallel.ran) == [f"corotational-fixed-a{a}"
                                                         for a in range(3)]
    a = json.loads((tmp_path / "serial" / "results.json").read_text())
    b = json.loads((tmp_path / "parallel" / "results.json").read_text())
    assert _without_out(a) == _without_out(b)
    assert a["flutter_analysis"] == b["flutter_analysis"]
    assert len(a["flutter_analysis"]) == 4


def test_a_failing_case_is_reported_and_the_others_finish(tmp_path):
    cases = _grid_named("corotational-fixed-a[0-2]")
    stream = io.StringIO()
    result = _run(cases, tmp_path, run_case=failing_ramp,
                  progress=study.StudyProgress(stream))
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
    assert len(summary["points"]) == study.N_SPEEDS
    # a third run has nothing left to do
    third = _run(cases, tmp_path, run_case=interrupting_ramp)
    assert third.ran == [] and len(third.skipped) == 3
    # a flutter analysis is reused only for the same inputs
    progress = Quiet()
    wider = [dataclasses.replace(c, flutter_speeds="10:40:2.5") for c in cases[:1]]
    fourth = _run(wider, tmp_path, run_case=interrupting_ramp, progress=progress)
    assert ("finished", "flutter corotational-fixed-a0") in [e[:2] for e in progress.lines]
    assert fourth.skipped == ["corotational-fixed-a0"]      # same onset: same speeds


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
    assert study.run_ramp_case(spec, tmp_path) == {"fresh": True}
    assert calls == [(True, True), (False, False)]
    assert "not resumed: saved by other FMU builds; starting afresh" in \
        (tmp_path / "progress.log").read_text()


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


def test_dask_local_cluster_runs_the_cases(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    t0 = time.perf_counter()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        result = _run(_grid_named("corotational-springs-a[01]"), tmp_path / "dask",
                      scheduler=cluster.scheduler_address,
                      run_case=lambda spec, out: fake_ramp(spec, out))   # a closure is fine
    assert sorted(result.ran) == ["corotational-springs-a0", "corotational-springs-a1"]
    serial = _run(_grid_named("corotational-springs-a[01]"), tmp_path / "serial", workers=1)
    a = json.loads((tmp_path / "dask" / "results.json").read_text())
    b = json.loads((tmp_path / "serial" / "results.json").read_text())
    assert _without_out(a) == _without_out(b) and not serial.errors
    assert time.perf_counter() - t0 < 20


def test_unreachable_scheduler_fails_fast_before_anything_runs(tmp_path):
    t0 = time.perf_counter()
    with pytest.raises(StudyError, match="tcp://127.0.0.1:9") as err:
        _run(_grid_named("corotational-fixed-a0"), tmp_path / "out",
             scheduler="tcp://127.0.0.1:9")
    assert time.perf_counter() - t0 < 15
    assert "cannot reach" in str(err.value)
    assert not (tmp_path / "out").exists()


# -- the command line ------------------------------------------------------------------------
def _parser():
    parser = argparse.ArgumentParser(prog="aefmu")
    sub = parser.add_subparsers(dest="command", required=True)
    study.add_parser(sub)
    return parser


def test_cli_refuses_bad_input_before_running(tmp_path, capsys):
    parser = _parser()
    with pytest.raises(SystemExit):
        parser.parse_args(["study", "--workers", "0"])
    assert "must be an integer >= 1" in capsys.readouterr().err
    args = parser.parse_args(["study", "--cases", "nope", "--out", str(tmp_path / "o")])
    with pytest.raises(StudyError, match="no such case"):
        args.func(args)
    assert not (tmp_path / "o").exists()
    for bad in ("10:5:1", "10:40:0", "a:b:c", "20,10", "-5,10"):
        with pytest.raises(SystemExit):
            parser.parse_args(["study", "--flutter-speeds", bad])
    assert parser.parse_args(["study", "--flutter-speeds", "15:45:2.5"]).flutter_speeds == \
        "15:45:2.5"
    args = parser.parse_args(["study", "--list"])
    assert args.func(args) == 0
    assert "von_karman-fixed-a4" in capsys.readouterr().out
    args = parser.parse_args(["study"])
    assert args.out == Path("docs/study") and args.workers is None


# -- the real ramp, end to end (slow: builds the FMUs of a coarse wing) ----------------------
COARSE_TOML = "[structure]\nn_chord_elements = 8\n\n[aero]\nn_chord = 8\nn_span = 8\n"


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


def test_cli_report_only_rewrites_the_report(full_study, tmp_path, capsys):
    out = tmp_path / "copy"
    shutil.copytree(full_study[0], out)
    (out / "README.md").unlink()
    (out / "results.json").unlink()
    args = _parser().parse_args(["study", "--report-only", "--out", str(out)])
    assert args.func(args) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out / 'README.md'}"
    assert json.loads((out / "results.json").read_text()) == \
        json.loads((full_study[0] / "results.json").read_text())


def test_an_interrupted_local_pool_stops_its_running_workers(tmp_path):
    executor = study._Local(2)
    started = tmp_path / "started"
    future = executor.submit(sleeper, str(started), 120.0)
    deadline = time.time() + 60
    while not started.exists() and time.time() < deadline:
        time.sleep(0.05)
    assert started.exists()
    t0 = time.perf_counter()
    executor.close(interrupted=True)                    # as after Ctrl-C in the parent
    assert time.perf_counter() - t0 < 30
    with pytest.raises(KeyboardInterrupt):
        future.result()


def test_a_second_study_on_the_same_folder_is_refused_and_a_stale_lock_taken_over(tmp_path):
    import subprocess
    import sys
    cases = _grid_named("corotational-fixed-a0")
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / study.LOCK_NAME).write_text(f"{holder.pid}\n")
        with pytest.raises(StudyError, match=rf"another aefmu study \(pid {holder.pid}\)"):
            _run(cases, tmp_path)
        assert not (tmp_path / "cases" / "corotational-fixed-a0").exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is stale, taken over and released at the end
    result = _run(cases, tmp_path)
    assert result.ran == ["corotational-fixed-a0"]
    assert not (tmp_path / study.LOCK_NAME).exists()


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


def test_a_lock_being_created_is_not_taken_for_a_stale_one(tmp_path):
    (tmp_path / study.LOCK_NAME).write_text("")      # created, its pid not yet written
    with pytest.raises(StudyError, match="another aefmu study \\(starting\\)"):
        _run(_grid_named("corotational-fixed-a0"), tmp_path)


def test_the_dearest_ramps_start_first():
    grid = {c.name: c for c in case_grid()}
    flutter = {"flutter_speed": 23.0}
    th = with_speeds(grid[study.TIME_HISTORY_CASE], flutter)   # 18.4, 19.93, 21..28.5
    down = with_speeds(grid["corotational-fixed-a0"], flutter)   # 7 up + 6 down
    plain = with_speeds(grid["corotational-fixed-a1"], flutter)  # 7 up, 4 at or above 23
    assert down.down and not plain.down
    assert study.expected_cost(plain, flutter) == 3 * 1.0 + 4 * 3.0
    assert study.expected_cost(down, flutter) == 15.0 + 3 * 1.0 + 3 * 3.0
    assert study.expected_cost(th, flutter) == 4 * 1.0 + 4 * 3.0
    assert study.expected_cost(plain, None) == 7.0              # no onset: all below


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
    assert study.finished_summary(spec, tmp_path) == summary
    states("decayed")
    assert study.finished_summary(spec, tmp_path) == summary
    states("lco")                                  # stopped while still moving: not done
    assert study.finished_summary(spec, tmp_path) is None
    (tmp_path / "points.json").unlink()
    assert study.finished_summary(spec, tmp_path) is None
    up_only = dataclasses.replace(spec, down=False)
    assert study.finished_summary(up_only, tmp_path) is None        # down points extra
    summary["points"] = summary["points"][:4]
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    assert study.finished_summary(up_only, tmp_path) == summary
    assert study.finished_summary(spec, tmp_path) is None           # no way down at all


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


def test_the_study_ramps_change_speed_as_the_ramp_does_by_default():
    from master.experiments.ramp import RampOptions
    assert study.TRANSITION_S == RampOptions().transition_s
    assert all(c.transition_s == study.TRANSITION_S for c in case_grid())


