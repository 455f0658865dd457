"""Where the study's tasks run: in this process one after the other (:class:`_Serial`),
in local processes (:class:`_Local`: a spawn-context ``ProcessPoolExecutor``, each
worker limited to cores // N BLAS threads), or on the workers of a Dask distributed
cluster (:class:`_Dask`, whose nannies start workers with one BLAS thread); and the
loop that keeps at most as many tasks running as there are workers (:func:`run_all`), so
that "started" on stderr means started.

A task is :func:`run_task` of a runner and a case: it never raises (the error comes back
as text), so that one failed case does not stop the study. A ramp task first checks that
its worker sees and can write the study's folder (:func:`master.study.lock.check_study_folder`).
"""

from __future__ import annotations

import os
import time
import traceback
from concurrent import futures
from pathlib import Path
from typing import Callable

from master.study.grid import CaseSpec, StudyError
from master.study.lock import check_study_folder

BLAS_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
SCHEDULER_TIMEOUT_S = 5.0


def blas_threads(workers: int, cores: int | None = None) -> int:
    """BLAS threads per worker so that workers × threads <= cores (at least 1)."""
    cores = cores or os.cpu_count() or 1
    return max(1, cores // max(1, workers))


def _init_worker(threads: int) -> None:
    """Process-pool initializer: the BLAS thread limit, set before numpy loads; Python's
    SIGINT handler (a worker spawned by a parent that ignores SIGINT would inherit that),
    so that :meth:`_Local.close` can interrupt it."""
    import signal
    signal.signal(signal.SIGINT, signal.default_int_handler)
    for name in BLAS_VARIABLES:
        os.environ[name] = str(threads)
    import numpy  # noqa: F401  (loads BLAS under the limit just set)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:                  # the environment variables alone then
        return
    threadpool_limits(limits=threads)


def run_task(kind: str, runner: Callable, spec: CaseSpec, out_dir: str | None,
             study_dir: str | None = None) -> dict:
    """Run one case (``kind`` "ramp": ``runner(spec, out_dir)``) or analysis ("flutter":
    ``runner(spec)``); never raises: the error comes back as text. ``study_dir``, where
    given, is checked first (:func:`~master.study.lock.check_study_folder`)."""
    t0 = time.perf_counter()
    try:
        if study_dir is not None:
            check_study_folder(Path(study_dir))
        value = runner(spec) if kind == "flutter" else runner(spec, Path(out_dir))
        return {"ok": True, "value": value, "wall": time.perf_counter() - t0}
    except BaseException as err:  # noqa: BLE001 - a failed case must not stop the study
        if isinstance(err, KeyboardInterrupt):
            raise
        return {"ok": False, "error": f"{type(err).__name__}: {err}",
                "traceback": traceback.format_exc(), "wall": time.perf_counter() - t0}


class _Serial:
    """Runs each task when submitted, in this process."""

    slots = 1
    #: whether the workers may run in another folder or on another machine (then the
    #: tasks are given absolute paths)
    remote = False

    def submit(self, fn, *args):
        future = futures.Future()
        future.set_result(fn(*args))
        return future

    def wait_first(self, pending):
        return set(pending)

    def close(self, interrupted: bool = False):
        pass


class _Local:
    """A spawn-context process pool with the BLAS limit in every worker.

    The limit is in the environment the workers start with (set here for the pool's
    lifetime, as the workers spawn on demand), so it holds before anything in a worker
    imports numpy; the initializer applies it again through threadpoolctl, for BLAS
    libraries the worker's start-up may already have loaded.
    """

    remote = False

    def __init__(self, workers: int) -> None:
        import multiprocessing
        self.slots = workers
        threads = blas_threads(workers)
        self._saved_env = {k: os.environ.get(k) for k in BLAS_VARIABLES}
        os.environ.update({k: str(threads) for k in BLAS_VARIABLES})
        self.pool = futures.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker, initargs=(threads,))

    def submit(self, fn, *args):
        return self.pool.submit(fn, *args)

    def wait_first(self, pending):
        return futures.wait(pending, return_when=futures.FIRST_COMPLETED).done

    def close(self, interrupted: bool = False):
        """Shut the pool down after its running tasks; ``interrupted`` (Ctrl-C reached
        this process, perhaps not the workers: ``kill -INT`` of the parent alone) first
        passes SIGINT on to the workers, so that their cases stop at the next step and
        keep their checkpoints instead of running to the end."""
        if interrupted:
            import signal
            processes = getattr(self.pool, "_processes", None) or {}    # pid -> Process
            for process in list(processes.values()):
                try:
                    os.kill(process.pid, signal.SIGINT)
                except (OSError, AttributeError):
                    pass
        try:
            self.pool.shutdown(wait=True, cancel_futures=True)
        finally:
            for key, value in self._saved_env.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value


class _Dask:
    """The workers of a Dask distributed cluster (started anywhere: their folder is not
    this process's, so tasks carry absolute paths and the configuration's text)."""

    remote = True

    def __init__(self, address: str, timeout: float = SCHEDULER_TIMEOUT_S) -> None:
        try:
            from dask.distributed import Client
        except ImportError:
            raise StudyError("--scheduler needs dask.distributed: pip install "
                             "'aefmu[study]'") from None
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            raise StudyError(f"--scheduler {address}: cannot reach a Dask scheduler within "
                             f"{timeout:g} s ({type(err).__name__}: {err})") from None
        self.slots = max(1, sum(self.client.nthreads().values()))

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def wait_first(self, pending):
        from dask.distributed import wait
        with self.client.as_current():           # wait() looks for the current client
            return set(wait(list(pending), return_when="FIRST_COMPLETED").done)

    def close(self, interrupted: bool = False):
        self.client.close()


def make_executor(workers: int | None = None, scheduler: str | None = None):
    """The executor for ``--workers``/``--scheduler`` (checked; a scheduler is contacted)."""
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers
                                or workers < 1):
        raise StudyError(f"--workers {workers!r}: must be an integer >= 1")
    if scheduler:
        return _Dask(scheduler)
    workers = workers or os.cpu_count() or 1
    return _Serial() if workers == 1 else _Local(int(workers))


def run_all(executor, tasks, progress, on_done) -> None:
    """Run ``tasks`` [(label, fn, args, note)] at most ``executor.slots`` at a time,
    saying each start to ``progress.event``; ``on_done(label, result)`` for each, in
    completion order."""
    queue = list(tasks)
    pending: dict = {}
    while queue or pending:
        while queue and len(pending) < executor.slots:
            label, fn, args, note = queue.pop(0)
            progress.event("started", label, note)
            pending[executor.submit(fn, *args)] = label
        for future in executor.wait_first(pending):
            label = pending.pop(future)
            try:
                result = future.result()
            except BaseException as err:  # noqa: BLE001 - a dead worker is a failed case
                if isinstance(err, KeyboardInterrupt):
                    raise
                result = {"ok": False, "error": f"{type(err).__name__}: {err}",
                          "traceback": "", "wall": float("nan")}
            on_done(label, result)
