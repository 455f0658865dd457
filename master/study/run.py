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

Every ramp case first runs the linearised flutter analysis (:mod:`master.flutter`) over
``flutter_speeds``, with its time-step study (``CaseSpec.dt_study``, default
``"refined"``: the analysis again at a half and a quarter of the study's step, the aero
step and the structural substep together, and at the paper's steps; the onset
extrapolated from the three, :mod:`master.flutter.dt_study`; ``--dt-study centred``: at
twice and half the step instead; ``--dt-study off``: none); its ramp then
spans ``N_SPEEDS`` (default 7) evenly spaced speeds from
20 % below to 20 % above that onset, each held for at most ``DWELL`` (1.5 s), coupled to
the tolerance ``TOL`` (1e-4); ``DOWN_CASES`` are ramped back down as well (``--down``: all
of them). Where the analysis finds no flutter (or fails) the span is centred on a nominal
onset instead: the paper's value where it states one (36 m/s and 57 m/s for von Kármán,
``fixed``, α = 1° and 2°), else 27 m/s, the onset Fig. 18's caption implies for α = 4°.

The flutter analyses the ramps are centred on run first, then the ramps, the dearest
first (:func:`expected_cost`), then the flutter-only analyses, which fill the slots the
last ramps leave idle.

Execution (:mod:`master.study.executors`): local processes (``ProcessPoolExecutor``,
spawn context) with ``--workers N`` (default: the cores), each limited to cores // N BLAS
threads; or, with ``--scheduler``, the workers of a Dask distributed cluster (whose
nannies start workers with one BLAS thread). ``--workers 1`` without a scheduler runs the
cases one after the other in this process. At most as many cases run at once as there are
workers, so "started" on stderr means started. The cases carry their configuration's
text, read here (:func:`master.study.grid.with_config_texts`), and the tasks of a cluster
absolute paths: a worker's folder is not this process's.

On disk, under ``--out`` (default ``docs/study``):

``flutter/<theory>-<bc>-a<α>.json``  one ``aefmu flutter --json`` summary per analysis,
                                     with ``dt_extrapolated`` where its time-step study
                                     ran (``.inputs.json`` beside it: what it was run
                                     with, its steps too; reused only for the same
                                     inputs)
``cases/<name>/``                    one ramp folder per case (``summary.json``,
                                     ``history.npz``, ``checkpoint/``, ``progress.log``);
                                     ``error.json`` while the case's last attempt failed
``study_runs.json``                  wall time and settings of every invocation
``convergence.json``                 optional, written by the convergence studies; copied
                                     into ``results.json`` and the report
``README.md``, ``*.png``, ``results.json``  the report (:mod:`master.report`),
                                     written by the command (:mod:`master.cli.study`)
                                     after the study

Resume: a case whose ``summary.json`` has a point for every entry of its schedule is kept
and skipped; a case with ``checkpoint/meta.json`` resumes through ``Ramp.run(resume=True)``;
a cached flutter summary is reused. A case that raises is reported with its error and the
other cases still finish.

The case runners are injected: ``run_case(spec, out_dir) -> ramp summary`` and
``run_flutter(spec) -> flutter summary`` (defaults: the real ramp and flutter analysis,
:mod:`master.study.runners`).
They must be picklable (module-level functions) for the process pool; Dask also takes
closures.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from master.files import read_json_or_none, write_json
from master.study.executors import make_executor, run_all, run_task
from master.study.grid import (N_SPEEDS, CaseSpec, StudyError, changed_inputs,
                               differing_inputs, expected_cost, finished_summary,
                               flutter_inputs, run_inputs, spec_record, with_config_texts,
                               with_speeds)
from master.study.lock import StudyLock
from master.study.runners import case_config, run_flutter_analysis, run_ramp_case


class StudyProgress:
    """One line per case event on a stream (stderr by default)."""

    def __init__(self, stream=None) -> None:
        self.stream = stream if stream is not None else sys.stderr

    def event(self, what: str, name: str, detail: str = "") -> None:
        print(f"study: {what:>8} {name}{(': ' + detail) if detail else ''}",
              file=self.stream, flush=True)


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
    report: dict | None = None      # what the report wrote, where the caller wrote one


