"""``aefmu study``: the paper's study from the command line, and its report.

    aefmu study [--cases NAME|GLOB ...] [--workers N] [--scheduler ADDRESS] [--out DIR]
    aefmu study --report-only | --reanalyse | --convergence [STUDY ...]  [--out DIR]
    aefmu study --robustness | --integrators | --lco-steps  [--cases NAME ...] [--out DIR]

The command checks its arguments, claims ``--out`` (:class:`~master.study.lock.StudyLock`)
for the whole command, runs the study (:func:`master.study.run.run_study`), the
re-analysis (:mod:`master.study.reanalyse`) or the convergence studies
(:mod:`master.study.sensitivity`), and then writes the report over every case in ``--out``
(:func:`master.report.write_report`). The study itself knows nothing of the report (the
report reads the study's grid: it sits above it).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from master import inputs as arguments
from master.cli import arguments as cli_arguments
from master.errors import AefmuError
from master.study.grid import (DOWN_CASES, DT_STUDY_MODES, DWELL, FLUTTER_SPEEDS,
                               FLUTTER_SPEEDS_ABOVE_100, FLUTTER_SPEEDS_VK_FIXED, N_SPEEDS,
                               SPAN, TOL, StudyError, case_default, case_grid,
                               select_cases)
from master.study.executors import make_executor
from master.study.lock import StudyLock
from master.study.run import StudyResult, run_study


def write_study_report(out: Path, thickness: float | None, figures: bool = True) -> dict:
    """The report over every case in ``out`` (README.md, the figures unless ``figures``
    is false, results.json), the grid's cases in the grid's order; what it wrote."""
    from master.report import write_report

    return write_report(out, grid_names=[c.name for c in case_grid()], thickness=thickness,
                        draw_figures=figures)


def study_and_report(cases, out: Path, *, thickness: float | None = None,
                     figures: bool = True, **options) -> StudyResult:
    """:func:`~master.study.run.run_study` (``options`` are its keywords), then the report
    over every case in ``out``, as ``aefmu study`` does; the result's ``report`` is what
    the report wrote. An interrupted study writes no report."""
    result = run_study(cases, out, **options)
    result.report = write_study_report(out, thickness, figures)
    return result


# -- the command line -----------------------------------------------------------------------
def _speed_grid_arg(text: str) -> str:
    """A flutter-analysis speed grid, "A:B:S" or "U1,U2,...", m/s, checked; kept as text."""
    arguments.speeds(text)
    return text


def add_parser(subparsers, parents=()) -> argparse.ArgumentParser:
    """Register ``aefmu study`` on an argparse subparsers object."""
    modes = case_default("modes")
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
    cli_arguments.add_integrator(p)
    p.add_argument("--aero-dt", type=arguments.positive_float, default=None, metavar="S",
                   help="aero step of every case, s (default: the configuration's "
                        "[aero] dt)")
    p.add_argument("--structure-dt", type=arguments.positive_float, default=None,
                   metavar="S", help="largest structural substep of every case, s "
                                     "(default: the configuration's [structure] "
                                     "max_substep)")
    dt_study = case_default("dt_study")
    p.add_argument("--dt-study", choices=[*DT_STUDY_MODES, "off"], default=dt_study,
                   help=f"the time-step study of every linearised analysis: centred "
                        f"(2h, h, h/2 about the study's step h), refined (h, h/2, h/4, as "
                        f"aefmu flutter --dt-study) or off (default {dt_study})")
    p.add_argument("--tol", type=arguments.tolerance, default=TOL,
                   help=f"coupling tolerance of the ramps (default {TOL:g})")
    p.add_argument("--flutter-speeds", type=_speed_grid_arg, default=None, metavar="A:B:S",
                   help=f"speed grid of every linearised flutter analysis, m/s (default "
                        f"{FLUTTER_SPEEDS}; {FLUTTER_SPEEDS_VK_FIXED} for von Kármán fixed; "
                        f"{FLUTTER_SPEEDS_ABOVE_100} for the flutter-only cases)")
    p.add_argument("--modes", type=arguments.positive_int, default=modes,
                   help=f"deformed-state modes of the flutter analysis (default {modes})")
    p.add_argument("--report-only", action="store_true",
                   help="only regenerate the report from what --out holds")
    p.add_argument("--reanalyse", action="store_true",
                   help="recompute every finished case's and convergence run's summary "
                        "from its recorded history with the current post-processing, then "
                        "the report (nothing is simulated)")
    p.add_argument("--robustness", action="store_true",
                   help="run the robustness cases (the reduced-mesh alpha = 4 deg ramp to "
                        "28.5 m/s; 3 s holds at 30 and 32 m/s, alpha = 0 at 30 m/s, von "
                        "Karman and linear at 28 m/s) into --out/robustness/ (--cases "
                        "selects among them, --list lists them), then the report")
    p.add_argument("--integrators", action="store_true",
                   help="measure the candidate time integrators of the structure (onsets at "
                        "alpha = 0 and 4 deg, the reduced-mesh ramp, the LCO at 26 m/s) into "
                        "--out/integrators/ (--cases selects tasks, e.g. 'rho0.9-*'), then "
                        "the report")
    p.add_argument("--lco-steps", action="store_true",
                   help="run the LCO at alpha = 0 and 4 deg, fixed, at three time steps "
                        "(5e-4, 2.5e-4, 1.25e-4 s, aero and structure together) into "
                        "--out/lco_steps/ (--cases selects runs, e.g. 'lco-a4-*'), then the "
                        "report")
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
    arguments.check_tolerance(args.tol, "--tol")
    grid = case_grid(config_path=config_path, dwell=args.dwell, down=args.down, tol=args.tol,
                     modes=args.modes, rho_infinity=args.rho_infinity,
                     amplitude_decay=args.amplitude_decay, aero_dt=args.aero_dt,
                     structure_dt=args.structure_dt,
                     dt_study=None if args.dt_study == "off" else args.dt_study)
    if args.flutter_speeds:
        grid = [dataclasses.replace(c, flutter_speeds=args.flutter_speeds) for c in grid]
    if args.robustness or args.integrators or args.lco_steps:
        return _robustness(args, config_path)
    if args.list:
        for spec in grid:
            print(f"{spec.name:40s} {spec.kind}")
        return 0
    selected = select_cases(grid, args.cases)
    thickness = _thickness(config_path)
    _check_convergence(args.convergence)
    if args.out.exists() and not args.out.is_dir():
        raise StudyError(f"--out {args.out}: exists and is not a folder")
    # the workers (and a scheduler's address) are checked before --out is claimed
    runs_cases = not (args.reanalyse or args.report_only or args.convergence is not None)
    executor = make_executor(args.workers, args.scheduler) if runs_cases else None
    interrupted = False
    try:
        with StudyLock(args.out):
            return _study_command(args, selected, thickness, executor)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        if executor is not None:
            executor.close(interrupted=interrupted)


def _robustness(args, config_path: str | None) -> int:
    """``aefmu study --robustness`` / ``--integrators`` / ``--lco-steps``: those cases, then
    the report."""
    from master.study.integrators import run_integrators
    from master.study.robustness import robustness_cases, run_robustness

    modes = [m for m in ("robustness", "integrators", "lco_steps") if getattr(args, m)]
    what = "--" + modes[0].replace("_", "-")
    if len(modes) > 1:
        raise StudyError(" and ".join("--" + m.replace("_", "-") for m in modes)
                         + ": run one at a time")
    if config_path is not None:
        raise StudyError(f"--config {config_path}: the {what} cases use the paper's wing and "
                         f"the reduced-mesh companion's configuration; run without --config")
    if args.lco_steps:
        return _lco_steps(args)
    if args.integrators:
        if args.out.exists() and not args.out.is_dir():
            raise StudyError(f"--out {args.out}: exists and is not a folder")
        with StudyLock(args.out):
            rows = run_integrators(args.out, names=args.cases, workers=args.workers,
                                   tol=args.tol)
            _report(args.out, _thickness(None))
        return 0 if all(r.get("onset_a0") is not None for r in rows) else 1
    integrator = {"rho_infinity": args.rho_infinity, "amplitude_decay": args.amplitude_decay}
    if args.list:
        for case in robustness_cases(args.tol, **integrator):
            print(f"{case.name:40s} {case.description}")
        return 0
    if args.out.exists() and not args.out.is_dir():
        raise StudyError(f"--out {args.out}: exists and is not a folder")
    with StudyLock(args.out):
        rows = run_robustness(args.out, names=args.cases, workers=args.workers, tol=args.tol,
                              **integrator)
        _report(args.out, _thickness(None))
    failed = [r["name"] for r in rows if not r.get("completed")]
    return 1 if failed else 0


def _lco_steps(args) -> int:
    """``aefmu study --lco-steps``: the LCO runs at three steps, then the report; 1 where a
    run failed."""
    from master.study.lco_steps import lco_step_tasks, run_lco_steps

    if args.list:
        for spec in lco_step_tasks(args.tol):
            print(f"{spec.name:40s} alpha = {spec.alpha_deg:g} deg, {spec.speeds[-1]:g} m/s, "
                  f"step {spec.aero_dt:g} s")
        return 0
    if args.out.exists() and not args.out.is_dir():
        raise StudyError(f"--out {args.out}: exists and is not a folder")
    with StudyLock(args.out):
        table = run_lco_steps(args.out, names=args.cases, workers=args.workers, tol=args.tol)
        _report(args.out, _thickness(None))
    failed = [r["name"] for c in table["cases"] for r in c["runs"] if r.get("error")]
    return 1 if failed else 0


def _check_convergence(names) -> None:
    """``--convergence`` names only studies that exist."""
    if not names:
        return
    from master.study.sensitivity import studies
    unknown = [n for n in names if n not in studies() and n != "deformed_modes"]
    if unknown:
        raise StudyError(f"--convergence {', '.join(unknown)}: no such study; valid "
                         f"names: {', '.join(studies())}, deformed_modes")


def _study_command(args, selected, thickness, executor) -> int:
    """The body of ``aefmu study`` once the arguments are checked and --out is claimed."""
    if args.reanalyse:
        from master.study.reanalyse import reanalyse_study
        reanalyse_study(args.out)
        return _report(args.out, thickness)
    if args.convergence is not None:
        from master.study.sensitivity import run as run_convergence
        t0 = time.perf_counter()
        run_convergence(args.out, args.convergence)
        print(f"convergence studies: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        return _report(args.out, thickness)
    if args.report_only:
        return _report(args.out, thickness)
    result = study_and_report(selected, args.out, thickness=thickness, scheduler=args.scheduler,
                              n_speeds=args.n_speeds, executor=executor)
    print(f"study: {len(result.ran)} run, {len(result.skipped)} kept, {len(result.errors)} "
          f"failed in {result.wall_seconds:.0f} s", file=sys.stderr)
    print(f"wrote {result.report['readme'] if result.report else args.out}")
    return 1 if result.errors else 0


def _report(out: Path, thickness: float | None) -> int:
    written = write_study_report(out, thickness)
    print(f"wrote {written['readme']}")
    return 0


def _thickness(config_path: str | None) -> float | None:
    try:
        from master.config import load_config
        return float(load_config(config_path).material.thickness)
    except AefmuError as err:
        raise StudyError(f"--config {config_path}: {err}") from None
