"""The paper's study end to end (``aefmu study``): the case grid, run in parallel, resumable.

    aefmu study [--cases NAME|GLOB ...] [--workers N] [--scheduler ADDRESS] [--out DIR]

The grid (Attar, Dowell & White, "Modeling Delta Wing Limit-Cycle Oscillations Using a
High-Fidelity Structural Model", Journal of Aircraft, §III):

* ``corotational-{fixed,springs}-a{0,1,2,3,4}``: ramps at α = 0…4°, both root conditions;
* ``von_karman-springs-a{0,2,4}`` and ``von_karman-fixed-a{1,2}``: ramps;
* ``von_karman-fixed-a{3,4}``: the linearised flutter analysis only (the paper states only
  that the onset lies above 100 m/s there).

The time history of Figs. 18–20 (α = 4°, ``fixed``, 21 to 28.5 m/s in steps of 1.5 m/s) is
the ramp of ``corotational-fixed-a4`` (``TIME_HISTORY_CASE``): its speeds below 21 m/s come
from the flutter analysis as every ramp's, and from 21 m/s on they are the figures' speeds.
(They used to be two ramps of the same wing, of seven and six speeds, 11 of whose 13 holds
lay between 21 and 28.5 m/s.)

Every ramp case first runs the linearised flutter analysis (:mod:`master.flutter.analysis`) over
``flutter_speeds``; its ramp then spans ``N_SPEEDS`` (default 7) evenly spaced speeds from
20 % below to 20 % above that onset, each held for at most ``DWELL`` (1.5 s), coupled to
the tolerance ``TOL`` (1e-4); ``DOWN_CASES`` are ramped back down as well (``--down``: all
of them). Where the analysis finds no flutter (or fails) the span is centred on a nominal
onset instead: the paper's value where it states one (36 m/s and 57 m/s for von Kármán,
``fixed``, α = 1° and 2°), else 27 m/s, the onset Fig. 18's caption implies for α = 4°.

The flutter analyses the ramps are centred on run first, then the ramps, the dearest
first (:func:`expected_cost`), then the flutter-only analyses, which fill the slots the
last ramps leave idle.

Execution: local processes (``ProcessPoolExecutor``, spawn context) with ``--workers N``
(default: the cores), each limited to cores // N BLAS threads; or, with ``--scheduler``,
the workers of a Dask distributed cluster (whose nannies start workers with one BLAS
thread). ``--workers 1`` without a scheduler runs the cases one after the other in this
process. At most as many cases run at once as there are workers, so "started" on stderr
means started.

On disk, under ``--out`` (default ``docs/study``):

``flutter/<theory>-<bc>-a<α>.json``  one ``aefmu flutter --json`` summary per analysis
                                     (``.inputs.json`` beside it: what it was run with;
                                     reused only for the same inputs)
``cases/<name>/``                    one ramp folder per case (``summary.json``,
                                     ``history.npz``, ``checkpoint/``, ``progress.log``);
                                     ``error.json`` while the case's last attempt failed
``study_runs.json``                  wall time and settings of every invocation
``convergence.json``                 optional, written by the convergence studies; copied
                                     into ``results.json`` and the report
``README.md``, ``*.png``, ``results.json``  the report (:mod:`master.report.report`)

Resume: a case whose ``summary.json`` has a point for every entry of its schedule is kept
and skipped; a case with ``checkpoint/meta.json`` resumes through ``Ramp.run(resume=True)``;
a cached flutter summary is reused. A case that raises is reported with its error and the
other cases still finish.

The case runners are injected: ``run_case(spec, out_dir) -> ramp summary`` and
``run_flutter(spec) -> flutter summary`` (defaults: the real ramp and flutter analysis).
They must be picklable (module-level functions) for the process pool; Dask also takes
closures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import os
import sys
import time
import traceback
from concurrent import futures
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from master import inputs as arguments
from master.errors import AefmuError
from master.study.grid import (ABOVE_ONSET_COST, DOWN_CASES, DWELL, FLUTTER_SPEEDS,  # noqa: F401
                               FLUTTER_SPEEDS_ABOVE_100, FLUTTER_SPEEDS_VK_FIXED, KINDS,
                               N_SPEEDS, NOMINAL_ONSET, PAPER_ONSETS, SPAN, TIME_HISTORY_CASE,
                               TIME_HISTORY_SPEEDS, TOL, TRANSITION_S, CaseSpec, StudyError,
                               _read_json, case_grid, command_line, expected_cost,
                               finished_summary, primary_onset, ramp_speeds, select_cases,
                               with_speeds)

log = logging.getLogger(__name__)

BLAS_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
SCHEDULER_TIMEOUT_S = 5.0
#: the stored flutter summary's layout (2: with "crossings" and "primary"); a cached
#: summary of another layout is recomputed
FLUTTER_SUMMARY_VERSION = 2


# -- the default runners (imported lazily: the cores are heavy, the workers spawn) ---------
def run_flutter_analysis(spec: CaseSpec) -> dict:
    """``aefmu flutter --json`` for the case's α, root condition and theory."""
    from master.config import load_config
    from master.flutter.sweep import flutter

    config = load_config(spec.config_path)
    result = flutter(config, spec.alpha_deg, spec.bc, spec.theory, spec.flutter_speeds,
                     spec.modes)
    return result.summary() | result.details()