def run_study(cases: list[CaseSpec], out: Path, *, workers: int | None = None,
              scheduler: str | None = None, run_case: Callable | None = None,
              run_flutter: Callable | None = None, progress: StudyProgress | None = None,
              n_speeds: int = N_SPEEDS, executor=None) -> StudyResult:
    """Run the selected cases into ``out``: the flutter analyses the ramps need, the
    ramps, then the flutter-only analyses. Raises :class:`StudyError` for bad input before
    anything runs; a failing case is recorded, never raised. The report over every case
    in ``out`` is the caller's to write (``aefmu study`` writes it,
    :func:`master.cli.study.study_and_report`)."""
    t0 = time.perf_counter()
    out = Path(out)
    run_case = run_case or run_ramp_case
    run_flutter = run_flutter or run_flutter_analysis
    progress = progress or StudyProgress()
    if n_speeds < 2:
        raise StudyError(f"n_speeds = {n_speeds}: must be >= 2")
    cases = with_config_texts(cases)
    check_dt_studies(cases)
    own_executor = executor is None
    executor = executor or make_executor(workers, scheduler)
    try:
        (out / "cases").mkdir(parents=True, exist_ok=True)
    except OSError as err:
        if own_executor:
            executor.close()
        raise StudyError(f"--out {out}: cannot create the folder: {err.strerror}") from None
    # where the workers find the folder: a cluster's run elsewhere, so an absolute path
    task_out = out.resolve() if getattr(executor, "remote", False) else out
    result = StudyResult(out, {}, {}, {}, [], [], 0.0)
    completed = interrupted = False
    try:
        lock = StudyLock(out).__enter__()
    except StudyError:
        if own_executor:
            executor.close()
        raise
    try:
        later = _flutter_phase(cases, out, executor, run_flutter, progress, result)
        _ramp_phase(cases, out, executor, run_case, progress, result, n_speeds, later,
                    task_out)
        completed = True
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        try:
            if own_executor:
                executor.close(interrupted=interrupted)
            result.wall_seconds = time.perf_counter() - t0
            _record_run(out, result, executor, scheduler, completed,
                        _settings(cases, n_speeds))
        finally:
            lock.__exit__(None, None, None)
    return result


def check_dt_studies(cases: list[CaseSpec]) -> None:
    """:class:`StudyError` before anything runs where a case's time-step study would be
    refused (:func:`master.flutter.dt_study.check_steps`: its finest step makes too many
    wake rows, or too large a wake matrix, at the lowest speed of its grid). A case whose
    configuration cannot be built here is left to its worker, which reports why."""
    from master.errors import AefmuError
    from master.flutter.dt_study import MODES, check_steps
    from master.inputs import check_speeds

    checked = set()
    for spec in cases:
        key = (spec.flutter_key, spec.flutter_speeds, spec.config_text, spec.config_path,
               spec.aero_dt, spec.structure_dt, spec.dt_study)
        if spec.kind not in ("ramp", "flutter") or spec.dt_study is None or key in checked:
            continue
        checked.add(key)
        try:
            config = case_config(spec)
            speeds = check_speeds(spec.flutter_speeds)
        except AefmuError:
            continue
        try:
            check_steps(config, speeds, MODES[spec.dt_study])
        except AefmuError as err:
            raise StudyError(f"{spec.name}: {err} (or switch the time-step study off: "
                             f"--dt-study off)") from None


def _settings(cases: list[CaseSpec], n_speeds: int) -> dict:
    """The command-line settings the cases were run with (those common to all of them)."""
    out = {"n_speeds": n_speeds}
    for name in ("config_path", "dwell", "down", "tol", "method", "modes", "rho_infinity",
                 "amplitude_decay", "aero_dt", "structure_dt", "dt_study"):
        values = {getattr(c, name) for c in cases}
        if len(values) == 1:
            out[name] = values.pop()
    return out


