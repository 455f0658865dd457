"""The report's convergence in the time step: each linearised onset at the study's step
and extrapolated in the step (the ``dt_extrapolated`` of its analysis,
:mod:`master.flutter.dt_study`), the converged number the claims compare with the paper
(:func:`converged_onset`), and which LCO quantities of ``aefmu study --lco-steps``
(:mod:`master.study.lco_steps`) are converged, and to how much (:func:`lco_step_rows`).

Results written before the time-step study (no ``dt_extrapolated``) still give the onset
at the study's step; their extrapolation is "not computed". An extrapolation that is not
in the asymptotic range is shown as such, with its three values, never as a number.
"""

from __future__ import annotations

from master.flutter.dt_study import configured_index

NOT_COMPUTED = "not computed"
#: a quantity is called converged where its Richardson error estimate at the finest step is
#: at most this fraction of its extrapolated value
CONVERGED_TOL = 0.01
#: the labels of the three steps, by the refinements of the configured step h
STEP_LABELS = {(0.5, 1.0, 2.0): ("2h", "h", "h/2"), (1.0, 2.0, 4.0): ("h", "h/2", "h/4")}


def primary_view(flutter: dict | None) -> dict | None:
    """A flutter entry whose onset is its primary instability's (the branch whose damping
    falls lowest over the grid, the onset the study reports), the first crossing kept as
    ``first_crossing_*``; unchanged when it has none."""
    if flutter is None:
        return None
    primary = flutter.get("primary")
    view = dict(flutter, first_crossing_speed=flutter.get("flutter_speed"),
                first_crossing_frequency_hz=flutter.get("flutter_frequency_hz"))
    if isinstance(primary, dict) and primary.get("flutter_speed") is not None:
        view.update(flutter_speed=primary["flutter_speed"],
                    flutter_frequency_hz=primary.get("flutter_frequency_hz"))
    return view


def converged_onset(entry: dict | None) -> dict:
    """The time-step extrapolation of a flutter entry: {"flutter_speed", "frequency_hz"
    (None where that one is not extrapolated), "error_estimate", "order", "status"};
    ``flutter_speed`` None where there is no extrapolated onset, and ``status`` says why
    ("not computed ...", or "not in the asymptotic range: ..." with the three values)."""
    study = (entry or {}).get("dt_extrapolated")
    empty = {"flutter_speed": None, "frequency_hz": None, "error_estimate": None,
             "order": None}
    if not isinstance(study, dict):
        return empty | {"status": f"{NOT_COMPUTED} (the analysis ran without its "
                                  f"time-step study)"}
    if study.get("flutter_speed") is None:
        return empty | {"status": study.get("reason") or NOT_COMPUTED}
    return {"flutter_speed": study["flutter_speed"],
            "frequency_hz": study.get("frequency_hz"),
            "error_estimate": study.get("error_estimate"), "order": study.get("order"),
            "status": "extrapolated"}


def step_labels(study: dict) -> tuple[str, str, str]:
    """("2h", "h", "h/2") or ("h", "h/2", "h/4"): the three steps against the study's h."""
    refinements = tuple(float(r) for r in study.get("refinements", (1, 2, 4)))
    return STEP_LABELS.get(refinements, ("1st", "2nd", "3rd"))


def onset_rows(results: dict) -> list[dict]:
    """Per linearised analysis: its onset and frequency at the study's step, the three
    steps' onsets, the extrapolation (or why there is none) and the onset at the paper's
    steps."""
    rows = []
    for entry in results.get("flutter_analysis", []):
        if entry.get("error") is not None:
            continue
        view = primary_view(entry)
        speed, frequency = view["flutter_speed"], view.get("flutter_frequency_hz")
        study = entry.get("dt_extrapolated")
        row = {"name": entry.get("name"), "flutter_speed": speed, "frequency_hz": frequency,
               "study_step": None, "steps": [], "paper_steps": None,
               "converged": converged_onset(entry)}
        if isinstance(study, dict) and study.get("steps"):
            base = study["steps"][configured_index(study)]
            row["study_step"] = (base.get("aero_dt"), base.get("structure_dt"))
            row["steps"] = [(label, s.get("aero_dt"), s.get("flutter_speed"))
                            for label, s in zip(step_labels(study), study["steps"])]
            paper = study.get("paper_steps") or {}
            row["paper_steps"] = paper.get("flutter_speed")
        rows.append(row)
    return rows


def lco_step_rows(table: dict | None) -> list[dict]:
    """Per LCO case and quantity of the ``lco_steps`` table: the three values, the changes
    between steps (relative to the finer value), the extrapolation, and the words of the
    verdict: converged (within :data:`CONVERGED_TOL`), converging (Richardson error
    estimate above it), or not in the asymptotic range / not computed, with why."""
    from master.study.lco_steps import QUANTITIES

    if not isinstance(table, dict):
        return []
    what = {k: (w, u) for k, w, u in QUANTITIES}
    rows = []
    for case in table.get("cases", []):
        for key, q in (case.get("quantities") or {}).items():
            label, unit = what.get(key, (key, ""))
            within = q.get("converged_within")
            if q.get("value") is not None and within is not None:
                verdict = ("converged" if within <= CONVERGED_TOL else "converging") + \
                    f": the finest step within {_percent(100 * within)} % of the extrapolated " \
                    f"value (observed order {_order(q.get('order'))})"
            else:
                verdict = q.get("reason") or NOT_COMPUTED
            rows.append({"alpha_deg": case.get("alpha_deg"), "U": case.get("U"),
                         "quantity": label, "unit": unit, "key": key,
                         "values": q.get("values") or [],
                         "relative_differences": q.get("relative_differences") or [],
                         "value": q.get("value"), "error_estimate": q.get("error_estimate"),
                         "converged_within": within, "verdict": verdict})
    return rows


def _order(order) -> str:
    return "—" if order is None else f"{order:.3g}"


def lco_run_rows(table: dict | None) -> list[dict]:
    """The runs of the ``lco_steps`` table (per case, coarse to fine), with their case."""
    if not isinstance(table, dict):
        return []
    return [dict(run, alpha_deg=case.get("alpha_deg"), U=case.get("U"))
            for case in table.get("cases", []) for run in case.get("runs", [])]


def _percent(x: float) -> str:
    """A percentage to two significant digits, without an exponent (110, not 1.1e+02)."""
    return f"{x:.2g}" if abs(x) < 10 else f"{x:.0f}"
