"""The robustness cases: the runs that once failed or come nearest to failing, each run to
its end, with what it cost (``aefmu study --robustness``).

- the reduced-mesh wing's alpha = 4 deg ``fixed`` ramp of the companion study, to 28.5 m/s
  (with the average acceleration its structure ran away 0.14 s into the last hold);
- on the paper's mesh, 3 s holds far above the onset, from the static equilibrium at the
  speed: alpha = 4 deg at 30 and 32 m/s, ``fixed`` and ``springs``; alpha = 0 at 30 m/s;
- the von Karman and linear theories at alpha = 4 deg, 28 m/s, 3 s.

Each case runs as ``aefmu run`` / ``aefmu ramp`` would, into ``<out>/robustness/<name>/``;
``<out>/robustness.json`` gets one row per case: completed or the error, the tip amplitude
(over h), the frequency, the coupling subiterations (mean, max), the discarded
(rejected) steps, the wall and simulated seconds. The report shows them as a table.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from master.files import read_json_or_none, write_json
from master.study.executors import make_executor, run_all, run_task
from master.study.grid import CaseSpec, StudyError, select_cases, with_config_texts
from master.study.runners import case_config

#: the companion study's configuration (the reduced-mesh wing)
REDUCED_CONFIG = "configs/study_reduced.toml"
#: the reduced-mesh alpha = 4 deg fixed ramp of the companion study (its speeds, docs/study/
#: reduced_mesh/cases/corotational-fixed-a4/spec.json)
REDUCED_SPEEDS = (18.75, 20.32, 21.0, 22.5, 24.0, 25.5, 27.0, 28.5)
HOLD_S = 3.0
ROBUSTNESS_FILE = "robustness.json"


@dataclasses.dataclass(frozen=True)
class RobustnessCase:
    """One case: a ramp over ``speeds`` (``hold`` False: the study's ramp rules, dwell 1.5
    s) or one fixed-time hold of ``HOLD_S`` at ``speeds[0]`` from the static equilibrium."""

    name: str
    description: str
    spec: CaseSpec
    hold: bool


def robustness_cases(tol: float = 1e-4, **integrator) -> list[RobustnessCase]:
    """The cases, at the study's coupling tolerance; ``integrator`` ({rho_infinity: ...}
    or {amplitude_decay: ...}) over the configuration's."""
    extra = {k: v for k, v in integrator.items() if v is not None}

    def hold(theory, bc, alpha, U):
        name = f"hold-{theory}-{bc}-a{alpha:g}-U{U:g}"
        return RobustnessCase(name, f"{theory}, {bc}, alpha = {alpha:g} deg: {HOLD_S:g} s at "
                              f"{U:g} m/s", CaseSpec(name, "time_history", float(alpha), bc,
                                                    theory, speeds=(U,), dwell=HOLD_S, tol=tol,
                                                    **extra), True)

    cases = [RobustnessCase(
        "reduced-corotational-fixed-a4", "reduced mesh (16 elements, 16 x 16 lattice), "
        "corotational, fixed, alpha = 4 deg: the study's ramp to 28.5 m/s",
        CaseSpec("reduced-corotational-fixed-a4", "ramp", 4.0, "fixed", "corotational",
                 speeds=REDUCED_SPEEDS, config_path=REDUCED_CONFIG, tol=tol, **extra), False)]
    cases += [hold("corotational", bc, 4.0, U) for U in (30.0, 32.0)
              for bc in ("fixed", "springs")]
    cases += [hold("corotational", "fixed", 0.0, 30.0)]
    cases += [hold(theory, "fixed", 4.0, 28.0) for theory in ("von_karman", "linear")]
    return cases


def run_case(case: RobustnessCase, out_dir: Path) -> dict:
    """One case into ``out_dir`` -> its summary (the ramp's)."""
    from master.study.runners import run_ramp_case

    if not case.hold:
        return run_ramp_case(case.spec, out_dir)
    return fixed_time_ramp(case.spec, out_dir, transition_s=0.0)


def fixed_time_ramp(spec: CaseSpec, out_dir: Path, transition_s: float | None = None) -> dict:
    """``spec.speeds`` held ``spec.dwell`` each, whatever the hold's verdicts (``aefmu run``
    for one speed), from the static equilibrium at the first; speed changes over
    ``transition_s`` (None: the ramp's default) -> the summary."""
    from master.coupling.engine import CouplingSettings
    from master.experiments.case import Case
    from master.experiments.ramp import Progress, Ramp, RampOptions

    extra = {} if transition_s is None else {"transition_s": transition_s}
    options = RampOptions(speeds=spec.speeds, dwell=spec.dwell, min_dwell=spec.dwell, **extra)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "progress.log", "a") as stream:
        ramp = Ramp(case_config(spec), Case(spec.alpha_deg, spec.bc, spec.theory), options,
                    CouplingSettings(method=spec.method, tol=spec.tol), out_dir,
                    progress=Progress(stream=stream,
                                      total_sim_s=spec.dwell * len(spec.speeds)),
                    start_equilibrium=True)
        return ramp.run()