def _record_run(out: Path, result: StudyResult, executor, scheduler, completed,
                settings: dict | None = None) -> None:
    """Append this invocation (also an interrupted one) to ``study_runs.json``."""
    runs = read_json_or_none(out / "study_runs.json") or []
    runs.append({"finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "settings": settings,
                 "wall_seconds": round(result.wall_seconds, 3),
                 "workers": getattr(executor, "slots", None), "scheduler": scheduler,
                 "interrupted": not completed, "ran": result.ran,
                 "skipped": result.skipped, "failed": sorted(result.errors),
                 "task_wall_seconds": {k: round(v, 3) for k, v in result.task_walls.items()
                                       if math.isfinite(v)}})
    write_json(out / "study_runs.json", runs)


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
        cached = read_json_or_none(out / "flutter" / f"{key}.json")
        inputs = read_json_or_none(out / "flutter" / f"{key}.inputs.json")
        if isinstance(cached, dict) and "flutter_speed" in cached and \
                isinstance(inputs, dict) and not differing_inputs(inputs, flutter_inputs(spec)):
            result.flutter[key] = cached
            progress.event("kept", f"flutter {key}", _onset_text(cached))
            continue
        (tasks if key in for_ramps else later).append(
            (f"flutter {key}", run_task, ("flutter", run_flutter, spec, None), ""))

    def done(label, r):
        result.task_walls[label] = r["wall"]
        key = label.split(" ", 1)[1]
        path = out / "flutter" / f"{key}.json"
        if r["ok"]:
            write_json(path, r["value"])
            write_json(path.with_suffix(".inputs.json"), flutter_inputs(needed[key]))
            (path.with_suffix(".error.json")).unlink(missing_ok=True)
            result.flutter[key] = r["value"]
            progress.event("finished", label, f"{_onset_text(r['value'])} "
                                              f"({r['wall']:.0f} s)")
        else:
            write_json(path.with_suffix(".error.json"),
                       {"error": r["error"], "traceback": r["traceback"]})
            result.errors[label] = r["error"]
            progress.event("failed", label, r["error"])

    run_all(executor, tasks, progress, done)
    return later, done


def _ramp_phase(cases, out, executor, run_case, progress, result, n_speeds,
                later=((), None), task_out: Path | None = None) -> None:
    """Run the ramp cases, the dearest first, then ``later = (tasks, on_done)``; the
    workers find ``out`` as ``task_out`` (default ``out``)."""
    task_out = out if task_out is None else task_out
    tasks = []
    for spec in cases:
        if spec.kind == "flutter":
            continue
        spec = with_speeds(spec, result.flutter.get(spec.flutter_key), n_speeds)
        case_dir = out / "cases" / spec.name
        inputs = run_inputs(spec)
        changed = changed_inputs(case_dir, inputs)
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
        write_json(case_dir / "spec.json", spec_record(spec))
        write_json(case_dir / "inputs.json", inputs)
        resumed = " (resumed from its checkpoint if these FMU builds saved it)"
        note = (f"{len(spec.speeds)} speeds {spec.speeds[0]:g}..{spec.speeds[-1]:g} m/s"
                f"{resumed if resume else ''}")
        cost = expected_cost(spec, result.flutter.get(spec.flutter_key))
        tasks.append((cost, spec.name, run_task,
                      ("ramp", run_case, spec, str(task_out / "cases" / spec.name),
                       str(task_out)), note))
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
            write_json(case_dir / "summary.json", summary)
            (case_dir / "error.json").unlink(missing_ok=True)
            result.cases[name] = summary
            progress.event("finished", name, f"in {r['wall']:.0f} s, onset "
                                             f"{_onset_text(summary)}")
        else:
            write_json(case_dir / "error.json",
                       {"error": r["error"], "traceback": r["traceback"]})
            result.errors[name] = r["error"]
            progress.event("failed", name, f"after {r['wall']:.0f} s: {r['error']}")

    run_all(executor, tasks + list(later_tasks), progress, done)


def _onset_text(summary: dict) -> str:
    u, f = summary.get("flutter_speed"), summary.get("flutter_frequency_hz")
    if u is None:
        return "no flutter found"
    return f"flutter {u:.4g} m/s" + ("" if f is None else f", {f:.4g} Hz")
