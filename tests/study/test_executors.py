"""Where the study's tasks run (master/study/executors.py): the serial executor, the
local process pool and its BLAS limit, a Dask cluster (a LocalCluster, and a real
scheduler with workers started as processes elsewhere)."""

from __future__ import annotations

import json
import os
import time

import pytest
from study_fakes import _grid_named, _run, _without_out, blas_probe, fake_ramp, sleeper

from master.study import executors
from master.study.executors import make_executor
from master.study.grid import StudyError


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
