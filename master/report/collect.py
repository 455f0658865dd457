"""What a study folder holds, read into the data of the report; ``results.json``; the data
of the time-history figure (Figs. 18–20).

The study folder is written by :mod:`master.study` (one folder per case under ``cases/``,
one summary per linearised analysis under ``flutter/``, ``study_runs.json``, ...); what it
holds is read here, and nothing else of the report reads files of the study.

``results.json`` = ``{"cases": [...], "flutter_analysis": [...], "convergence": {...},
"wall_seconds": ...}``. Each entry of ``cases`` has every key of ``aefmu ramp --json``
plus ``name`` (the case) and ``error`` (null, or why the case failed: then the results
are null and ``points`` holds the speeds it completed before it failed); each entry of ``flutter_analysis`` has every key of
``aefmu flutter --json`` (``flutter_speed``: the first crossing of the unit circle) plus
``name``, ``error``, ``primary`` (the primary instability: the branch whose damping falls
lowest over the speed grid, refined) and ``crossings`` (every crossing, with its branch's
lowest damping ratio) and ``dt_extrapolated`` (its time-step study, as ``aefmu flutter
--dt-study --json`` gives it; null for an analysis run without one, e.g. by older code).
The report compares the primary onset with the ramps and, extrapolated in the time step
where it can be, with the paper; the weaker branches that cross first are reported on
their own. ``wall_seconds`` sums the wall time of every study invocation that wrote into
the folder. ``resolution`` gives the steps and meshes the cases ran with; ``integrators``,
``robustness`` and ``lco_steps`` the tables of ``aefmu study --integrators``,
``--robustness`` (empty lists without them) and ``--lco-steps``
(:mod:`master.study.lco_steps`; null without it).

``convergence.json`` (optional, from the convergence studies) maps a study name
(``structural_mesh``, ``vlm_mesh``, ``time_step``, ``wake_length``, ``spring_stiffness``,
``load_transfer``, or any other) to ``{"parameter": str, "rows": [{"value": ...,
"flutter_speed": m/s, "flutter_frequency_hz": Hz, "lco_amplitude": m/s}, ...],
"note": str}``, rows ordered from coarse to fine.

``tolerance_reference.json`` (optional) holds ``{"tol": ..., "cases": [...]}``, the ramp
summaries of an earlier run of the same grid at another coupling tolerance; the report
then compares every case's onsets, LCO amplitudes and frequencies with it, speed by speed.

The time-history figure needs the tip history of ``TIME_HISTORY_CASE`` from the first of
``TIME_HISTORY_SPEEDS`` on. The case's ``history.npz`` (every accepted step, megabytes) is
not committed, so when the report finds it, it writes ``time_history.csv`` beside the
report (:data:`TIME_HISTORY_FILE`): t (s), U (m/s), tip_ux, tip_uy, tip_uz (m) from the
sample before the change to that first speed on, every k-th sample (at most about
:data:`TIME_HISTORY_SAMPLES` samples) and every sample where a speed change begins or
ends, so that the speed steps the figure marks are those of the full history. The figure
is drawn from the full history where it is readable, else from that file.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from master.experiments.folder import RunFolder
from master.files import atomic_write, json_safe, read_json_or_none, write_json
from master.study.integrators import recorded_integrator_rows
from master.study.lco_steps import recorded_lco_steps
from master.study.robustness import robustness_rows
from master.study.grid import CaseSpec, TIME_HISTORY_CASE, TIME_HISTORY_SPEEDS, \
    finished_summary

RAMP_KEYS = ("alpha_deg", "bc", "theory", "tol", "method", "flutter_speed",
             "flutter_frequency_hz", "flutter_speed_from_amplitude", "points",
             "wall_seconds", "simulated_seconds", "out")
FLUTTER_KEYS = ("alpha_deg", "bc", "theory", "flutter_speed", "flutter_frequency_hz",
                "modes", "points")

#: the decimated time history beside the report, and what it holds
TIME_HISTORY_FILE = "time_history.csv"
TIME_HISTORY_COLUMNS = ("t", "U", "tip_ux", "tip_uy", "tip_uz")
#: the decimated history keeps every k-th sample, k the smallest giving at most this many
TIME_HISTORY_SAMPLES = 4000


# -- reading the study folder ---------------------------------------------------------------
def collect(out: Path, grid_names=None) -> dict:
    """What ``out`` holds: ``cases`` {name: (status, summary | None, error | None, spec)},
    ``flutter`` {key: (summary | None, error | None)}, ``states`` {name: the ramp's
    verdict per point, from points.json}, ``convergence``, ``runs``; and the optional
    files ``mechanism``, ``tolerance_reference``, ``discussion`` (the text of
    ``discussion.md``) and the ``companions`` (:func:`companions`)."""
    out = Path(out)
    cases = {}
    folders = sorted(p for p in (out / "cases").glob("*") if p.is_dir()) \
        if (out / "cases").is_dir() else []
    order = {n: i for i, n in enumerate(grid_names or [])}
    folders.sort(key=lambda p: (order.get(p.name, len(order)), p.name))
    partial = {}
    for folder in folders:
        spec_data = read_json_or_none(folder / "spec.json")
        spec = None
        if isinstance(spec_data, dict):
            spec_data["speeds"] = tuple(spec_data.get("speeds", ()))
            try:
                spec = CaseSpec(**spec_data)
            except (TypeError, ValueError):
                spec = None
        error = read_json_or_none(folder / "error.json")
        summary = finished_summary(spec, folder) if spec is not None else None
        if error is not None:
            cases[folder.name] = ("failed", None, error.get("error", "unknown error"), spec)
            done = RunFolder(folder).summary_or_none()   # the speeds completed before it
            if isinstance(done, dict) and isinstance(done.get("points"), list):
                partial[folder.name] = done["points"]
        elif summary is not None:
            cases[folder.name] = ("finished", summary, None, spec)
        else:
            cases[folder.name] = ("incomplete", None, "interrupted: no complete summary", spec)
    flutter = {}
    if (out / "flutter").is_dir():
        for path in sorted((out / "flutter").glob("*.json")):
            if path.name.endswith(".inputs.json"):
                continue
            if path.name.endswith(".error.json"):
                key = path.name[: -len(".error.json")]
                if key not in flutter:
                    flutter[key] = (None, (read_json_or_none(path) or {}).get(
                        "error", "unknown error"))
            else:
                data = read_json_or_none(path)
                if isinstance(data, dict):
                    flutter[path.stem] = (data, None)
    states, harmonics = {}, {}
    for name, (status, summary, _, _) in cases.items():
        points = RunFolder(out / "cases" / name).points_or_none() if summary else None
        if isinstance(points, list) and len(points) == len(summary["points"]) and all(
                isinstance(p, dict) and p.get("U") == q["U"]
                for p, q in zip(points, summary["points"])):
            states[name] = [p.get("state") for p in points]
            harmonics[name] = [(p["U"], p.get("branch", "up"), p.get("tip_vz_amplitude"),
                                p.get("tip_vz_harmonics")) for p in points
                               if p.get("tip_vz_harmonics")]
    convergence = read_json_or_none(out / "convergence.json")
    runs = read_json_or_none(out / "study_runs.json")
    discussion = out / "discussion.md"
    return {"cases": cases, "flutter": flutter, "states": states, "harmonics": harmonics,
            "out": str(out),
            "partial": partial, "benchmark": read_json_or_none(out / "benchmark_coupled.json"),
            "grid_names": list(grid_names or []),
            "convergence": convergence if isinstance(convergence, dict) else {},
            "runs": runs if isinstance(runs, list) else [],
            "mechanism": read_json_or_none(out / "mechanism.json"),
            "tolerance_reference": read_json_or_none(out / "tolerance_reference.json"),
            "discussion": discussion.read_text().strip() if discussion.is_file() else None,
            "companions": companions(out),
            "integrators": recorded_integrator_rows(out),
            "integrators_used": _integrators_used(out, folders),
            "steps_used": _recorded_used(folders, "steps"),
            "resolution": _resolution(cases),
            "robustness": robustness_rows(out),
            "lco_steps": recorded_lco_steps(out)}


def companions(out: Path) -> list[tuple[str, dict]]:
    """[(subfolder name, its results.json)] of the companion studies in ``out``: its
    subfolders holding their own ``results.json`` with cases (e.g. a subset run at another
    resolution), by name."""
    found = []
    for folder in sorted(p for p in out.iterdir() if p.is_dir()) if out.is_dir() else []:
        other = read_json_or_none(folder / "results.json")
        if isinstance(other, dict) and other.get("cases"):
            found.append((folder.name, other))
    return found


# -- results.json ------------------------------------------------------------------------
def _resolution(cases: dict) -> dict | None:
    """``results.json``'s ``resolution``: the steps and meshes of the cases' configuration
    (the first case's; None without cases or where it cannot be read)."""
    from master.config import load_config

    specs = [spec for _, _, _, spec in cases.values() if spec is not None]
    if not specs:
        return None
    try:
        c = load_config(specs[0].config_path)
    except Exception:  # noqa: BLE001 - the report must not fail on a moved file
        return None
    steps = specs[0].steps
    return {"aero_dt": steps.get("aero_dt", c.aero.dt),
            "structure_dt": steps.get("structure_dt", c.structure.max_substep),
            "n_chord_elements": c.structure.n_chord_elements,
            "lattice": [c.aero.n_chord, c.aero.n_span], "wake_chords": c.aero.wake_chords}


def _integrators_used(out: Path, folders) -> list[dict | None]:
    """The structure's time integrators the cases recorded in their inputs.json, each
    once (None for a case recorded before the integrator was)."""
    return _recorded_used(folders, "integrator")


def _recorded_used(folders, key: str) -> list:
    """The values of ``key`` the cases recorded in their inputs.json, each once (None for
    a case recorded before it was)."""
    used = []
    for folder in folders:
        inputs = read_json_or_none(folder / "inputs.json")
        entry = inputs.get(key) if isinstance(inputs, dict) else None
        if entry not in used:
            used.append(entry)
    return used


def results_json(data: dict) -> dict:
    """The ``results.json`` object (see the module docstring); non-finite numbers are
    None."""
    cases = []
    for name, (status, summary, error, spec) in data["cases"].items():
        if summary is not None:
            entry = {k: summary.get(k) for k in RAMP_KEYS}
        else:
            entry = {k: None for k in RAMP_KEYS}
            entry["points"] = data.get("partial", {}).get(name, [])
            if spec is not None:
                entry.update(alpha_deg=spec.alpha_deg, bc=spec.bc, theory=spec.theory,
                             tol=spec.tol, method=spec.method)
        entry.update(name=name, error=error)
        cases.append(entry)
    flutter = []
    for key, (summary, error) in data["flutter"].items():
        entry = {k: (summary or {}).get(k) for k in FLUTTER_KEYS}
        if summary is None:
            entry["points"] = []
        entry.update(name=key, error=error, primary=(summary or {}).get("primary"),
                     crossings=(summary or {}).get("crossings", []),
                     dt_extrapolated=(summary or {}).get("dt_extrapolated"))
        flutter.append(entry)
    wall = sum(float(r.get("wall_seconds") or 0.0) for r in data["runs"])
    return json_safe({"cases": cases, "flutter_analysis": flutter,
                      "convergence": data["convergence"], "wall_seconds": round(wall, 3),
                      "resolution": data.get("resolution"),
                      "integrators": data.get("integrators") or [],
                      "robustness": data.get("robustness") or [],
                      "lco_steps": data.get("lco_steps")})


def write_results(out: Path, results: dict) -> Path:
    """``results.json`` in ``out`` (:func:`master.files.write_json`); returns its path."""
    path = Path(out) / "results.json"
    write_json(path, results)
    return path


# -- the time history (Figs. 18-20) ---------------------------------------------------------
def speed_holds(U: np.ndarray) -> list[tuple[int, int]]:
    """[(i, j)] of each speed of a ramp's recorded U: the sample where its change
    began and the one where its speed was reached. A smooth change (``--transition``)
    spans consecutive samples and counts once; a step has i = j."""
    changes: list[list[int]] = []
    for k in np.flatnonzero(np.diff(U) != 0) + 1:
        if changes and k == changes[-1][1] + 1:
            changes[-1][1] = int(k)             # the same change goes on
        else:
            changes.append([int(k), int(k)])
    return [(0, 0)] + [(i, j) for i, j in changes]


def tip_history(columns: dict | None, from_speed: float | None = None) -> dict | None:
    """The tip history (t, U, tip_ux, tip_uy, tip_uz arrays and ``steps`` [(t, U)], the
    start of each speed and the speed it reached) of a ramp's recorded ``columns`` (None
    if they lack one), from the first step at ``from_speed`` m/s or above when given
    (None if none is)."""
    if columns is None or any(k not in columns for k in TIME_HISTORY_COLUMNS):
        return None
    h = {k: np.array(columns[k]) for k in TIME_HISTORY_COLUMNS}
    holds = speed_holds(h["U"])
    if from_speed is not None:
        holds = [(i, j) for i, j in holds if h["U"][j] >= from_speed - 1e-9]
        if not holds:
            return None
        first = holds[0][0]
        h = {k: v[first:] for k, v in h.items()}
        holds = [(i - first, j - first) for i, j in holds]
    h["steps"] = [(float(h["t"][i]), float(h["U"][j])) for i, j in holds]
    return h


def decimate_history(columns: dict, from_speed: float,
                     max_samples: int = TIME_HISTORY_SAMPLES) -> dict | None:
    """The samples of ``columns`` that the time-history figure from ``from_speed`` m/s on
    needs (None if the history never reaches it): from the sample before the change to
    the first speed at or above ``from_speed`` on, every k-th (k the smallest giving at
    most ``max_samples``), the last, and those where a speed change begins or ends and
    the one before each, so that :func:`tip_history` of the result marks the same speeds
    at the same times and starts at the same sample as of ``columns``."""
    full = tip_history(columns, from_speed)
    if full is None:
        return None
    U = np.asarray(columns["U"])
    holds = speed_holds(U)
    start = max(next(i for i, j in holds if U[j] >= from_speed - 1e-9) - 1, 0)
    n = len(U) - start
    stride = max(1, math.ceil(n / max_samples))
    keep = set(range(0, n, stride)) | {n - 1}
    for i, j in holds:
        keep |= {k - start for k in (i - 1, i, j) if k >= start}
    index = start + np.array(sorted(keep))
    return {k: np.asarray(columns[k])[index] for k in TIME_HISTORY_COLUMNS}


def write_time_history(out: Path, columns: dict) -> Path | None:
    """:data:`TIME_HISTORY_FILE` in ``out``, the decimated ``columns`` of the
    time-history case (see the module docstring); returns its path, or None (and no
    file: an older one is removed) where the history does not reach the figure's first
    speed."""
    path = Path(out) / TIME_HISTORY_FILE
    kept = decimate_history(columns, TIME_HISTORY_SPEEDS[0])
    if kept is None:
        path.unlink(missing_ok=True)
        return None
    text = io.StringIO()
    text.write(",".join(TIME_HISTORY_COLUMNS) + "\n")
    for row in zip(*(np.char.mod("%.10g", kept[k]) for k in TIME_HISTORY_COLUMNS)):
        text.write(",".join(row) + "\n")
    atomic_write(path, text.getvalue())
    return path


def read_time_history_file(path: Path) -> dict | None:
    """The columns of a :data:`TIME_HISTORY_FILE` (None if it is missing, unreadable or
    lacks one of :data:`TIME_HISTORY_COLUMNS`)."""
    try:
        lines = Path(path).read_text().splitlines()
        header = lines[0].split(",")
        values = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    except (OSError, ValueError, IndexError):
        return None
    if values.shape[1] != len(header) or any(k not in header for k in TIME_HISTORY_COLUMNS):
        return None
    return {k: values[:, header.index(k)] for k in TIME_HISTORY_COLUMNS}


def time_history(out: Path) -> tuple[dict | None, str | None]:
    """(columns, file) of the time-history case: its full ``history.npz`` where readable,
    else the decimated :data:`TIME_HISTORY_FILE`, else (None, None); ``file`` relative to
    ``out``."""
    folder = RunFolder(Path(out) / "cases" / TIME_HISTORY_CASE)
    columns = folder.history_or_none()
    if columns is not None:
        return columns, f"cases/{TIME_HISTORY_CASE}/{RunFolder.HISTORY}"
    columns = read_time_history_file(Path(out) / TIME_HISTORY_FILE)
    return (columns, TIME_HISTORY_FILE) if columns is not None else (None, None)
