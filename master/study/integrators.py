"""The evidence behind the default time integrator of the structure (``aefmu study
--integrators``): each candidate integrator run through the same four measurements.

Candidates: Newmark's average acceleration (rho_infinity = 1, the paper's "constant
acceleration form" read literally), the generalized alpha at rho_infinity = 0.95, 0.9 and
0.8, and Newmark with ANSYS Mechanical APDL's default amplitude decay factor
(``TINTP``, gamma = 0.005), the integrator the paper's code most likely ran with.

Per candidate (``<out>/integrators/<candidate>-<measurement>/``):

- ``a0``, ``a4``: the linearised onset at alpha = 0 and 4 deg, ``fixed`` (the analysis
  steps the structure with the candidate itself);
- ``reduced``: the reduced-mesh wing's alpha = 4 deg ``fixed`` ramp of the companion study
  to 28.5 m/s, the case that failed with the average acceleration;
- ``lco26``: the paper's wing at alpha = 4 deg, ``fixed``, held 2.5 s at 24 m/s, then
  2.5 s at 26 m/s whatever the verdicts (a fixed-time ramp, so that every candidate's LCO
  is measured over the same, saturated, stretch): the LCO's amplitude, fundamental, and
  the first and third harmonics of the tip velocity at 26 m/s.

``<out>/integrators.json`` has one row per candidate; the report shows them beside the
onset shifts from rho_infinity = 1 and the criterion of the choice (onsets within 0.1 %,
every case finished).
"""

from __future__ import annotations

import time
from pathlib import Path

from master.files import read_json_or_none, write_json
from master.study.executors import make_executor, run_all, run_task
from master.study.grid import CaseSpec, select_cases, with_config_texts
from master.study.robustness import REDUCED_CONFIG, REDUCED_SPEEDS, fixed_time_ramp
from master.study.runners import run_flutter_analysis, run_ramp_case

#: (name, integrator fields) of the candidates; the first is the reference of the shifts
CANDIDATES = (("rho1", {"rho_infinity": 1.0}),
              ("rho0.95", {"rho_infinity": 0.95}),
              ("rho0.9", {"rho_infinity": 0.9}),
              ("rho0.8", {"rho_infinity": 0.8}),
              ("gamma0.005", {"amplitude_decay": 0.005}))
MEASUREMENTS = ("a0", "a4", "reduced", "lco26")
LCO_SPEEDS = (24.0, 26.0)
LCO_DWELL = 2.5
#: the onsets of a default must stay this close to the average acceleration's
ONSET_TOLERANCE = 1e-3
INTEGRATORS_FILE = "integrators.json"


def tasks_of(name: str, fields: dict, tol: float = 1e-4) -> list[CaseSpec]:
    """The four measurements of one candidate as study cases (the onsets at the
    configuration's step alone: no time-step study)."""
    return [CaseSpec(f"{name}-a0", "flutter", 0.0, "fixed", "corotational", dt_study=None,
                     **fields),
            CaseSpec(f"{name}-a4", "flutter", 4.0, "fixed", "corotational", dt_study=None,
                     **fields),
            CaseSpec(f"{name}-reduced", "ramp", 4.0, "fixed", "corotational",
                     speeds=REDUCED_SPEEDS, config_path=REDUCED_CONFIG, tol=tol, **fields),
            CaseSpec(f"{name}-lco26", "time_history", 4.0, "fixed", "corotational",
                     speeds=LCO_SPEEDS, dwell=LCO_DWELL, tol=tol, **fields)]


def run_integrators(out: Path, *, names=None, workers: int | None = None, tol: float = 1e-4,
                    progress=None, run_flutter=None, run_ramp=None) -> list[dict]:
    """Run the candidates' measurements (``names``: patterns of task names, e.g.
    ``gamma0.005-*``; None: all not yet finished) into ``out/integrators/``, then write
    ``out/integrators.json``. ``run_flutter(spec)`` and ``run_ramp(spec, folder)`` default
    to the study's runners."""
    from master.study.run import StudyProgress

    out = Path(out)
    specs = with_config_texts([s for name, fields in CANDIDATES
                               for s in tasks_of(name, fields, tol)])
    selected = select_cases(specs, names) if names else [
        s for s in specs if _result(out, s.name) is None]
    progress = progress or StudyProgress()
    if not selected:
        progress.event("kept", "integrators", "every measurement is on disk")
    executor = make_executor(workers)
    t0 = time.perf_counter()

    def done(label, result):
        folder = out / "integrators" / label
        if label.endswith(("-a0", "-a4")):
            value = result.get("value") if result.get("ok") else {"error": result["error"]}
            write_json(out / "integrators" / f"{label}.json", value)
        elif not result.get("ok"):
            write_json(folder / "error.json", {"error": result.get("error")})
        progress.event("done" if result.get("ok") else "FAILED", label,
                       "" if result.get("ok") else result.get("error", ""))

    tasks = []
    for s in selected:
        if s.kind == "flutter":
            tasks.append((s.name, run_task, ("flutter", run_flutter or run_flutter_analysis,
                                             s, None), ""))
        else:
            folder = out / "integrators" / s.name
            if folder.exists():
                (folder / "error.json").unlink(missing_ok=True)
            runner = run_ramp or (run_ramp_case if s.kind == "ramp" else fixed_time_ramp)
            tasks.append((s.name, run_task, ("ramp", runner, s, str(folder)), ""))
    try:
        run_all(executor, tasks, progress, done)
    finally:
        executor.close()
    rows = integrator_rows(out)
    write_json(out / INTEGRATORS_FILE, rows)
    progress.event("finished", "integrators", f"{time.perf_counter() - t0:.0f} s")
    return rows