def run_ramp_case(spec: CaseSpec, out_dir: Path) -> dict:
    """The case's ramp (``aefmu ramp --json`` summary) into ``out_dir``; resumed from its
    checkpoint when ``spec.resume`` and the saved schedule is the spec's."""
    from master.experiments.case import Case
    from master.config import load_config
    from master.coupling.engine import CouplingSettings
    from master.experiments.ramp import CheckpointMismatch, Progress, Ramp, RampOptions

    out_dir = Path(out_dir)
    config = load_config(spec.config_path)
    options = RampOptions(speeds=spec.speeds, down=spec.down, dwell=spec.dwell,
                          min_dwell=min(0.3, spec.dwell), damped_zeta=spec.damped_zeta,
                          transition_s=spec.transition_s)
    resume = spec.resume
    if resume:
        saved = json.loads((out_dir / "run.json").read_text()) \
            if (out_dir / "run.json").is_file() else {}
        if tuple(saved.get("options", {}).get("speeds", ())) != tuple(options.speeds):
            log.warning("%s: the checkpoint's speeds differ from the case's; starting afresh",
                        spec.name)
            resume = False
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "progress.log", "a") as stream:
        def ramp():
            return Ramp(config, Case(spec.alpha_deg, spec.bc, spec.theory), options,
                        CouplingSettings(method=spec.method, tol=spec.tol), out_dir,
                        progress=Progress(stream=stream,
                                          total_sim_s=spec.dwell * spec.schedule_length))
        if resume:
            try:
                return ramp().run(resume=True, same_fmus=True)
            except CheckpointMismatch as err:   # a case's results come from one build
                log.warning("%s: %s; starting afresh", spec.name, err)
                print(f"checkpoint not resumed: {err}; starting afresh", file=stream)
        return ramp().run()


# -- workers ---------------------------------------------------------------------------------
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


def _task(kind: str, runner: Callable, spec: CaseSpec, out_dir: str | None) -> dict:
    """Run one case or analysis; never raises: the error comes back as text."""
    t0 = time.perf_counter()
    try:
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
    """The workers of a Dask distributed cluster."""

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


class StudyProgress:
    """One line per case event on a stream (stderr by default)."""

    def __init__(self, stream=None) -> None:
        self.stream = stream if stream is not None else sys.stderr

    def event(self, what: str, name: str, detail: str = "") -> None:
        print(f"study: {what:>8} {name}{(': ' + detail) if detail else ''}",
              file=self.stream, flush=True)