def row(case: RobustnessCase, result: dict, folder: Path | None = None) -> dict:
    """The table row of one case's task result and its run folder (where the verdict, the
    late excursion and the per-step counts are read, also of a run that failed)."""
    out = {"name": case.name, "description": case.description,
           "completed": bool(result.get("ok")), "error": result.get("error"),
           "wall_seconds": result.get("wall")}
    summary = result.get("value") or {}
    points = summary.get("points") or []
    last = points[-1] if points else {}
    out.update({"U": last.get("U", case.spec.speeds[-1]),
                "amplitude_over_h": last.get("tip_uz_amplitude_over_h"),
                "frequency_hz": last.get("frequency_hz"), "state": _last_state(folder),
                "simulated_seconds": summary.get("simulated_seconds"),
                "peak_over_h": _late_peak(folder)})
    out.update(_coupling_counts(folder, points))
    return out


def _last_state(folder: Path | None) -> str | None:
    """The last hold's verdict (``points.json``: lco, damped, transient, ...)."""
    from master.experiments.folder import RunFolder

    points = RunFolder(Path(folder)).points_or_none() if folder else None
    if isinstance(points, list) and points and isinstance(points[-1], dict):
        return points[-1].get("state")
    return None


#: the end of a run over which :func:`_late_peak` measures the tip's excursion, s
LATE_WINDOW_S = 0.5


def _late_peak(folder: Path | None) -> float | None:
    """Half the tip u_z's peak-to-peak excursion over the run's last LATE_WINDOW_S, over h:
    the size of the motion at the end whatever the hold's verdict (an LCO not yet steady,
    a beating one)."""
    from master.experiments.folder import RunFolder

    if not folder:
        return None
    try:
        history = RunFolder(Path(folder)).history()
        thickness = RunFolder(Path(folder)).run_options()["config"]["material"]["thickness"]
    except Exception:  # noqa: BLE001 - a diagnostic column, not worth failing a row for
        return None
    t, uz = history["t"], history["tip_uz"]
    late = t >= t[-1] - LATE_WINDOW_S
    return float((uz[late].max() - uz[late].min()) / 2.0 / thickness)


def _coupling_counts(folder: Path | None, points: list) -> dict:
    """Subiterations (mean, max) and discarded steps over the whole run, from its
    diagnostics (``diagnostics.csv``) where it has them, else from its points."""
    import numpy as np

    path = Path(folder) / "diagnostics.csv" if folder else None
    if path is not None and path.is_file():
        data = np.genfromtxt(path, delimiter=",", names=True)
        if data.size:
            its, rej = np.atleast_1d(data["iterations"]), np.atleast_1d(data["rejections"])
            return {"subiterations_mean": float(its.mean()),
                    "subiterations_max": int(its.max()), "discarded_steps": int(rej.sum()),
                    "steps": int(its.size)}
    return {"subiterations_mean": None, "subiterations_max": None,
            "discarded_steps": sum(int(p.get("rejected_steps") or 0) for p in points),
            "steps": None}


def run_robustness(out: Path, *, names=None, workers: int | None = None, tol: float = 1e-4,
                   progress=None, runner=None, **integrator) -> list[dict]:
    """Run the robustness cases (``names``: patterns as ``--cases``; None: all) into
    ``out/robustness/`` and merge their rows into ``out/robustness.json``; ``runner(case,
    folder) -> summary`` defaults to :func:`run_case`."""
    from master.study.run import StudyProgress

    out = Path(out)
    cases = {c.name: c for c in robustness_cases(tol, **integrator)}
    specs = with_config_texts([c.spec for c in cases.values()])
    cases = {s.name: dataclasses.replace(cases[s.name], spec=s) for s in specs}
    selected = select_cases(list(specs), names) if names else list(specs)
    if not selected:
        raise StudyError("no robustness case selected")
    progress = progress or StudyProgress()
    rows = {r["name"]: r for r in (read_json_or_none(out / ROBUSTNESS_FILE) or [])
            if isinstance(r, dict) and "name" in r}
    executor = make_executor(workers)
    t0 = time.perf_counter()

    def done(label, result):
        case = cases[label]
        rows[label] = row(case, result, out / "robustness" / label) | {
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
        write_json(out / ROBUSTNESS_FILE, [rows[k] for k in cases if k in rows])
        progress.event("done" if result.get("ok") else "FAILED", label,
                       "" if result.get("ok") else result.get("error", ""))

    tasks = [(s.name, run_task, ("ramp", _BoundRunner(cases, runner or run_case), s,
                                 str(out / "robustness" / s.name)), cases[s.name].description)
             for s in selected]
    try:
        run_all(executor, tasks, progress, done)
    finally:
        executor.close()
    progress.event("finished", "robustness", f"{time.perf_counter() - t0:.0f} s")
    return [rows[k] for k in cases if k in rows]


class _BoundRunner:
    """A picklable runner ``(spec, out_dir) -> summary`` for the cases (a process pool
    sends it to its workers)."""

    def __init__(self, cases: dict, runner) -> None:
        self.cases, self.runner = cases, runner

    def __call__(self, spec: CaseSpec, out_dir: Path) -> dict:
        return self.runner(self.cases[spec.name], Path(out_dir))


def robustness_rows(out: Path) -> list[dict]:
    """The recorded rows of ``out/robustness.json`` (empty where none)."""
    rows = read_json_or_none(Path(out) / ROBUSTNESS_FILE)
    return [r for r in rows if isinstance(r, dict)] if isinstance(rows, list) else []