def _result(out: Path, task: str):
    """The recorded result of one measurement: the flutter summary, or the ramp's summary
    (or {"error": ...}); None where nothing is recorded."""
    folder = Path(out) / "integrators" / task
    if task.endswith(("-a0", "-a4")):
        return read_json_or_none(folder.parent / f"{task}.json")
    error = read_json_or_none(folder / "error.json")
    if error is not None:
        return error
    return read_json_or_none(folder / "summary.json")


def integrator_rows(out: Path) -> list[dict]:
    """One row per candidate from what ``out/integrators/`` holds."""
    rows = []
    for name, fields in CANDIDATES:
        row = {"name": name, **dict(fields)}
        for k in ("a0", "a4"):
            flutter = _result(out, f"{name}-{k}") or {}
            row[f"onset_{k}"] = flutter.get("flutter_speed")
            row[f"frequency_{k}_hz"] = flutter.get("flutter_frequency_hz")
        reduced = _result(out, f"{name}-reduced") or {}
        row["reduced_completed"] = _completed(reduced, REDUCED_SPEEDS)
        row["reduced_error"] = reduced.get("error")
        row["reduced_failed_at_s"] = _failure_time(out, f"{name}-reduced")
        row["reduced_discarded_steps"] = _discarded(out, f"{name}-reduced")
        lco = _result(out, f"{name}-lco26") or {}
        points = read_json_or_none(out / "integrators" / f"{name}-lco26" / "points.json")
        point = next((p for p in (points if isinstance(points, list) else [])
                      if isinstance(p, dict) and p.get("U") == LCO_SPEEDS[-1]), {})
        row["lco26_amplitude_over_h"] = point.get("tip_uz_amplitude_over_h")
        row["lco26_frequency_hz"] = point.get("frequency_hz")
        harmonics = point.get("tip_vz_harmonics") or []
        row["lco26_vz_fundamental"] = harmonics[0] if len(harmonics) > 0 else None
        row["lco26_vz_third"] = harmonics[2] if len(harmonics) > 2 else None
        row["lco26_error"] = lco.get("error")
        rows.append(row)
    reference = rows[0]
    for row in rows:
        for k in ("a0", "a4"):
            a, b = row[f"onset_{k}"], reference[f"onset_{k}"]
            row[f"shift_{k}"] = (a / b - 1.0) if a is not None and b else None
        row["meets_criterion"] = (
            all(row[f"shift_{k}"] is not None and abs(row[f"shift_{k}"]) <= ONSET_TOLERANCE
                for k in ("a0", "a4")) and bool(row["reduced_completed"])
            and row["lco26_amplitude_over_h"] is not None)
    return rows


def _completed(summary: dict, speeds) -> bool:
    points = summary.get("points") or []
    return "error" not in summary and len(points) == len(speeds)


def _failure_time(out: Path, task: str) -> float | None:
    """Where a failed ramp stopped (the failure state's time), s."""
    meta = read_json_or_none(Path(out) / "integrators" / task / "failure_state" / "meta.json")
    return meta.get("t") if isinstance(meta, dict) else None


def _discarded(out: Path, task: str) -> int | None:
    """Discarded (rejected) steps of a ramp: from its per-step diagnostics, else the sum
    over its completed speeds."""
    import numpy as np

    folder = Path(out) / "integrators" / task
    path = folder / "diagnostics.csv"
    if path.is_file():
        data = np.genfromtxt(path, delimiter=",", names=True)
        return int(np.atleast_1d(data["rejections"]).sum()) if data.size else 0
    points = read_json_or_none(folder / "points.json")
    if not isinstance(points, list):
        return None
    return sum(int(p.get("rejected_steps") or 0) for p in points if isinstance(p, dict))


def recorded_integrator_rows(out: Path) -> list[dict]:
    """The rows ``out/integrators.json`` records (empty where none): what the report shows,
    so that it is regenerated from the study folder as committed (without the runs' bulky
    files)."""
    rows = read_json_or_none(Path(out) / INTEGRATORS_FILE)
    return [r for r in rows if isinstance(r, dict)] if isinstance(rows, list) else []


def chosen(rows: list[dict]) -> list[str]:
    """The candidates that meet the criterion."""
    return [r["name"] for r in rows if r.get("meets_criterion")]