def _run_all(executor, tasks, progress: StudyProgress, on_done) -> None:
    """Run ``tasks`` [(label, fn, args)] at most ``executor.slots`` at a time;
    ``on_done(label, result)`` for each, in completion order."""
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


# -- one writer per study folder -------------------------------------------------------------
LOCK_NAME = ".study.lock"


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:              # exists, owned by someone else
        return True
    return True


class StudyLock:
    """An exclusive claim on a study folder, ``<out>/.study.lock`` holding the owner's pid.

    Two studies writing one folder would run the same case twice and overwrite each
    other's summaries and report. A lock whose process is gone (a killed study) is taken
    over; one held by this process is re-entered (the command holds it around
    :func:`run_study`, which takes it too).
    """

    def __init__(self, out: Path) -> None:
        self.path = Path(out) / LOCK_NAME
        self.owned = False

    def _holder(self) -> int | None:
        try:
            return int(self.path.read_text().split()[0])
        except (OSError, ValueError, IndexError):
            return None

    def _age(self) -> float:
        try:
            return time.time() - self.path.stat().st_mtime
        except OSError:
            return math.inf

    def __enter__(self) -> "StudyLock":
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise StudyError(f"--out {self.path.parent}: cannot create the folder: "
                             f"{err.strerror}") from None
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pid = self._holder()
                if pid == os.getpid():
                    return self
                if pid is None and self._age() < 5.0:
                    pid = -1                                 # just created, pid not written
                if pid == -1 or (pid is not None and _process_alive(pid)):
                    raise StudyError(
                        f"--out {self.path.parent}: another aefmu study "
                        f"({'starting' if pid == -1 else f'pid {pid}'}) is "
                        f"writing to this folder; wait for it, stop it, or use another "
                        f"--out (if no such study runs, delete {self.path})") from None
                self.path.unlink(missing_ok=True)          # stale: its process is gone
                continue
            with os.fdopen(fd, "w") as stream:
                stream.write(f"{os.getpid()}\n")
            self.owned = True
            return self
        raise StudyError(f"--out {self.path.parent}: cannot take {self.path}")

    def __exit__(self, *exc) -> None:
        if self.owned:
            self.path.unlink(missing_ok=True)
            self.owned = False


