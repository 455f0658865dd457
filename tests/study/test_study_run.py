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

from master.study import run as study
from master.report.report import FLUTTER_KEYS, RAMP_KEYS, claims, write_report
from master.study.run import (CaseSpec, StudyError, case_grid, make_executor, ramp_speeds,
                          run_study, select_cases, with_speeds)

THICKNESS = 1.6e-3
VERDICTS = ("agree", "disagree", "not computed")


# -- synthetic physics ---------------------------------------------------------------------
def onset(theory: str, bc: str, alpha: float) -> tuple[float | None, float]:
    """(flutter speed m/s or None, frequency Hz) of the synthetic wing."""
    if theory == "corotational":
        return 25.0 + 0.5 * alpha, 20.0
    if bc == "springs":
        return 22.0 + alpha, 18.0
    return {1.0: (36.0, 42.5), 2.0: (57.0, 114.0)}.get(alpha, (None, 30.0))


def _speeds(text: str) -> list[float]:
    a, b, s = (float(x) for x in text.split(":"))
    return [a + k * s for k in range(int(round((b - a) / s)) + 1)]


def fake_flutter(spec: CaseSpec) -> dict:
    uf, f0 = onset(spec.theory, spec.bc, spec.alpha_deg)
    points = []
    for U in _speeds(spec.flutter_speeds):
        z0 = 0.05 if uf is None else 0.01 * (uf - U) / uf
        points.append({"U": U, "damping_ratios": [z0, 0.05], "frequencies_hz": [f0, 3 * f0]})
    return {"alpha_deg": spec.alpha_deg, "bc": spec.bc, "theory": spec.theory,
            "flutter_speed": uf, "flutter_frequency_hz": None if uf is None else f0,
            "modes": spec.modes, "points": points}


def fake_ramp(spec: CaseSpec, out_dir: Path) -> dict:
    uf, f0 = onset(spec.theory, spec.bc, spec.alpha_deg)
    spring_factor = 1.0 + 0.05 * (4.0 - spec.alpha_deg) / 4.0 if spec.bc == "springs" else 1.0
    ratio = 2.0 if spec.theory == "von_karman" else 1.0
    schedule = [(U, "up") for U in spec.speeds]
    if spec.down:
        schedule += [(U, "down") for U in reversed(spec.speeds[:-1])]
    points = []
    for U, branch in schedule:
        above = U > uf
        f = f0 * (1 + 0.001 * (U - uf))
        points.append({"U": U, "branch": branch, "mean_tip_uz": 1e-3 * spec.alpha_deg,
                       "tip_vz_amplitude": 0.5 * (U - uf) * spring_factor if above else None,
                       "tip_uz_amplitude_over_h": (0.5 * (U - uf) / (2 * math.pi * f)
                                                   / THICKNESS) if above else None,
                       "frequency_hz": f, "inplane_frequency_hz": ratio * f,
                       "damping_ratio": 0.01 * (uf - U) / uf, "subiterations_mean": 2.2,
                       "rejected_steps": 0})
    if spec.kind == "time_history" or spec.name == study.TIME_HISTORY_CASE:
        t = np.linspace(0.0, 0.5 * len(spec.speeds), 50 * len(spec.speeds))
        U = np.repeat(spec.speeds, 50)
        np.savez(Path(out_dir) / "history.npz", t=t, U=U, tip_uz=1e-3 * np.sin(60 * t),
                 tip_ux=1e-5 * np.sin(60 * t), tip_uy=2e-5 * np.sin(60 * t))
    return {"alpha_deg": spec.alpha_deg, "bc": spec.bc, "theory": spec.theory,
            "tol": spec.tol, "method": spec.method, "flutter_speed": uf,
            "flutter_frequency_hz": f0, "flutter_speed_from_amplitude": uf,
            "points": points, "wall_seconds": 1.0,
            "simulated_seconds": 2.0 * len(schedule), "out": str(out_dir)}


def failing_ramp(spec: CaseSpec, out_dir: Path) -> dict:
    if spec.name == "corotational-fixed-a1":
        raise RuntimeError("the coupling diverged at t = 1.25 s")
    return fake_ramp(spec, out_dir)


def interrupting_ramp(spec: CaseSpec, out_dir: Path) -> dict:
    """Records each call; the first call of corotational-fixed-a1 leaves a partial summary
    and a checkpoint behind and is interrupted (Ctrl-C)."""
    with open(Path(out_dir).parents[1] / "calls.jsonl", "a") as fh:
        fh.write(json.dumps({"name": spec.name, "resume": spec.resume}) + "\n")
    if spec.name == "corotational-fixed-a1" and not spec.resume:
        partial = fake_ramp(spec, out_dir)
        partial["points"] = partial["points"][:3]
        (Path(out_dir) / "summary.json").write_text(json.dumps(partial))
        (Path(out_dir) / "checkpoint").mkdir()
        (Path(out_dir) / "checkpoint" / "meta.json").write_text('{"index": 3}')
        raise KeyboardInterrupt
    return fake_ramp(spec, out_dir)


def sleeper(started: str, seconds: float) -> str:
    """A task that says it has started and then waits (for the pool's interruption)."""
    Path(started).write_text("started")
    t0 = time.time()
    while time.time() - t0 < seconds:
        time.sleep(0.05)
    return "finished"


def recording_ramp(spec: CaseSpec, out_dir: Path) -> dict:
    """Records each call as :func:`interrupting_ramp` does, and never interrupts."""
    with open(Path(out_dir).parents[1] / "calls.jsonl", "a") as fh:
        fh.write(json.dumps({"name": spec.name, "resume": spec.resume}) + "\n")
    return fake_ramp(spec, out_dir)


def blas_probe() -> tuple[str | None, int]:
    from threadpoolctl import threadpool_info
    return (os.environ.get("OPENBLAS_NUM_THREADS"),
            max((i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"),
                default=-1))


class Quiet:
    def __init__(self):
        self.lines = []

    def event(self, what, name, detail=""):
        self.lines.append((what, name, detail))


def _run(cases, out, **kw):
    kw.setdefault("run_case", fake_ramp)
    kw.setdefault("run_flutter", fake_flutter)
    kw.setdefault("progress", Quiet())
    kw.setdefault("thickness", THICKNESS)
    kw.setdefault("workers", 1)
    kw.setdefault("figures", False)          # drawn in test_figures_in_the_papers_layout
    return run_study(cases, out, **kw)


def _grid_named(*names):
    return select_cases(case_grid(), list(names))


def _without_out(results: dict) -> dict:
    return [{k: v for k, v in c.items() if k != "out"} for c in results["cases"]]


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


# -- the report ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def full_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    result = _run(case_grid(down=True), out, workers=1, figures=True)
    return out, result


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
