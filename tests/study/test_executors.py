"""Where the study's tasks run (master/study/executors.py): the serial executor, the
local process pool and its BLAS limit, a Dask cluster (a LocalCluster, and a real
scheduler with workers started as processes elsewhere)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from study_fakes import (_grid_named, _run, _without_out, blas_probe, configured_flutter,
                         configured_ramp, fake_ramp, sleeper)

from master.study import executors
from master.study.executors import make_executor, run_task
from master.study.grid import StudyError, case_grid, select_cases


@pytest.mark.parametrize("workers", [0, -2, 1.5, True])
def test_bad_worker_counts_are_refused(workers):
    with pytest.raises(StudyError, match="--workers"):
        make_executor(workers)


def test_blas_threads_times_workers_within_cores():
    for cores in (1, 2, 8):
        for workers in (1, 2, 3, 8, 16):
            threads = executors.blas_threads(workers, cores)
            assert threads >= 1 and (workers * threads <= cores or threads == 1)


@pytest.fixture(scope="module")
def pool():
    executor = executors._Local(2)
    yield executor
    executor.close()


def test_pool_workers_limit_blas_threads(monkeypatch):
    for name in executors.BLAS_VARIABLES:       # what the parent would hand down otherwise
        monkeypatch.setenv(name, "4")
    executor = executors._Local(2)
    try:
        results = [f.result() for f in [executor.submit(blas_probe) for _ in range(4)]]
    finally:
        executor.close()
    threads = executors.blas_threads(2)
    assert threads * 2 <= max(2, os.cpu_count())
    assert all(r == (str(threads), threads) for r in results)


def test_pool_restores_the_parents_environment(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "7")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    executor = executors._Local(2)
    try:
        assert os.environ["OPENBLAS_NUM_THREADS"] == str(executors.blas_threads(2))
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


def test_an_interrupted_local_pool_stops_its_running_workers(tmp_path):
    executor = executors._Local(2)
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


# -- a real Dask cluster: scheduler and workers started as processes in another folder -------
WORKTREE = Path(__file__).resolve().parents[2]
WING_TOML = "[material]\nthickness = 1.7e-3\n"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args, cwd, log):
    """A ``dask`` command in its own process group (the nanny's workers are its children),
    with this worktree's ``master`` and the tests' stand-ins importable."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(WORKTREE), str(WORKTREE / "tests")] + [p for p in
                                                    [os.environ.get("PYTHONPATH")] if p]))
    return subprocess.Popen([sys.executable, "-m", "dask", *args], cwd=cwd, env=env,
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def _stop(process) -> None:
    if process.poll() is not None:
        return
    for sig, wait in ((signal.SIGTERM, 15), (signal.SIGKILL, 5)):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            return
        try:
            process.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


@pytest.fixture
def dask_cluster(tmp_path):
    """``dask scheduler`` on a free port of 127.0.0.1 and ``dask worker --nworkers 2
    --nthreads 1``, both started in ``tmp_path/elsewhere``; stopped whatever happens."""
    distributed = pytest.importorskip("dask.distributed")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    address = f"tcp://127.0.0.1:{_free_port()}"
    processes = []
    with open(elsewhere / "dask.log", "w") as log:
        try:
            processes.append(_start(["scheduler", "--host", "127.0.0.1", "--port",
                                     address.rsplit(":", 1)[1], "--no-dashboard"],
                                    elsewhere, log))
            processes.append(_start(["worker", address, "--nworkers", "2", "--nthreads", "1",
                                     "--no-dashboard"], elsewhere, log))
            with distributed.Client(address, timeout=30, set_as_default=False) as client:
                client.wait_for_workers(2, timeout=60)
            yield address, elsewhere
        finally:
            for process in reversed(processes):
                _stop(process)


def test_a_dask_cluster_started_elsewhere_runs_a_study_of_a_relative_config(
        dask_cluster, tmp_path, monkeypatch):
    """The configuration and the output folder named relative to this process's folder:
    the workers, started in another folder, get the configuration's text and the folder's
    absolute path (issue 21, item 6: they used to fail on "cannot read configuration")."""
    address, elsewhere = dask_cluster
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    Path("wing.toml").write_text(WING_TOML)
    names = ["corotational-fixed-a1", "corotational-springs-a1"]
    cases = select_cases(case_grid(config_path="wing.toml"), names)
    t0 = time.perf_counter()
    result = _run(cases, Path("out"), scheduler=address, workers=None,
                  run_case=configured_ramp, run_flutter=configured_flutter)
    assert not result.errors, result.errors
    assert sorted(result.ran) == names
    assert time.perf_counter() - t0 < 60
    for key in ("corotational-fixed-a1", "corotational-springs-a1"):
        assert result.flutter[key]["thickness"] == 1.7e-3          # the shipped wing
    for name in names:
        worker = json.loads((here / "out" / "cases" / name / "worker.json").read_text())
        assert worker["thickness"] == 1.7e-3
        assert Path(worker["cwd"]).resolve() == elsewhere.resolve()
        assert Path(result.cases[name]["out"]) == (here / "out" / "cases" / name).resolve()
        inputs = json.loads((here / "out" / "cases" / name / "inputs.json").read_text())
        assert inputs["config_path"] == "wing.toml" and inputs["config"] == WING_TOML
    assert json.loads((here / "out" / "results.json").read_text())["cases"]


def test_a_ramp_task_on_a_worker_that_does_not_see_the_study_folder_fails_clearly(tmp_path):
    """A worker without the output folder on a shared file system would write the case
    into a folder of its own disk: the task refuses, naming what the cluster needs."""
    spec = _grid_named("corotational-fixed-a0")[0]
    case_dir = tmp_path / "cases" / spec.name
    r = run_task("ramp", fake_ramp, spec, str(case_dir), str(tmp_path))
    assert not r["ok"] and r["error"].startswith("StudyError: worker on ")
    assert "shared with the machine that runs aefmu study" in r["error"]
    assert not case_dir.exists()
    r = run_task("flutter", lambda s: {"flutter_speed": None}, spec, None)   # no folder
    assert r["ok"] and r["value"] == {"flutter_speed": None}