# -- files -------------------------------------------------------------------------------
def _write_json(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


# -- the study -----------------------------------------------------------------------------
@dataclass
class StudyResult:
    out: Path
    cases: dict            # name -> ramp summary (this run's or kept)
    flutter: dict          # flutter key -> flutter summary
    errors: dict           # name or "flutter <key>" -> error text
    ran: list              # names run in this invocation
    skipped: list          # names kept from an earlier run
    wall_seconds: float
    task_walls: dict = dataclasses.field(default_factory=dict)   # label -> wall s
    report: dict | None = None


def run_study(cases: list[CaseSpec], out: Path, *, workers: int | None = None,
              scheduler: str | None = None, run_case: Callable | None = None,
              run_flutter: Callable | None = None, progress: StudyProgress | None = None,
              n_speeds: int = N_SPEEDS, report: bool = True, thickness: float | None = None,
              figures: bool = True, executor=None) -> StudyResult:
    """Run the selected cases into ``out`` (the flutter analyses the ramps need, the
    ramps, then the flutter-only analyses), then write the report over every case found
    in ``out``. Raises :class:`StudyError` for bad input before anything runs; a failing
    case is recorded, never raised."""
    t0 = time.perf_counter()
    out = Path(out)
    run_case = run_case or run_ramp_case
    run_flutter = run_flutter or run_flutter_analysis
    progress = progress or StudyProgress()
    if n_speeds < 2:
        raise StudyError(f"n_speeds = {n_speeds}: must be >= 2")
    own_executor = executor is None
    executor = executor or make_executor(workers, scheduler)
    try:
        (out / "cases").mkdir(parents=True, exist_ok=True)
    except OSError as err:
        if own_executor:
            executor.close()
        raise StudyError(f"--out {out}: cannot create the folder: {err.strerror}") from None
    result = StudyResult(out, {}, {}, {}, [], [], 0.0)
    completed = interrupted = False
    try:
        lock = StudyLock(out).__enter__()
    except StudyError:
        if own_executor:
            executor.close()
        raise
    try:
        try:
            later = _flutter_phase(cases, out, executor, run_flutter, progress, result)
            _ramp_phase(cases, out, executor, run_case, progress, result, n_speeds, later)
            completed = True
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            if own_executor:
                executor.close(interrupted=interrupted)
            result.wall_seconds = time.perf_counter() - t0
            _record_run(out, result, executor, scheduler, completed,
                        _settings(cases, n_speeds))
        if report:
            from master.report import report as report_module
            grid = case_grid()
            result.report = report_module.write_report(
                out, grid_names=[c.name for c in grid], thickness=thickness,
                draw_figures=figures)
    finally:
        lock.__exit__(None, None, None)
    return result


def _settings(cases: list[CaseSpec], n_speeds: int) -> dict:
    """The command-line settings the cases were run with (those common to all of them)."""
    out = {"n_speeds": n_speeds}
    for name in ("config_path", "dwell", "down", "tol", "method", "modes"):
        values = {getattr(c, name) for c in cases}
        if len(values) == 1:
            out[name] = values.pop()
    return out


def _record_run(out: Path, result: StudyResult, executor, scheduler, completed,
                settings: dict | None = None) -> None:
    """Append this invocation (also an interrupted one) to ``study_runs.json``."""
    runs = _read_json(out / "study_runs.json") or []
    runs.append({"finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "settings": settings,
                 "wall_seconds": round(result.wall_seconds, 3),
                 "workers": getattr(executor, "slots", None), "scheduler": scheduler,
                 "interrupted": not completed, "ran": result.ran,
                 "skipped": result.skipped, "failed": sorted(result.errors),
                 "task_wall_seconds": {k: round(v, 3) for k, v in result.task_walls.items()
                                       if math.isfinite(v)}})
    _write_json(out / "study_runs.json", runs)


def _flutter_phase(cases, out, executor, run_flutter, progress, result):
    """Run the flutter analyses the ramps are centred on; return ``(tasks, on_done)`` of
    those no ramp needs (the flutter-only cases), which the ramp phase runs last, where
    they fill the slots the longest ramps leave idle at its end."""
    needed: dict[str, CaseSpec] = {}
    for spec in cases:
        if spec.kind in ("ramp", "flutter"):
            needed.setdefault(spec.flutter_key, spec)
    for_ramps = {spec.flutter_key for spec in cases if spec.kind == "ramp"}
    tasks, later = [], []
    for key, spec in needed.items():
        cached = _read_json(out / "flutter" / f"{key}.json")
        inputs = _read_json(out / "flutter" / f"{key}.inputs.json")
        if isinstance(cached, dict) and "flutter_speed" in cached and \
                inputs == _flutter_inputs(spec):
            result.flutter[key] = cached
            progress.event("kept", f"flutter {key}", _onset_text(cached))
            continue
        (tasks if key in for_ramps else later).append(
            (f"flutter {key}", _task, ("flutter", run_flutter, spec, None), ""))

    def done(label, r):
        result.task_walls[label] = r["wall"]
        key = label.split(" ", 1)[1]
        path = out / "flutter" / f"{key}.json"
        if r["ok"]:
            _write_json(path, r["value"])
            _write_json(path.with_suffix(".inputs.json"), _flutter_inputs(needed[key]))
            (path.with_suffix(".error.json")).unlink(missing_ok=True)
            result.flutter[key] = r["value"]
            progress.event("finished", label, f"{_onset_text(r['value'])} "
                                              f"({r['wall']:.0f} s)")
        else:
            _write_json(path.with_suffix(".error.json"),
                        {"error": r["error"], "traceback": r["traceback"]})
            result.errors[label] = r["error"]
            progress.event("failed", label, r["error"])

    _run_all(executor, tasks, progress, done)
    return later, done


def _flutter_inputs(spec: CaseSpec) -> dict:
    """What a cached flutter summary depends on (besides the code)."""
    config = None
    if spec.config_path is not None:
        try:
            config = Path(spec.config_path).read_text()
        except OSError:
            config = spec.config_path
    return {"alpha_deg": spec.alpha_deg, "bc": spec.bc, "theory": spec.theory,
            "flutter_speeds": spec.flutter_speeds, "modes": spec.modes, "config": config,
            "summary": FLUTTER_SUMMARY_VERSION}


def _run_inputs(spec: CaseSpec) -> dict:
    """What a case's recorded run depends on (besides the code): its spec and the text of
    its configuration file. A case is kept or resumed only where these are unchanged.
    The flutter analysis's settings act through the speeds only (the same onset gives
    the same ramp), so they are left out."""
    ignored = ("resume", "flutter_speeds", "modes", "onset_source")
    inputs = {k: v for k, v in dataclasses.asdict(spec).items() if k not in ignored}
    inputs["speeds"] = list(inputs["speeds"])
    inputs["config"] = _flutter_inputs(spec)["config"]
    return inputs


def _changed_inputs(case_dir: Path, inputs: dict) -> list[str]:
    """The names of the inputs that differ from those recorded in ``case_dir`` (empty when
    equal, or when the folder records none: a run from before inputs were recorded)."""
    recorded = _read_json(case_dir / "inputs.json")
    if not isinstance(recorded, dict):
        return []
    return sorted(k for k in set(recorded) | set(inputs) if recorded.get(k) != inputs.get(k))


def _ramp_phase(cases, out, executor, run_case, progress, result, n_speeds,
                later=((), None)) -> None:
    """Run the ramp cases, the dearest first, then ``later = (tasks, on_done)``."""
    tasks = []
    for spec in cases:
        if spec.kind == "flutter":
            continue
        spec = with_speeds(spec, result.flutter.get(spec.flutter_key), n_speeds)
        case_dir = out / "cases" / spec.name
        inputs = _run_inputs(spec)
        changed = _changed_inputs(case_dir, inputs)
        kept = finished_summary(spec, case_dir) if not changed else None
        if changed == ["down"] and not spec.down:
            # ramped up and back down: its way up is this case's whole ramp (the down
            # branch comes after it and is kept in the summary for the report)
            kept = finished_summary(dataclasses.replace(spec, down=True), case_dir)
            changed = [] if kept is not None else changed
        if kept is not None:
            result.cases[spec.name] = kept
            result.skipped.append(spec.name)
            progress.event("kept", spec.name, "finished earlier")
            continue
        if changed:
            progress.event("rerun", spec.name, "its earlier run had other inputs ("
                           + ", ".join(changed) + "); started afresh")
        resume = not changed and (case_dir / "checkpoint" / "meta.json").is_file()
        spec = dataclasses.replace(spec, resume=resume)
        case_dir.mkdir(parents=True, exist_ok=True)
        _write_json(case_dir / "spec.json", dataclasses.asdict(spec))
        _write_json(case_dir / "inputs.json", inputs)
        resumed = " (resumed from its checkpoint if these FMU builds saved it)"
        note = (f"{len(spec.speeds)} speeds {spec.speeds[0]:g}..{spec.speeds[-1]:g} m/s"
                f"{resumed if resume else ''}")
        cost = expected_cost(spec, result.flutter.get(spec.flutter_key))
        tasks.append((cost, spec.name, _task, ("ramp", run_case, spec, str(case_dir)), note))
    # the dearest first (a stable sort: equal costs keep the grid's order)
    tasks = [t[1:] for t in sorted(tasks, key=lambda t: -t[0])]
    later_tasks, later_done = later
    later_labels = {t[0] for t in later_tasks}

    def done(name, r):
        if name in later_labels:
            return later_done(name, r)
        result.task_walls[name] = r["wall"]
        case_dir = out / "cases" / name
        result.ran.append(name)
        if r["ok"]:
            summary = r["value"]
            _write_json(case_dir / "summary.json", summary)
            (case_dir / "error.json").unlink(missing_ok=True)
            result.cases[name] = summary
            progress.event("finished", name, f"in {r['wall']:.0f} s, onset "
                                             f"{_onset_text(summary)}")
        else:
            _write_json(case_dir / "error.json",
                        {"error": r["error"], "traceback": r["traceback"]})
            result.errors[name] = r["error"]
            progress.event("failed", name, f"after {r['wall']:.0f} s: {r['error']}")

    _run_all(executor, tasks + list(later_tasks), progress, done)


def _onset_text(summary: dict) -> str:
    u, f = summary.get("flutter_speed"), summary.get("flutter_frequency_hz")
    if u is None:
        return "no flutter found"
    return f"flutter {u:.4g} m/s" + ("" if f is None else f", {f:.4g} Hz")


# -- the command line -----------------------------------------------------------------------
def _speed_grid_arg(text: str) -> str:
    """A flutter-analysis speed grid, "A:B:S" or "U1,U2,...", m/s, checked; kept as text."""
    arguments.speeds(text)
    return text


def add_parser(subparsers, parents=()) -> argparse.ArgumentParser:
    """Register ``aefmu study`` on an argparse subparsers object."""
    p = subparsers.add_parser("study", parents=list(parents),
                              help="the paper's study: every case, in parallel, resumable, "
                                   "and the comparison report")
    p.add_argument("--cases", nargs="+", default=None, metavar="NAME",
                   help="case names or shell globs, e.g. 'corotational-*' (default: all; "
                        "--list shows them)")
    p.add_argument("--list", action="store_true", help="list the case names and exit")
    p.add_argument("--workers", type=arguments.positive_int, default=None,
                   help="local worker processes (default: the cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask distributed cluster, e.g. tcp://host:8786")
    p.add_argument("--out", type=Path, default=Path("docs/study"),
                   help="output folder (default docs/study)")
    p.add_argument("--config", type=Path, default=None,
                   help="wing configuration TOML (default: the paper's wing)")
    p.add_argument("--n-speeds", type=arguments.positive_int, default=N_SPEEDS,
                   help=f"ramp speeds per case, over +-{SPAN * 100:.0f} %% of the onset "
                        f"(default {N_SPEEDS})")
    p.add_argument("--dwell", type=arguments.positive_float, default=DWELL, metavar="S",
                   help=f"longest hold at one speed, s (default {DWELL:g})")
    p.add_argument("--down", action="store_true",
                   help=f"ramp every case back down too (LCO hysteresis; without it "
                        f"{' and '.join(DOWN_CASES)} are)")
    p.add_argument("--tol", type=arguments.tolerance, default=TOL,
                   help=f"coupling tolerance of the ramps (default {TOL:g})")
    p.add_argument("--flutter-speeds", type=_speed_grid_arg, default=None, metavar="A:B:S",
                   help=f"speed grid of every linearised flutter analysis, m/s (default "
                        f"{FLUTTER_SPEEDS}; {FLUTTER_SPEEDS_VK_FIXED} for von Kármán fixed; "
                        f"{FLUTTER_SPEEDS_ABOVE_100} for the flutter-only cases)")
    p.add_argument("--modes", type=arguments.positive_int, default=16,
                   help="deformed-state modes of the flutter analysis (default 16)")
    p.add_argument("--report-only", action="store_true",
                   help="only regenerate the report from what --out holds")
    p.add_argument("--reanalyse", action="store_true",
                   help="recompute every finished case's and convergence run's summary "
                        "from its recorded history with the current post-processing, then "
                        "the report (nothing is simulated)")
    p.add_argument("--convergence", nargs="*", default=None, metavar="STUDY",
                   help="run the convergence and sensitivity studies (default: all of "
                        "structural_mesh vlm_mesh time_step time_step_lco wake_length "
                        "spring_stiffness load_transfer study_resolution deformed_modes) "
                        "into --out, "
                        "then the report; cases are not run")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """``aefmu study`` from parsed arguments; returns the exit status (1 when a case
    failed)."""
    config_path = None if args.config is None else str(args.config)
    if args.n_speeds < 2:
        raise StudyError(f"--n-speeds {args.n_speeds}: must be >= 2")
    if not 0 < args.tol < 1:
        raise StudyError(f"--tol {args.tol}: must lie in (0, 1)")
    grid = case_grid(config_path=config_path, dwell=args.dwell, down=args.down, tol=args.tol,
                     modes=args.modes)
    if args.flutter_speeds:
        grid = [dataclasses.replace(c, flutter_speeds=args.flutter_speeds) for c in grid]
    if args.list:
        for spec in grid:
            print(f"{spec.name:40s} {spec.kind}")
        return 0
    selected = select_cases(grid, args.cases)
    thickness = _thickness(config_path)
    with StudyLock(args.out):
        return _study_command(args, grid, selected, thickness)


def _study_command(args, grid, selected, thickness) -> int:
    """The body of ``aefmu study`` once the arguments are checked and --out is claimed."""
    if args.reanalyse:
        return reanalyse_study(args.out, grid, thickness)
    if args.convergence is not None:
        from master.report.report import write_report
        from master.study import run as run_convergence
        from master.study.sensitivity import studies
        unknown = [n for n in args.convergence if n not in studies()
                   and n != "deformed_modes"]
        if unknown:
            raise StudyError(f"--convergence {', '.join(unknown)}: no such study; valid "
                             f"names: {', '.join(studies())}, deformed_modes")
        t0 = time.perf_counter()
        run_convergence(args.out, args.convergence)
        print(f"convergence studies: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        written = write_report(args.out, grid_names=[c.name for c in grid],
                               thickness=thickness)
        print(f"wrote {written['readme']}")
        return 0
    if args.report_only:
        from master.report.report import write_report
        written = write_report(args.out, grid_names=[c.name for c in grid],
                               thickness=thickness)
        print(f"wrote {written['readme']}")
        return 0
    result = run_study(selected, args.out, workers=args.workers, scheduler=args.scheduler,
                       n_speeds=args.n_speeds, thickness=thickness)
    print(f"study: {len(result.ran)} run, {len(result.skipped)} kept, {len(result.errors)} "
          f"failed in {result.wall_seconds:.0f} s", file=sys.stderr)
    print(f"wrote {result.report['readme'] if result.report else args.out}")
    return 1 if result.errors else 0


def reanalyse_study(out: Path, grid: list[CaseSpec], thickness: float | None) -> int:
    """``aefmu study --reanalyse``: every case folder with a summary and a history, and
    every convergence LCO run, re-analysed (:func:`master.experiments.ramp.reanalyse`); the
    convergence table rebuilt from its cached rows; the report rewritten."""
    from master.study import sensitivity
    from master.experiments.ramp import reanalyse
    from master.report.report import write_report

    out = Path(out)
    done = []
    for folder in sorted((out / "cases").glob("*")) if (out / "cases").is_dir() else []:
        if (folder / "summary.json").is_file() and (folder / "history.npz").is_file():
            reanalyse(folder)
            done.append(folder.name)
            print(f"study: re-analysed {folder.name}", file=sys.stderr)
    n = sensitivity.reanalyse(out)
    if n:
        sensitivity.refresh_table(out)
    print(f"study: {len(done)} case(s) and {n} convergence run(s) re-analysed",
          file=sys.stderr)
    written = write_report(out, grid_names=[c.name for c in grid], thickness=thickness)
    print(f"wrote {written['readme']}")
    return 0


def _thickness(config_path: str | None) -> float | None:
    try:
        from master.config import load_config
        return float(load_config(config_path).material.thickness)
    except AefmuError as err:
        raise StudyError(f"--config {config_path}: {err}") from None
