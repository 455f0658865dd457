"""The LCO's convergence in the time step (``aefmu study --lco-steps``): one LCO speed at
alpha = 0 and at alpha = 4 deg, ``fixed``, corotational, on the paper's wing, each run at
the three steps of :data:`STEPS` (the aero step and the structural substep together), and
the LCO's peak amplitude, fundamental and third harmonic compared step by step.

The speeds (:data:`LCO_CASES`), a few percent above each onset at every step (the
linearised onset moves up as the step is refined: at alpha = 0, 21.65 / 22.34 / 22.62 m/s
at 5e-4 / 2.5e-4 / 1.25e-4 s, extrapolated 22.81 m/s), so that each run ends in the LCO
the study's ramps find, not in a slow growth near the onset:

- alpha = 0: 24.54 m/s, the committed study's alpha = 0 ``fixed`` ramp's first LCO speed
  (13 % above the onset at 5e-4 s, 8 % above the extrapolated one). The flat plate has no
  static load, so a step in speed would not disturb it: the run holds 24.54 m/s alone,
  from rest, started by the ramp's pressure pulse;
- alpha = 4 deg: 26 m/s, the speed of the integrator candidates' ``lco26`` and of the
  convergence study's LCO rows (``time_step_lco``), so that the three are comparable (13 %
  above the onset at 5e-4 s, 9 % above the one at 2.5e-4 s). The run starts at 22 m/s,
  below the onset at every step, and the step to 26 m/s, which moves the static
  equilibrium, is the disturbance that starts the flutter motion (the convergence study's
  LCO schedule, :func:`master.study.sensitivity.lco`).

Each run is a ramp with the study's rules (:mod:`master.experiments.ramp`), so that it is
as short as gives a settled LCO: a hold ends at its verdict (the 22 m/s hold when it has
decayed or is damped, the LCO hold when its amplitude has settled), at most
:data:`LCO_DWELL` s, except that an LCO counts as settled only where its amplitude changes
by less than :data:`LCO_CHANGE` per cycle over the ramp's last eight cycles (the ramp's
default, 0.5 %, leaves the amplitude up to about 1 % short of its limit, the size of the
differences to be measured). The harmonics are the LCO point's (``points.json``
``tip_vz_harmonics``: :func:`master.signals.spectrum.harmonic_amplitudes` of the tip
velocity over the hold's last three cycles, through :func:`master.signals.point.speed_point`).

Per alpha and quantity (:data:`QUANTITIES`) the three values, their differences between
consecutive steps, and the Richardson estimate (:func:`master.flutter.dt_study.richardson`,
ratio 2) where the three are monotone with an observed order in range; otherwise "not in
the asymptotic range", with the three values.

On disk: ``<out>/lco_steps/<run>/`` one run folder each (``inputs.json`` beside it: a run
recorded with other inputs, e.g. before a change of the default integrator, is run again),
``<out>/lco_steps.json`` the table (:func:`lco_step_table`), which the report shows and
``results.json`` carries as ``lco_steps``.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from master.files import read_json_or_none, write_json
from master.study.executors import make_executor, run_all, run_task
from master.study.grid import (CaseSpec, changed_inputs, finished_summary, run_inputs,
                               select_cases)

#: the steps of the runs, s (aero step = structural substep), coarse to fine
STEPS = (5.0e-4, 2.5e-4, 1.25e-4)
#: (alpha deg, the run's speeds m/s: the last is the LCO's) per case, see the docstring
LCO_CASES = ((0.0, (24.54,)), (4.0, (22.0, 26.0)))
#: the longest hold, s
LCO_DWELL = 3.0
#: the LCO verdict's largest amplitude change per cycle (fraction) for these runs
LCO_CHANGE = 0.002
#: the runs' coupling tolerance (the study's ramps')
TOL = 1e-4
#: (key, what, unit) of the LCO quantities compared between the steps
QUANTITIES = (("tip_vz_amplitude", "peak tip v_z amplitude", "m/s"),
              ("fundamental", "its fundamental (first harmonic)", "m/s"),
              ("third_harmonic", "its third harmonic", "m/s"),
              ("tip_uz_amplitude_over_h", "tip u_z amplitude / h", ""),
              ("frequency_hz", "LCO frequency", "Hz"))
LCO_STEPS_FILE = "lco_steps.json"
FOLDER = "lco_steps"


def task_name(alpha_deg: float, step: float) -> str:
    return f"lco-a{alpha_deg:g}-dt{step:g}"


def lco_step_tasks(tol: float = TOL) -> list[CaseSpec]:
    """The runs as study cases, per case coarse to fine."""
    return [CaseSpec(task_name(alpha, dt), "ramp", alpha, "fixed", "corotational",
                     speeds=speeds, dwell=LCO_DWELL, tol=tol, aero_dt=dt, structure_dt=dt,
                     dt_study=None)
            for alpha, speeds in LCO_CASES for dt in STEPS]


def lco_run(spec: CaseSpec, out_dir: Path) -> dict:
    """One run into ``out_dir``: the study's ramp (:func:`run_ramp_case
    <master.study.runners.run_ramp_case>`) over ``spec.speeds`` from the static equilibrium
    at the first speed, with the LCO verdict's :data:`LCO_CHANGE`; resumed from its
    checkpoint where the folder holds one (of the same speeds) -> its summary."""
    from master.study.runners import run_ramp_case

    out_dir = Path(out_dir)
    resume = (out_dir / "checkpoint" / "meta.json").is_file()
    return run_ramp_case(dataclasses.replace(spec, resume=resume), out_dir,
                         lco_change=LCO_CHANGE)


def run_lco_steps(out: Path, *, names=None, workers: int | None = None, tol: float = TOL,
                  progress=None, run_ramp=None) -> dict:
    """Run the runs (``names``: patterns of run names, e.g. ``lco-a4-*``; None: those not
    yet on disk with today's inputs) into ``out/lco_steps/``, then write
    ``out/lco_steps.json``; returns the table. ``run_ramp(spec, folder)`` defaults to
    :func:`lco_run`. A failed run is a result too (kept until asked for by name)."""
    from master.study.run import StudyProgress

    out = Path(out)
    specs = lco_step_tasks(tol)
    selected = select_cases(specs, names) if names else [
        s for s in specs if _result(out, s) is None]
    progress = progress or StudyProgress()
    if not selected:
        progress.event("kept", "lco-steps", "every run is on disk")
    t0 = time.perf_counter()
    tasks = []
    for s in selected:
        folder = out / FOLDER / s.name
        folder.mkdir(parents=True, exist_ok=True)
        # afresh, but for an unfinished run of the same inputs (resumed from its checkpoint)
        if changed_inputs(folder, run_inputs(s)) or _result(out, s) is not None:
            (folder / "summary.json").unlink(missing_ok=True)
            (folder / "checkpoint" / "meta.json").unlink(missing_ok=True)
        (folder / "error.json").unlink(missing_ok=True)
        write_json(folder / "inputs.json", run_inputs(s))
        tasks.append((s.name, run_task, ("ramp", run_ramp or lco_run, s, str(folder)),
                      f"alpha = {s.alpha_deg:g} deg, {s.speeds[-1]:g} m/s, step {s.aero_dt:g} s"))

    def done(label, result):
        if not result.get("ok"):
            write_json(out / FOLDER / label / "error.json", {"error": result.get("error")})
        progress.event("done" if result.get("ok") else "FAILED", label,
                       "" if result.get("ok") else result.get("error", ""))

    if tasks:
        executor = make_executor(workers)
        try:
            run_all(executor, tasks, progress, done)
        finally:
            executor.close()
    table = lco_step_table(out, tol)
    write_json(out / LCO_STEPS_FILE, table)
    progress.event("finished", "lco-steps", f"{time.perf_counter() - t0:.0f} s")
    return table


def _result(out: Path, spec: CaseSpec) -> dict | None:
    """The recorded result of one run ({"error": ...} for a failed one), None where none
    is recorded with the run's inputs."""
    folder = Path(out) / FOLDER / spec.name
    if not (folder / "inputs.json").is_file() or changed_inputs(folder, run_inputs(spec)):
        return None
    error = read_json_or_none(folder / "error.json")
    if isinstance(error, dict):
        return error
    return finished_summary(spec, folder)


def run_row(out: Path, spec: CaseSpec) -> dict:
    """One run's row: its step, the LCO point's verdict and numbers (None where the run
    has none: not run, failed, or no LCO at the last speed), its cost."""
    result = _result(out, spec) or {}
    points = read_json_or_none(Path(out) / FOLDER / spec.name / "points.json") \
        if result and "error" not in result else None       # a finished run's only
    point = next((p for p in reversed(points if isinstance(points, list) else [])
                  if isinstance(p, dict) and p.get("U") == spec.speeds[-1]
                  and p.get("branch", "up") == "up"), {})
    lco = point.get("state") == "lco"
    harmonics = (point.get("tip_vz_harmonics") or []) if lco else []
    return {"name": spec.name, "aero_dt": spec.aero_dt, "structure_dt": spec.structure_dt,
            "state": point.get("state"), "error": result.get("error"),
            "tip_vz_amplitude": point.get("tip_vz_amplitude") if lco else None,
            "fundamental": harmonics[0] if len(harmonics) > 0 else None,
            "third_harmonic": harmonics[2] if len(harmonics) > 2 else None,
            "tip_uz_amplitude_over_h": point.get("tip_uz_amplitude_over_h") if lco else None,
            "frequency_hz": point.get("frequency_hz") if lco else None,
            "simulated_seconds": result.get("simulated_seconds"),
            "wall_seconds": result.get("wall_seconds")}


def convergence(values) -> dict:
    """The three values of one quantity (coarse to fine): their differences between
    consecutive steps (absolute, and relative to the finer value), the Richardson
    estimate, and how far the finest value is from it (``converged_within``, a fraction;
    None where there is no estimate). A missing value gives no differences it enters and no
    estimate (``reason`` says so)."""
    from master.flutter.dt_study import richardson

    values = list(values)
    diffs = [None if a is None or b is None else b - a for a, b in zip(values, values[1:])]
    rel = [None if d is None or not b else d / b for d, b in zip(diffs, values[1:])]
    out = {"values": values, "differences": diffs, "relative_differences": rel}
    if any(v is None for v in values):
        return out | {"value": None, "order": None, "error_estimate": None,
                      "asymptotic": False, "converged_within": None,
                      "reason": "not computed: no LCO value at every step"}
    r = richardson(values)
    within = (r["error_estimate"] / abs(r["value"])
              if r["value"] not in (None, 0.0) and r["error_estimate"] is not None else None)
    return out | {"value": r["value"], "order": r["order"],
                  "error_estimate": r["error_estimate"], "asymptotic": r["asymptotic"],
                  "converged_within": within, "reason": r["reason"]}


def lco_step_table(out: Path, tol: float = TOL) -> dict:
    """The table from what ``out/lco_steps/`` holds: per case its runs (coarse to fine)
    and, per quantity of :data:`QUANTITIES`, :func:`convergence` of its three values."""
    specs = lco_step_tasks(tol)
    cases = []
    for alpha, speeds in LCO_CASES:
        runs = [run_row(out, s) for s in specs if s.alpha_deg == alpha]
        cases.append({"alpha_deg": alpha, "bc": "fixed", "theory": "corotational",
                      "U": speeds[-1], "speeds": list(speeds), "runs": runs,
                      "quantities": {k: convergence([r[k] for r in runs])
                                     for k, _, _ in QUANTITIES}})
    return {"steps": list(STEPS), "dwell": LCO_DWELL, "lco_change": LCO_CHANGE,
            "cases": cases}


def recorded_lco_steps(out: Path) -> dict | None:
    """The table ``out/lco_steps.json`` records (None where none): what the report shows,
    so that it is regenerated from the study folder as committed (without the runs'
    bulky files)."""
    table = read_json_or_none(Path(out) / LCO_STEPS_FILE)
    return table if isinstance(table, dict) and isinstance(table.get("cases"), list) else None
