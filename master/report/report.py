"""The study's report: ``README.md``, PNG figures and ``results.json`` in the study folder.

The report is a function of what the study folder holds (see :mod:`master.study.run`), so it
can be regenerated at any time (``aefmu study --report-only``). Every verdict beside a
claim of the paper (Attar, Dowell & White, "Modeling Delta Wing Limit-Cycle Oscillations
Using a High-Fidelity Structural Model", Journal of Aircraft) is computed from our numbers
with the criterion stated next to it; where the numbers are missing it says
"not computed".

``results.json`` = ``{"cases": [...], "flutter_analysis": [...], "convergence": {...},
"wall_seconds": ...}``. Each entry of ``cases`` has every key of ``aefmu ramp --json``
plus ``name`` (the case) and ``error`` (null, or why the case failed: then the results
are null and ``points`` holds the speeds it completed before it failed); each entry of ``flutter_analysis`` has every key of
``aefmu flutter --json`` (``flutter_speed``: the first crossing of the unit circle) plus
``name``, ``error``, ``primary`` (the primary instability: the branch whose damping falls
lowest over the speed grid, refined) and ``crossings`` (every crossing, with its branch's
lowest damping ratio). The report compares the primary onset with the ramps and the paper;
the weaker branches that cross first are reported on their own. ``wall_seconds`` sums the wall
time of every study invocation that wrote into the folder.

``convergence.json`` (optional, from the convergence studies) maps a study name
(``structural_mesh``, ``vlm_mesh``, ``time_step``, ``wake_length``, ``spring_stiffness``,
``load_transfer``, or any other) to ``{"parameter": str, "rows": [{"value": ...,
"flutter_speed": m/s, "flutter_frequency_hz": Hz, "lco_amplitude": m/s}, ...],
"note": str}``, rows ordered from coarse to fine.

``tolerance_reference.json`` (optional) holds ``{"tol": ..., "cases": [...]}``, the ramp
summaries of an earlier run of the same grid at another coupling tolerance; the report
then compares every case's onsets, LCO amplitudes and frequencies with it, speed by speed.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

PAPER = ("Attar, Dowell & White, \"Modeling Delta Wing Limit-Cycle Oscillations Using a "
         "High-Fidelity Structural Model\", Journal of Aircraft")
RAMP_KEYS = ("alpha_deg", "bc", "theory", "tol", "method", "flutter_speed",
             "flutter_frequency_hz", "flutter_speed_from_amplitude", "points",
             "wall_seconds", "simulated_seconds", "out")
FLUTTER_KEYS = ("alpha_deg", "bc", "theory", "flutter_speed", "flutter_frequency_hz",
                "modes", "points")
NOT_COMPUTED = "not computed"

#: criteria of the verdicts (relative tolerances)
PAPER_NUMBER_TOL = 0.10          # our onset speed / frequency within 10 % of the paper's
BC_INSENSITIVE_FLUTTER = 0.10    # |U_fixed - U_springs| / mean below this: insensitive
BC_INSENSITIVE_LCO = 0.20        # max |A_fixed - A_springs| / max A below this
LINEAR_R2 = 0.95                 # LCO amplitude against U: R^2 of a straight line
WEAK_FREQUENCY = 0.10            # (max - min) / mean of the LCO frequency
INPLANE_RATIO_TOL = {"corotational": (1.0, 0.15), "von_karman": (2.0, 0.30)}
PAPER_SUBITERATIONS = (3.0, 6.0)
#: Fig. 18's caption: 21 m/s is ~20 % below the onset, 28.5 m/s ~5 % above
FIG18_ONSET = (max(21.0 / 0.85, 28.5 / 1.10), min(21.0 / 0.75, 28.5 / 1.00))
CONVERGENCE_STUDIES = (("study_resolution", "The study's reduced resolution against the "
                                           "paper's"),
                       ("structural_mesh", "Structural mesh"), ("vlm_mesh", "VLM mesh"),
                       ("time_step", "Time step (structural substep down to 3.3e-5 s)"),
                       ("time_step_lco", "Time step, LCO amplitude"),
                       ("wake_length", "Wake length"),
                       ("spring_stiffness", "Spring stiffness (`springs` root)"),
                       ("load_transfer", "Aero-structure load transfer"))


# -- reading the study folder ---------------------------------------------------------------
def _read(path: Path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def collect(out: Path, grid_names=None) -> dict:
    """What ``out`` holds: ``cases`` {name: (status, summary | None, error | None, spec)},
    ``flutter`` {key: (summary | None, error | None)}, ``states`` {name: the ramp's
    verdict per point, from points.json}, ``convergence``, ``runs``."""
    from master.study.grid import CaseSpec, finished_summary

    out = Path(out)
    cases = {}
    folders = sorted(p for p in (out / "cases").glob("*") if p.is_dir()) \
        if (out / "cases").is_dir() else []
    order = {n: i for i, n in enumerate(grid_names or [])}
    folders.sort(key=lambda p: (order.get(p.name, len(order)), p.name))
    partial = {}
    for folder in folders:
        spec_data = _read(folder / "spec.json")
        spec = None
        if isinstance(spec_data, dict):
            spec_data["speeds"] = tuple(spec_data.get("speeds", ()))
            try:
                spec = CaseSpec(**spec_data)
            except TypeError:
                spec = None
        error = _read(folder / "error.json")
        summary = finished_summary(spec, folder) if spec is not None else None
        if error is not None:
            cases[folder.name] = ("failed", None, error.get("error", "unknown error"), spec)
            done = _read(folder / "summary.json")       # the speeds completed before it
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
                    flutter[key] = (None, (_read(path) or {}).get("error", "unknown error"))
            else:
                data = _read(path)
                if isinstance(data, dict):
                    flutter[path.stem] = (data, None)
    states, harmonics = {}, {}
    for name, (status, summary, _, _) in cases.items():
        points = _read(out / "cases" / name / "points.json") if summary else None
        if isinstance(points, list) and len(points) == len(summary["points"]) and all(
                isinstance(p, dict) and p.get("U") == q["U"]
                for p, q in zip(points, summary["points"])):
            states[name] = [p.get("state") for p in points]
            harmonics[name] = [(p["U"], p.get("branch", "up"), p.get("tip_vz_amplitude"),
                                p.get("tip_vz_harmonics")) for p in points
                               if p.get("tip_vz_harmonics")]
    convergence = _read(out / "convergence.json")
    runs = _read(out / "study_runs.json")
    return {"cases": cases, "flutter": flutter, "states": states, "harmonics": harmonics,
            "out": str(out),
            "partial": partial, "benchmark": _read(out / "benchmark_coupled.json"),
            "grid_names": list(grid_names or []),
            "convergence": convergence if isinstance(convergence, dict) else {},
            "runs": runs if isinstance(runs, list) else []}


def _clean(value):
    """JSON-safe copy: non-finite floats become None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def results_json(data: dict) -> dict:
    """The ``results.json`` object (see the module docstring)."""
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
                     crossings=(summary or {}).get("crossings", []))
        flutter.append(entry)
    wall = sum(float(r.get("wall_seconds") or 0.0) for r in data["runs"])
    return _clean({"cases": cases, "flutter_analysis": flutter,
                   "convergence": data["convergence"], "wall_seconds": round(wall, 3)})


# -- numbers from the results ---------------------------------------------------------------
def _fmt(value, unit: str = "", digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.{digits}g}{(' ' + unit) if unit else ''}"


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


class Numbers:
    """Look-ups on the results: ramp summaries by case name, flutter by key; ``states``
    {case name: the ramp's steady-state verdict per point ("lco", "decayed", ...)} where
    the case folder has them (``points.json``)."""

    def __init__(self, results: dict, states: dict | None = None) -> None:
        self.states = states or {}
        self.cases = {c["name"]: c for c in results["cases"] if c.get("error") is None}
        self.flutter = {f["name"]: f for f in results["flutter_analysis"]
                        if f.get("error") is None}

    def ramp(self, name: str) -> dict | None:
        return self.cases.get(name)

    def linear(self, theory: str, bc: str, alpha: float) -> dict | None:
        """The linearised analysis with ``flutter_speed`` and ``flutter_frequency_hz`` of
        its primary instability (the first crossing kept as ``first_crossing_*``)."""
        return primary_view(self.flutter.get(f"{theory}-{bc}-a{alpha:g}"))

    def onset(self, theory: str, bc: str, alpha: float) -> tuple[float | None, float | None,
                                                                  str]:
        """(speed, frequency, source): the ramp's damping crossing, else the linearised
        analysis."""
        ramp = self.ramp(f"{theory}-{bc}-a{alpha:g}")
        if ramp is not None and ramp.get("flutter_speed") is not None:
            return ramp["flutter_speed"], ramp.get("flutter_frequency_hz"), "ramp"
        lin = self.linear(theory, bc, alpha)
        if lin is not None and lin.get("flutter_speed") is not None:
            return lin["flutter_speed"], lin.get("flutter_frequency_hz"), "linearised"
        return None, None, ""

    def lco_points(self, case: dict) -> list[dict]:
        """Up-branch LCO points with an amplitude, by speed: those the ramp judged an LCO
        where its verdicts are known, else those above the case's onset (the ramp's, or
        the linearised one)."""
        states = self.states.get(case.get("name"))
        if states is not None and len(states) == len(case.get("points", [])):
            pts = [p for p, s in zip(case["points"], states) if s == "lco"
                   and p.get("branch", "up") == "up" and p.get("tip_vz_amplitude")]
            return sorted(pts, key=lambda p: p["U"])
        onset = case.get("flutter_speed") or case.get("flutter_speed_from_amplitude")
        if onset is None:
            lin = self.linear(case["theory"], case["bc"], case["alpha_deg"])
            onset = None if lin is None else lin.get("flutter_speed")
        if onset is None:
            return []
        pts = [p for p in case.get("points", []) if p.get("branch", "up") == "up"
               and p["U"] > onset and p.get("tip_vz_amplitude")]
        return sorted(pts, key=lambda p: p["U"])


def primary_view(flutter: dict | None) -> dict | None:
    """A flutter entry whose onset is its primary instability's (see the module
    docstring); unchanged when it has none."""
    if flutter is None:
        return None
    primary = flutter.get("primary")
    view = dict(flutter, first_crossing_speed=flutter.get("flutter_speed"),
                first_crossing_frequency_hz=flutter.get("flutter_frequency_hz"))
    if isinstance(primary, dict) and primary.get("flutter_speed") is not None:
        view.update(flutter_speed=primary["flutter_speed"],
                    flutter_frequency_hz=primary.get("flutter_frequency_hz"))
    return view


def bc_difference_lco(a: dict, b: dict, numbers: Numbers,
                      relative: bool = False) -> float | None:
    """max |A_a(U) − A_b(U)| / max A over the speeds both LCO curves span (linear
    interpolation of the tip-velocity amplitude); with ``relative``, against U / U_f of
    each case instead of U. None without an overlap."""
    pa, pb = numbers.lco_points(a), numbers.lco_points(b)
    if len(pa) < 2 or len(pb) < 2:
        return None
    fa = a.get("flutter_speed") if relative else 1.0
    fb = b.get("flutter_speed") if relative else 1.0
    if not fa or not fb:
        return None
    ua = np.array([p["U"] for p in pa]) / fa
    ub = np.array([p["U"] for p in pb]) / fb
    aa = np.array([p["tip_vz_amplitude"] for p in pa])
    ab = np.array([p["tip_vz_amplitude"] for p in pb])
    lo, hi = max(ua[0], ub[0]), min(ua[-1], ub[-1])
    if hi <= lo:
        return None
    u = np.unique(np.concatenate([ua, ub, [lo, hi]]))
    u = u[(u >= lo) & (u <= hi)]
    da, db = np.interp(u, ua, aa), np.interp(u, ub, ab)
    return float(np.max(np.abs(da - db)) / max(np.max(da), np.max(db)))


def linear_fit_r2(u, a) -> float:
    """R² of the least-squares straight line a ≈ c0 + c1 u."""
    u, a = np.asarray(u, float), np.asarray(a, float)
    coef = np.polyfit(u, a, 1)
    ss_res = float(np.sum((a - np.polyval(coef, u)) ** 2))
    ss_tot = float(np.sum((a - a.mean()) ** 2))
    return 1.0 if ss_tot == 0.0 else 1.0 - ss_res / ss_tot


def inplane_ratio(points: list[dict]) -> float | None:
    """Median over LCO points of the in-plane over the out-of-plane tip frequency."""
    r = [p["inplane_frequency_hz"] / p["frequency_hz"] for p in points
         if p.get("inplane_frequency_hz") and p.get("frequency_hz")]
    return float(np.median(r)) if r else None


# -- the claims ----------------------------------------------------------------------------
def _row(claim, paper, ours, criterion, verdict) -> dict:
    return {"claim": claim, "paper": paper, "ours": ours, "criterion": criterion,
            "verdict": verdict}


def _bc_rows(n: Numbers) -> list[dict]:
    rows = []
    for theory, alphas, wants in (("corotational", (0, 1, 2, 3, 4), "insensitive"),
                                  ("von_karman", (0, 1, 2, 3, 4), "sensitive")):
        flutter, lco = [], []
        for a in alphas:
            uf, _, src_f = n.onset(theory, "fixed", a)
            us, _, src_s = n.onset(theory, "springs", a)
            if uf is not None and us is not None:
                flutter.append((a, abs(uf - us) / (0.5 * (uf + us)), f"{src_f}/{src_s}"))
            cf, cs = n.ramp(f"{theory}-fixed-a{a}"), n.ramp(f"{theory}-springs-a{a}")
            if cf is not None and cs is not None:
                d = bc_difference_lco(cf, cs, n)
                if d is not None:
                    lco.append((a, d, "U"))
                else:
                    d = bc_difference_lco(cf, cs, n, relative=True)
                    if d is not None:
                        lco.append((a, d, "U/U_f"))
        paper = ("flutter results of the corotational (high-fidelity) model barely depend on "
                 "the root's in-plane condition" if theory == "corotational" else
                 "von Kármán flutter results differ substantially between the two root "
                 "conditions")
        if flutter:
            worst = max(flutter, key=lambda r: r[1])
            ours = "; ".join(f"α = {a}°: {_pct(d)} ({s})" for a, d, s in flutter)
            if wants == "insensitive":
                ok = worst[1] <= BC_INSENSITIVE_FLUTTER
            else:
                ok = worst[1] > BC_INSENSITIVE_FLUTTER
            verdict = "agree" if ok else "disagree"
        else:
            ours, verdict = "no α with both root conditions", NOT_COMPUTED
        rows.append(_row(f"{theory}: flutter speed vs root in-plane condition", paper,
                         "relative difference fixed/springs " + ours if flutter else ours,
                         f"{wants}: largest |U_fixed − U_springs| / mean "
                         f"{'≤' if wants == 'insensitive' else '>'} "
                         f"{BC_INSENSITIVE_FLUTTER:.0%}", verdict))
        paper_lco = ("LCO results of the corotational model barely depend on the root "
                     "condition" if theory == "corotational" else
                     "von Kármán LCO results depend on the root condition")
        if lco:
            worst = max(d for _, d, _ in lco)
            ok = worst <= BC_INSENSITIVE_LCO if wants == "insensitive" \
                else worst > BC_INSENSITIVE_LCO
            rows.append(_row(f"{theory}: LCO amplitude vs root in-plane condition", paper_lco,
                             "; ".join(f"α = {a}°: {_pct(d)} (against {x})"
                                       for a, d, x in lco),
                             f"{wants}: largest max|ΔA| / max A over common speeds U "
                             f"(else common U/U_f) {'≤' if wants == 'insensitive' else '>'} "
                             f"{BC_INSENSITIVE_LCO:.0%}", "agree" if ok else "disagree"))
        else:
            rows.append(_row(f"{theory}: LCO amplitude vs root in-plane condition", paper_lco,
                             "no α with LCO curves of both root conditions over common "
                             "speeds", "—", NOT_COMPUTED))
        if theory == "corotational":
            rows.append(_trend_row(lco))
    return rows


def _trend_row(lco) -> dict:
    paper = "the small fixed/springs LCO differences decrease as α increases"
    lco = [(a, d) for a, d, x in lco if x == "U"]
    if len(lco) < 3:
        return _row("corotational: fixed/springs LCO difference against α", paper,
                    f"{len(lco)} α with both LCO curves", "slope of the difference "
                    "against α < 0 (≥ 3 α)", NOT_COMPUTED)
    a, d = np.array(lco, float).T
    slope = float(np.polyfit(a, d, 1)[0])
    return _row("corotational: fixed/springs LCO difference against α", paper,
                f"slope {100 * slope:+.2f} %-points per degree",
                "slope of the difference against α < 0 (≥ 3 α)",
                "agree" if slope < 0 else "disagree")


def _paper_number_row(n: Numbers, alpha: float, speed: float, freq: float) -> list[dict]:
    ramp = n.ramp(f"von_karman-fixed-a{alpha:g}")
    lin = n.linear("von_karman", "fixed", alpha)
    out = []
    for what, paper, unit, key in (("flutter speed", speed, "m/s", "flutter_speed"),
                                   ("flutter frequency", freq, "Hz", "flutter_frequency_hz")):
        r = None if ramp is None else ramp.get(key)
        l = None if lin is None else lin.get(key)
        basis, value = ("ramp", r) if r is not None else ("linearised", l)
        ours = f"ramp {_fmt(r, unit)}, linearised {_fmt(l, unit)}"
        if value is None:
            verdict = NOT_COMPUTED
        else:
            rel = abs(value - paper) / paper
            verdict = ("agree" if rel <= PAPER_NUMBER_TOL else "disagree") + \
                f" ({basis}: {100 * (value - paper) / paper:+.1f} %)"
        out.append(_row(f"von Kármán, fixed, α = {alpha:g}°: {what}", f"{paper:g} {unit}",
                        ours, f"|ours − paper| / paper ≤ {PAPER_NUMBER_TOL:.0%} (ramp "
                        f"first, else linearised)", verdict))
    return out


def _above_100_row(n: Numbers) -> dict:
    parts, verdicts = [], []
    for alpha in (3, 4):
        lin = n.linear("von_karman", "fixed", alpha)
        ramp = n.ramp(f"von_karman-fixed-a{alpha}")
        u = None
        top = None
        if ramp is not None and ramp.get("flutter_speed") is not None:
            u = ramp["flutter_speed"]
        elif lin is not None:
            u = lin.get("flutter_speed")
            top = max((p["U"] for p in lin.get("points", [])), default=None)
        if lin is None and ramp is None:
            continue
        if u is not None:
            parts.append(f"α = {alpha}°: {_fmt(u, 'm/s')}")
            verdicts.append(u > 100.0)
        elif top is not None and top >= 100.0:
            parts.append(f"α = {alpha}°: no flutter up to {top:g} m/s")
            verdicts.append(True)
        elif top is not None:
            parts.append(f"α = {alpha}°: no flutter up to {top:g} m/s (range too short)")
    verdict = NOT_COMPUTED if not verdicts else ("agree" if all(verdicts) else "disagree")
    return _row("von Kármán, fixed, α > 2°: flutter speed", "above 100 m/s",
                "; ".join(parts) or "—", "onset > 100 m/s, or none found in a search "
                "reaching ≥ 100 m/s", verdict)


def _fig18_row(n: Numbers) -> dict:
    from master.study.grid import TIME_HISTORY_CASE

    lo, hi = FIG18_ONSET
    ramp = n.ramp(TIME_HISTORY_CASE)
    lin = n.linear("corotational", "fixed", 4)
    values = [("ramp", None if ramp is None else ramp.get("flutter_speed")),
              ("linearised", None if lin is None else lin.get("flutter_speed"))]
    ours = ", ".join(f"{k} {_fmt(v, 'm/s')}" for k, v in values)
    basis = next(((k, v) for k, v in values if v is not None), None)
    if basis is None:
        verdict = NOT_COMPUTED
    else:
        verdict = ("agree" if lo <= basis[1] <= hi else "disagree") + f" ({basis[0]})"
    return _row("corotational, fixed, α = 4°: flutter speed implied by Fig. 18's caption",
                f"21 m/s ≈ 20 % below and 28.5 m/s ≈ 5 % above: {lo:.1f}–{hi:.1f} m/s",
                ours, f"ours in [{lo:.2f}, {hi:.2f}] m/s (21/0.85…21/0.75 ∩ "
                      "28.5/1.1…28.5/1.0); ramp first", verdict)


def _lco_shape_rows(n: Numbers) -> list[dict]:
    lin_rows, freq_rows = [], []
    for name, case in n.cases.items():
        pts = n.lco_points(case)
        if len(pts) >= 3:
            lin_rows.append((name, linear_fit_r2([p["U"] for p in pts],
                                                 [p["tip_vz_amplitude"] for p in pts])))
        f = [p["frequency_hz"] for p in pts if p.get("frequency_hz")]
        if len(f) >= 2:
            freq_rows.append((name, (max(f) - min(f)) / float(np.mean(f))))
    rows = []
    if lin_rows:
        bad = [r for r in lin_rows if r[1] < LINEAR_R2]
        rows.append(_row("LCO amplitude against speed", "grows nearly linearly with U",
                         f"R² ≥ {LINEAR_R2} in {len(lin_rows) - len(bad)} of "
                         f"{len(lin_rows)} "
                         f"cases; lowest {min(r[1] for r in lin_rows):.3f} "
                         f"({min(lin_rows, key=lambda r: r[1])[0]})",
                         f"every case with ≥ 3 LCO points: R² of a straight line ≥ "
                         f"{LINEAR_R2}", "agree" if not bad else "disagree"))
    else:
        rows.append(_row("LCO amplitude against speed", "grows nearly linearly with U", "—",
                         f"R² ≥ {LINEAR_R2}", NOT_COMPUTED))
    if freq_rows:
        worst = max(freq_rows, key=lambda r: r[1])
        rows.append(_row("LCO frequency against speed", "depends only weakly on U",
                         f"largest (max − min)/mean {_pct(worst[1])} ({worst[0]})",
                         f"every case with ≥ 2 LCO points: (max − min)/mean ≤ "
                         f"{WEAK_FREQUENCY:.0%}",
                         "agree" if worst[1] <= WEAK_FREQUENCY else "disagree"))
    else:
        rows.append(_row("LCO frequency against speed", "depends only weakly on U", "—",
                         f"(max − min)/mean ≤ {WEAK_FREQUENCY:.0%}", NOT_COMPUTED))
    return rows


def _inplane_rows(n: Numbers) -> list[dict]:
    """The paper's in-plane claim, made for its α = 4° time histories, judged on the cases
    at α > 0. At α = 0 the flat plate's in-plane motion is quadratic in the deflection, so
    it oscillates at twice the frequency whatever the theory: those ratios are listed, not
    judged."""
    rows = []
    for theory, paper in (("corotational", "in-plane tip frequency ≈ out-of-plane"),
                          ("von_karman", "in-plane tip frequency = 2 × out-of-plane")):
        target, tol = INPLANE_RATIO_TOL[theory]
        ratios = [(name, c["alpha_deg"], inplane_ratio(n.lco_points(c)))
                  for name, c in n.cases.items() if c["theory"] == theory]
        ratios = [(k, a, r) for k, a, r in ratios if r is not None]
        judged = [(k, r) for k, a, r in ratios if a != 0]
        flat = [(k, r) for k, a, r in ratios if a == 0]
        crit = (f"every case at α > 0: |median f_in/f_out − {target:g}| ≤ {tol:g} (LCO "
                f"points)")
        note = ("; not judged, α = 0 (flat plate, in-plane motion quadratic): " +
                "; ".join(f"{k}: {r:.2f}" for k, r in flat)) if flat else ""
        if not judged:
            rows.append(_row(f"{theory}: in-plane vs out-of-plane tip frequency", paper,
                             ("—" + note) if note else "—", crit, NOT_COMPUTED))
            continue
        ours = "; ".join(f"{k}: {r:.2f}" for k, r in judged)
        ok = all(abs(r - target) <= tol for _, r in judged)
        rows.append(_row(f"{theory}: in-plane vs out-of-plane tip frequency", paper,
                         "f_in/f_out " + ours + note, crit, "agree" if ok else "disagree"))
    return rows


def _subiteration_row(n: Numbers) -> dict:
    values = [p["subiterations_mean"] for c in n.cases.values() for p in c.get("points", [])
              if p.get("subiterations_mean") is not None]
    lo, hi = PAPER_SUBITERATIONS
    paper = f"typically {lo:g}–{hi:g} subiterations per step"
    if not values:
        return _row("subiterations per step", paper, "—", f"mean in [{lo:g}, {hi:g}]",
                    NOT_COMPUTED)
    mean = float(np.mean(values))
    verdict = "agree" if lo <= mean <= hi else (
        "disagree (fewer than the paper)" if mean < lo else "disagree (more than the paper)")
    return _row("subiterations per step", paper,
                f"mean {mean:.2f}, per-speed range {min(values):.2f}–{max(values):.2f} "
                f"({len(values)} speeds)", f"mean over all speeds in [{lo:g}, {hi:g}]",
                verdict)


def claims(results: dict, states: dict | None = None) -> list[dict]:
    """Every claim of the paper the issue lists, with ours and a computed verdict
    (``states`` as in :class:`Numbers`)."""
    n = Numbers(results, states)
    rows = _bc_rows(n)
    rows += _paper_number_row(n, 1.0, 36.0, 42.5)
    rows += _paper_number_row(n, 2.0, 57.0, 114.0)
    rows.append(_above_100_row(n))
    rows.append(_fig18_row(n))
    rows += _lco_shape_rows(n)
    rows += _inplane_rows(n)
    rows.append(_subiteration_row(n))
    return rows


# -- further sections -------------------------------------------------------------------------
def onset_comparison(results: dict) -> list[dict]:
    """Per ramp case: the ramp's onset against the linearised one, within the ramp's
    speed spacing."""
    n = Numbers(results)
    rows = []
    for name, c in n.cases.items():
        lin = n.linear(c["theory"], c["bc"], c["alpha_deg"])
        ur, ul = c.get("flutter_speed"), None if lin is None else lin.get("flutter_speed")
        speeds = sorted({p["U"] for p in c.get("points", [])})
        spacing = float(np.max(np.diff(speeds))) if len(speeds) >= 2 else None
        if ur is None or ul is None or spacing is None:
            verdict = NOT_COMPUTED
        else:
            verdict = "agree" if abs(ur - ul) <= spacing else "disagree"
        rows.append({"name": name, "ramp": ur,
                     "amplitude": c.get("flutter_speed_from_amplitude"), "linear": ul,
                     "spacing": spacing, "verdict": verdict})
    return rows


def second_instabilities(results: dict) -> list[str]:
    """Per linearised analysis, the branches that go unstable besides the primary one,
    with the lowest damping ratio each reaches over the grid (analyses stored without
    crossings: every branch whose damping ratio turns negative)."""
    lines = []
    for f in results["flutter_analysis"]:
        if f.get("error") is not None or not f.get("points"):
            continue
        primary = f.get("primary") or {}
        crossings = f.get("crossings")
        if crossings:
            weak = [c for c in crossings if c["direction"] > 0
                    and c["branch"] != primary.get("branch")]
            if weak:
                lines.append(
                    f"{f['name']}: primary {_fmt(primary.get('flutter_speed'))} m/s at "
                    f"{_fmt(primary.get('flutter_frequency_hz'))} Hz (lowest ζ "
                    f"{_fmt(primary.get('min_damping_ratio'), digits=3)}); weaker: " +
                    ", ".join(f"{c['U']:.1f} m/s at {c['frequency_hz']:.1f} Hz (lowest ζ "
                              f"{c.get('min_damping_ratio', float('nan')):.2g})"
                              for c in weak))
            continue
        first: dict[int, tuple[float, float]] = {}
        for p in f["points"]:
            for k, (z, fr) in enumerate(zip(p["damping_ratios"], p["frequencies_hz"])):
                if z < 0 and k not in first:
                    first[k] = (p["U"], fr)
        if len(first) >= 2:
            onsets = sorted(first.values())
            lines.append(f"{f['name']}: {len(first)} unstable branches; after the first "
                         f"({onsets[0][0]:g} m/s, {onsets[0][1]:.1f} Hz): " +
                         ", ".join(f"{u:g} m/s at {fr:.1f} Hz" for u, fr in onsets[1:]))
    return lines


def subcritical_branches(results: dict) -> tuple[int, list[str]]:
    """(cases with a down branch, findings). Subcritical: a down-branch LCO of the flutter
    mode (frequency within 20 % of the case's flutter frequency) below the case's flutter
    speed, where the up branch decayed (no LCO and a positive fitted damping ratio) — an up
    hold that was still growing proves nothing. Down-branch "LCOs" of another branch (e.g.
    a weak high-frequency mode left ringing) are listed apart."""
    n_down, lines = 0, []
    for c in results["cases"]:
        down = [p for p in c.get("points", []) if p.get("branch") == "down"]
        if not down:
            continue
        n_down += 1
        up = {p["U"]: p for p in c["points"] if p.get("branch", "up") == "up"}
        f_flutter = c.get("flutter_frequency_hz")
        hits, other = [], []
        for p in down:
            if not p.get("tip_vz_amplitude"):
                continue
            q = up.get(p["U"], {})
            onset = c.get("flutter_speed")
            decayed = q.get("tip_vz_amplitude") is None and (
                (q.get("damping_ratio") or 0.0) > 0.0) and onset is not None \
                and p["U"] < onset
            same_mode = f_flutter and p.get("frequency_hz") and \
                abs(p["frequency_hz"] - f_flutter) <= 0.2 * f_flutter
            if decayed and same_mode:
                hits.append(p["U"])
            elif decayed:
                other.append(f"{p['U']:g} m/s at {_fmt(p.get('frequency_hz'))} Hz")
        if hits:
            lines.append(f"{c['name']}: the flutter-mode LCO persists on the way down at "
                         f"{', '.join(f'{u:g}' for u in sorted(hits))} m/s, where the ramp up "
                         f"decayed: subcritical (hysteresis)")
        if other:
            lines.append(f"{c['name']}: on the way down an oscillation of another branch "
                         f"remains at {'; '.join(other)} (not the flutter mode)")
    return n_down, lines


# -- figures ---------------------------------------------------------------------------------
def figures(out: Path, results: dict, thickness: float | None) -> tuple[list, list]:
    """Draw the paper-layout figures into ``out``: ([(title, file name)], [problems])."""
    drawn, problems = [], []
    try:
        from master import plots
    except ImportError as err:
        return drawn, [f"no figures: master.plots unavailable ({err})"]
    from master.study.grid import TIME_HISTORY_CASE, TIME_HISTORY_SPEEDS

    grid = [c for c in results["cases"] if c.get("error") is None and c.get("points")]

    def draw(caption, filename, fn, *args, **kw):
        try:
            fn(Path(out) / filename, *args, **kw)
            drawn.append((caption, filename))
        except Exception as err:  # noqa: BLE001 - one bad figure must not lose the report
            problems.append(f"{filename}: {type(err).__name__}: {err}")

    onsets = [dict(c, label=f"{c['theory']}, {c['bc']} (ramp)") for c in grid]
    onsets += [dict(primary_view(f), label=f"{f['theory']}, {f['bc']} (linearised)")
               for f in results["flutter_analysis"] if f.get("error") is None]
    if onsets:
        draw("Flutter speed and frequency against α (Figs. 3–4)", "flutter_vs_alpha.png",
             plots.plot_flutter_vs_alpha, onsets)
    for alpha in sorted({c["alpha_deg"] for c in grid}):
        at = [c for c in grid if c["alpha_deg"] == alpha]
        draw(f"LCO tip-velocity amplitude and frequency, α = {alpha:g}° (Figs. 5–14)",
             f"lco_a{alpha:g}.png", plots.plot_lco_vs_speed, at,
             title=f"α = {alpha:g}°")
        if thickness is not None and alpha in (0.0, 2.0, 4.0):
            draw(f"Normalised LCO amplitude v/(ωh), α = {alpha:g}° (Figs. 15–17)",
                 f"normalised_a{alpha:g}.png", plots.plot_normalised_amplitude, at,
                 thickness, title=f"α = {alpha:g}°")
    # the ramp's history from the figures' first speed on; a ramp that stopped early is
    # still drawn, up to where it stopped
    th = next((c for c in results["cases"] if c["name"] == TIME_HISTORY_CASE), None)
    if th is not None and thickness is not None:
        history = _history(Path(out) / "cases" / th["name"] / "history.npz",
                           from_speed=TIME_HISTORY_SPEEDS[0])
        stopped = "" if th.get("error") is None else \
            f" — up to t = {history['t'][-1]:.2f} s, where the run stopped" \
            if history is not None else ""
        if history is None:
            problems.append(f"time_history.png: no readable history.npz reaching "
                            f"{TIME_HISTORY_SPEEDS[0]:g} m/s in {TIME_HISTORY_CASE}")
        else:
            draw(f"Tip u_z/h, u_x/h, u_y/h against time, α = 4°, fixed, from "
                 f"{TIME_HISTORY_SPEEDS[0]:g} m/s (t = {history['t'][0]:.2f} s of the "
                 f"{TIME_HISTORY_CASE} ramp; Figs. 18–20)" + stopped,
                 "time_history.png", plots.plot_tip_components, history["t"],
                 history["tip_ux"], history["tip_uy"], history["tip_uz"], thickness,
                 history["steps"])
    return drawn, problems


def _history(path: Path, from_speed: float | None = None) -> dict | None:
    """The recorded tip history of a ramp folder's ``history.npz`` (None if unreadable),
    from the first step at ``from_speed`` m/s or above when given (None if none is)."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            h = {k: np.array(npz[k]) for k in ("t", "U", "tip_ux", "tip_uy", "tip_uz")}
    except (OSError, KeyError, ValueError):
        return None
    holds = _speed_holds(h["U"])
    if from_speed is not None:
        holds = [(i, j) for i, j in holds if h["U"][j] >= from_speed - 1e-9]
        if not holds:
            return None
        first = holds[0][0]
        h = {k: v[first:] for k, v in h.items()}
        holds = [(i - first, j - first) for i, j in holds]
    h["steps"] = [(float(h["t"][i]), float(h["U"][j])) for i, j in holds]
    return h


def _speed_holds(U: np.ndarray) -> list[tuple[int, int]]:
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


# -- the README ------------------------------------------------------------------------
def _table(header, rows) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join(str(x).replace("|", "\\|") for x in r) + " |")
    return lines


def readme(data: dict, results: dict, drawn, problems) -> str:
    rows = claims(results, data["states"])
    L = ["# The paper's study, reproduced", "",
         f"Our results beside every number and claim of {PAPER}, §III. Generated by "
         "`aefmu study`; do not edit by hand.", "",
         f"Regenerate: `{_rerun(data)}` (finished cases are kept; delete "
         f"`{data['out']}/cases/<name>/` to rerun one), the convergence and sensitivity "
         f"studies: `aefmu study --convergence --out {data['out']}`, or only this report "
         f"from the results on disk: `aefmu study --report-only --out {data['out']}`.", ""]
    statuses = [v[0] for v in data["cases"].values()]
    L += [f"Cases: {statuses.count('finished')} finished, {statuses.count('failed')} failed, "
          f"{statuses.count('incomplete')} incomplete; "
          f"{sum(1 for v in data['flutter'].values() if v[1] is None)} linearised flutter "
          f"analyses behind the ramps (the flutter-only cases are among the cases). Total "
          f"wall time {results['wall_seconds']:.0f} s.", ""]
    L += _resolution(data)
    L += ["## The paper's claims", "",
          "Each verdict is computed from the numbers with the criterion shown.", ""]
    L += _table(("claim", "paper", "ours", "criterion", "verdict"),
                [(r["claim"], r["paper"], r["ours"], r["criterion"], r["verdict"])
                 for r in rows])
    discussion = Path(data.get("out", ".")) / "discussion.md"
    if discussion.is_file():
        L += ["", "## Discussion", "", "(Written by the developers from the numbers in this "
              "report: `discussion.md` in the study folder, kept when the report is "
              "regenerated.)", "", discussion.read_text().strip()]
    L += ["", "## Figures", ""]
    for title, name in drawn:
        L += [f"### {title}", "", f"![{title}]({name})", ""]
    if not drawn:
        L += ["No figures (no results yet).", ""]
    for p in problems:
        L += [f"- figure not drawn: {p}"]
    L += ["", "## Cases", ""]
    from master.study.grid import case_grid
    flutter_only = {c.name for c in case_grid() if c.kind == "flutter"}
    not_run = [n for n in data["grid_names"] if n not in data["cases"]
               and not (n in flutter_only and n in data["flutter"])]
    if not_run:
        L += ["Not run yet: " + ", ".join(not_run) + ".", ""]
    case_rows = []
    for name, (status, summary, error, spec) in data["cases"].items():
        s = summary or {}
        speeds = "" if spec is None or not spec.speeds else \
            f"{spec.speeds[0]:g}–{spec.speeds[-1]:g} ({len(spec.speeds)})"
        done = len(data.get("partial", {}).get(name, []))
        if error is not None and done:
            status = f"{status} after {done} completed speed(s)"
        case_rows.append((name, status if error is None else f"{status}: {error}", speeds,
                          "" if spec is None else spec.onset_source,
                          _fmt(s.get("flutter_speed")), _fmt(s.get("flutter_frequency_hz")),
                          _fmt(s.get("flutter_speed_from_amplitude")),
                          _fmt(s.get("wall_seconds"), digits=3)))
    L += _table(("case", "status", "speeds (m/s)", "ramp centred on", "onset, damping (m/s)",
                 "frequency (Hz)", "onset, A² fit (m/s)", "wall (s)"), case_rows)
    flutter_rows = []
    for k, (s, e) in data["flutter"].items():
        v = primary_view(s) or {}
        q = (s or {}).get("primary") or {}
        flutter_rows.append((k, "finished" if e is None else f"failed: {e}",
                             _fmt(v.get("flutter_speed")), _fmt(v.get("flutter_frequency_hz")),
                             _fmt(q.get("min_damping_ratio"), digits=3),
                             _fmt(v.get("first_crossing_speed")),
                             _fmt(v.get("first_crossing_frequency_hz")), _fmt(v.get("modes"))))
    L += ["", "Linearised flutter analyses (primary instability: the branch whose damping "
          "falls lowest over the speed grid; first crossing: the lowest speed at which any "
          "branch leaves the unit circle, the `aefmu flutter --json` onset):", ""]
    L += _table(("analysis", "status", "primary onset (m/s)", "frequency (Hz)",
                 "lowest ζ", "first crossing (m/s)", "at (Hz)", "modes"),
                flutter_rows) if flutter_rows else ["None run."]
    L += ["", "## Time-domain onset against the linearised analysis", "",
          "Criterion: the ramp's damping-crossing onset within one speed spacing of the "
          "linearised onset.", ""]
    L += _table(("case", "ramp (m/s)", "A² fit (m/s)", "linearised (m/s)", "spacing (m/s)",
                 "verdict"),
                [(r["name"], _fmt(r["ramp"]), _fmt(r["amplitude"]), _fmt(r["linear"]),
                  _fmt(r["spacing"], digits=3), r["verdict"])
                 for r in onset_comparison(results)]) or [NOT_COMPUTED]
    L += _harmonics(data.get("harmonics") or {})
    L += _mechanism(_read(Path(data.get("out", ".")) / "mechanism.json"))
    L += _companions(Path(data.get("out", ".")), results)
    L += ["", "## Convergence and sensitivities", ""]
    L += _convergence(results["convergence"])
    L += _tolerance(_read(Path(data.get("out", ".")) / "tolerance_reference.json"), results)
    L += ["", "## A second, weaker instability", ""]
    second = second_instabilities(results)
    L += [f"- {s}" for s in second] if second else [
        "No linearised analysis shows a second unstable branch." if results[
            "flutter_analysis"] else NOT_COMPUTED + " (no linearised analysis)."]
    L += ["", "Whether it persists under mesh and time-step refinement: " + (
        "see the convergence tables above." if results["convergence"] else NOT_COMPUTED + ".")]
    L += ["", "## Subcritical LCO branches (ramp down)", ""]
    n_down, sub = subcritical_branches(results)
    if n_down == 0:
        L += [NOT_COMPUTED + ": no case was ramped down (`aefmu study --down`)."]
    else:
        subcritical = [x for x in sub if "subcritical" in x]
        L += [f"- {x}" for x in sub]
        if not subcritical:
            L += ["", f"None of the {n_down} cases ramped down shows a flutter-mode LCO on the "
                      "way down where the way up decayed."]
    L += ["", "## Wall time", ""]
    L += _wall(data, results)
    return "\n".join(L) + "\n"


def first_bending_torsion(frequencies, shapes) -> tuple[float, float]:
    """(f_bending, f_torsion) Hz: the lowest mode labelled bending and the lowest labelled
    torsion (the two lowest modes where a label is missing)."""
    fb = next((f for f, s in zip(frequencies, shapes) if s == "bending"), frequencies[0])
    ft = next((f for f, s in zip(frequencies, shapes) if s == "torsion"), frequencies[1])
    return float(fb), float(ft)


def _mechanism(data) -> list[str]:
    """The paper's mechanism: deformed-state bending and torsion frequencies against α."""
    L = ["", "## The mechanism: deformed-state frequencies against α", ""]
    if not isinstance(data, dict) or not data.get("rows"):
        return L + [NOT_COMPUTED + " (`aefmu study --convergence deformed_modes`)."]
    L += [f"Natural frequencies of the wing deformed by its static aeroelastic load at "
          f"U = {data['U']:g} m/s (paper's meshes). The coalescence flutter speed grows with "
          "the separation of the first bending and first torsion frequencies (the paper's "
          "explanation of the flutter speed against α).", ""]
    rows = []
    for r in data["rows"]:
        fb, ft = first_bending_torsion(r["frequencies_hz"], r.get("shapes", []))
        rows.append((r["theory"], r["bc"], f"{r['alpha_deg']:g}", f"{r['tip_uz_over_h']:.2f}",
                     f"{fb:.2f}", f"{ft:.2f}", f"{ft - fb:.2f}",
                     ", ".join(f"{f:.1f} ({s})" for f, s in zip(r["frequencies_hz"],
                                                                r.get("shapes", [])))))
    return L + _table(("theory", "root", "α (°)", "tip u_z/h", "f bending (Hz)",
                       "f torsion (Hz)", "separation (Hz)", "lowest modes (Hz)"), rows)


def _rerun(data: dict) -> str:
    """The study command with the settings of the invocation that covered the most cases
    (the latest of those)."""
    from master.study.grid import command_line

    runs = [r for r in data["runs"] if isinstance(r.get("settings"), dict)]
    if not runs:
        return command_line({}, data["out"])
    best = max(range(len(runs)), key=lambda i: (len(runs[i].get("ran", [])) +
                                               len(runs[i].get("skipped", [])), i))
    return command_line(runs[best]["settings"], data["out"])


def _lco_summary(case: dict) -> str:
    """'U: amplitude' of a case's up-branch LCO points with an amplitude."""
    pts = [p for p in case.get("points", []) if p.get("branch", "up") == "up"
           and p.get("tip_vz_amplitude")]
    return ", ".join(f"{p['U']:g}: {p['tip_vz_amplitude']:.3g}" for p in pts) or "—"


def _companions(out: Path, results: dict) -> list[str]:
    """The same cases in companion studies (subfolders of ``out`` holding their own
    ``results.json``, e.g. a subset run at another resolution), beside this study's."""
    L = []
    mine = {c["name"]: c for c in results["cases"] if c.get("error") is None}
    lin_mine = {f["name"]: primary_view(f) for f in results["flutter_analysis"]
                if f.get("error") is None}
    for folder in sorted(p for p in out.iterdir() if p.is_dir()) if out.is_dir() else []:
        other = _read(folder / "results.json")
        if not isinstance(other, dict) or not other.get("cases"):
            continue
        lin_other = {f["name"]: primary_view(f) for f in other.get("flutter_analysis", [])
                     if f.get("error") is None}
        L += ["", f"## Companion study: `{folder.name}/`", "",
              f"The same cases run by the same command into [`{folder.name}/`]"
              f"({folder.name}/README.md), beside this study's. LCO: tip-velocity "
              "amplitude (m/s) at each speed (m/s) where the ramp found one.", ""]
        rows = []
        for c in other["cases"]:
            name = c.get("name")
            key = f"{c.get('theory')}-{c.get('bc')}-a{c.get('alpha_deg', 0):g}"
            here = mine.get(name, {})
            lo, lh = lin_other.get(key) or {}, lin_mine.get(key) or {}
            rows.append((name, _fmt(c.get("flutter_speed")), _fmt(here.get("flutter_speed")),
                         _fmt(lo.get("flutter_speed")), _fmt(lh.get("flutter_speed")),
                         _lco_summary(c) if c.get("error") is None else f"failed: {c['error']}",
                         _lco_summary(here) if here else "—"))
        L += _table(("case", f"onset, {folder.name} (m/s)", "onset, here (m/s)",
                     f"linearised, {folder.name}", "linearised, here",
                     f"LCO, {folder.name}", "LCO, here"), rows)
    return L


def _harmonics(harmonics: dict) -> list[str]:
    """The LCO tip-velocity amplitude of every LCO point beside its first and third
    harmonics (points.json's ``tip_vz_harmonics``)."""
    L = ["", "## LCO tip-velocity amplitude and its harmonics", "",
         "The LCO amplitude of the figures is the peak one (half the range of v_z over the "
         "last cycles); beside it the amplitudes of the LCO's first harmonic (the "
         "16 Hz cycle itself) and third harmonic (near 49 Hz), fitted over the same cycles. "
         "Per case and LCO point: U (m/s): peak / first / third (m/s).", ""]
    rows = []
    for name, points in harmonics.items():
        cells = [f"{U:g}{'' if branch == 'up' else ' (' + branch + ')'}: {_fmt(peak)} / "
                 f"{_fmt(h[0])} / {_fmt(h[2] if len(h) > 2 else None)}"
                 for U, branch, peak, h in points]
        if cells:
            rows.append((name, "; ".join(cells)))
    return L + (_table(("case", "U: peak / first / third harmonic"), rows) if rows
                else ["No LCO point records its harmonics (none yet, or post-processed "
                      "before they were: `aefmu study --reanalyse` adds them)."])


def _resolution(data: dict) -> list[str]:
    """Which wing configuration (and so which meshes and steps) the cases ran on."""
    from master.config import load_config

    paths = sorted({spec.config_path or "" for _, _, _, spec in data["cases"].values()
                    if spec is not None})
    if not paths:
        return []
    L = ["## Resolution", ""]
    for path in paths:
        try:
            c = load_config(path or None)
        except Exception as err:  # noqa: BLE001 - the report must not fail on a moved file
            L += [f"- `{path}`: not readable ({err})"]
            continue
        L += [f"- {'`' + path + '`' if path else 'the paper’s wing (default configuration)'}: "
              f"{c.structure.n_chord_elements} shell elements along the root chord, "
              f"{c.aero.n_chord} x {c.aero.n_span} vortex rings, wake "
              f"{c.aero.wake_chords:g} root chords, aero step {c.aero.dt:g} s, structural "
              f"substep ≤ {c.structure.max_substep:g} s."]
    return L + [""]


def _convergence(conv: dict) -> list[str]:
    L = []
    known = [k for k, _ in CONVERGENCE_STUDIES]
    for key, title in CONVERGENCE_STUDIES + tuple((k, k) for k in conv if k not in known):
        L += [f"### {title}", ""]
        study = conv.get(key)
        rows = study.get("rows") if isinstance(study, dict) else None
        if not rows:
            L += [NOT_COMPUTED + ".", ""]
            continue
        has_lco = any(r.get("lco_amplitude") is not None or r.get("lco_state") for r in rows)
        has_first = any(r.get("first_crossing_speed") is not None
                        and r.get("first_crossing_speed") != r.get("flutter_speed")
                        for r in rows)
        header = [study.get("parameter", "value"), "primary onset (m/s)", "frequency (Hz)"]
        header += ["first crossing"] if has_first else []
        has_fundamental = any(r.get("lco_fundamental") is not None for r in rows)
        header += ["LCO v_z amplitude (m/s)"] if has_lco else []
        header += ["its fundamental (m/s)"] if has_fundamental else []
        header += ["LCO frequency (Hz)", "LCO u_z/h"] if has_lco else []
        table = []
        for r in rows:
            if r.get("error"):
                table.append([r.get("value"), f"failed: {r['error']}"] +
                             [""] * (len(header) - 2))
                continue
            line = [r.get("value"), _fmt(r.get("flutter_speed")),
                    _fmt(r.get("flutter_frequency_hz"))]
            if has_first:
                fc = r.get("first_crossing_speed")
                line.append("same" if fc == r.get("flutter_speed") else
                            f"{_fmt(fc)} m/s at {_fmt(r.get('first_crossing_frequency_hz'))} Hz")
            if has_lco:
                state = r.get("lco_state")
                amp = _fmt(r.get("lco_amplitude"))
                line += [amp if state in (None, "lco") else f"{amp} ({state})"]
                line += [_fmt(r.get("lco_fundamental"))] if has_fundamental else []
                line += [_fmt(r.get("lco_frequency_hz")),
                         _fmt(r.get("lco_tip_uz_amplitude_over_h"))]
            table.append(line)
        L += _table(header, table)
        good = [r for r in rows if not r.get("error")]
        if len(good) >= 2:
            changes = []
            for k, what in (("flutter_speed", "primary onset"),
                            ("lco_amplitude", "LCO amplitude"),
                            ("lco_fundamental", "its fundamental")):
                vals = [r.get(k) for r in good if r.get(k) is not None]
                if len(vals) >= 2 and vals[-1]:
                    changes.append(f"{what} {100 * (vals[-1] - vals[-2]) / vals[-1]:+.2f} %")
            if changes:
                L += ["", "Last two rows with a value: " + ", ".join(changes) + "."]
        if study.get("note"):
            L += ["", str(study["note"])]
        L += [""]
    return L


def _relative(a, b) -> float | None:
    """|a - b| / |b|, None where either is missing or b is 0."""
    if a is None or b is None or not b:
        return None
    return abs(float(a) - float(b)) / abs(float(b))


def tolerance_rows(reference: dict, results: dict) -> list[dict]:
    """One row per case finished both here and in ``reference`` (see the module
    docstring): the onsets, the largest relative change of the LCO amplitude and
    frequency over the speeds both ran (same speed within 0.005 m/s and branch, an LCO in
    both), the mean subiterations per step and the wall time of each."""
    old = {c.get("name"): c for c in reference.get("cases", []) if not c.get("error")}
    rows = []
    for case in results["cases"]:
        ref = old.get(case.get("name"))
        if case.get("error") or ref is None:
            continue
        pairs = [(p, q) for p in case.get("points", []) for q in ref.get("points", [])
                 if abs(p["U"] - q["U"]) < 0.005 and p.get("branch") == q.get("branch")]
        lco = [(p, q) for p, q in pairs if p.get("tip_vz_amplitude") is not None
               and q.get("tip_vz_amplitude") is not None]
        amp = [_relative(p["tip_vz_amplitude"], q["tip_vz_amplitude"]) for p, q in lco]
        freq = [_relative(p.get("frequency_hz"), q.get("frequency_hz")) for p, q in lco]
        freq = [f for f in freq if f is not None]

        def subit(c):
            values = [p["subiterations_mean"] for p in c.get("points", [])
                      if p.get("subiterations_mean") is not None]
            return float(np.mean(values)) if values else None

        rows.append({"name": case["name"], "onset": case.get("flutter_speed"),
                     "onset_ref": ref.get("flutter_speed"),
                     "amplitude_onset": case.get("flutter_speed_from_amplitude"),
                     "amplitude_onset_ref": ref.get("flutter_speed_from_amplitude"),
                     "lco_speeds": len(lco), "amplitude_change": max(amp) if amp else None,
                     "frequency_change": max(freq) if freq else None,
                     "subiterations": subit(case), "subiterations_ref": subit(ref),
                     "wall": case.get("wall_seconds"), "wall_ref": ref.get("wall_seconds")})
    return rows


def _tolerance(reference, results: dict) -> list[str]:
    if not isinstance(reference, dict) or not reference.get("cases"):
        return []
    rows = tolerance_rows(reference, results)
    tols = sorted({c.get("tol") for c in results["cases"] if c.get("tol") is not None})
    now = ", ".join(f"{t:g}" for t in tols) or "?"
    L = ["### Coupling tolerance", "",
         f"The cases above ran at the coupling tolerance {now}; the same grid ran before at "
         f"{reference.get('tol', '?'):g} (`tolerance_reference.json`). LCO columns: the "
         f"largest relative change over the speeds that reached an LCO in both runs.", ""]
    if not rows:
        return L + [NOT_COMPUTED + " (no case finished in both runs).", ""]

    def pair(a, b, digits=4):
        return f"{_fmt(a, digits=digits)} / {_fmt(b, digits=digits)}"

    def pct(x):
        return "—" if x is None else f"{100 * x:.2g} %"

    L += _table(("case", "onset, damping (m/s): now / before", "A² fit (m/s)",
                 "LCO speeds", "LCO amplitude", "LCO frequency", "subiterations per step",
                 "wall (s)"),
                [(r["name"], pair(r["onset"], r["onset_ref"]),
                  pair(r["amplitude_onset"], r["amplitude_onset_ref"]), r["lco_speeds"],
                  pct(r["amplitude_change"]), pct(r["frequency_change"]),
                  pair(r["subiterations"], r["subiterations_ref"], 3),
                  pair(r["wall"], r["wall_ref"], 3)) for r in rows])
    onset = [abs(r["onset"] - r["onset_ref"]) for r in rows
             if r["onset"] is not None and r["onset_ref"] is not None]
    amp = [r["amplitude_change"] for r in rows if r["amplitude_change"] is not None]
    wall = [(r["wall"], r["wall_ref"]) for r in rows if r["wall"] and r["wall_ref"]]
    summary = []
    if onset:
        summary.append(f"damping-crossing onsets within {max(onset):.3g} m/s")
    if amp:
        summary.append(f"LCO amplitudes within {pct(max(amp))}")
    if wall:
        summary.append(f"the ramps' wall time {sum(w for w, _ in wall):.0f} s against "
                       f"{sum(w for _, w in wall):.0f} s")
    if summary:
        L += ["", "Over all cases: " + "; ".join(summary) + "."]
    return L + [""]


def _wall(data: dict, results: dict) -> list[str]:
    L = [f"{len(data['runs'])} invocation(s), {results['wall_seconds']:.0f} s in total."]
    for r in data["runs"]:
        where = f", scheduler {r['scheduler']}" if r.get("scheduler") else ""
        L.append(f"- {r.get('finished')}: {r.get('wall_seconds', 0):.0f} s, "
                 f"{r.get('workers')} worker(s){where}"
                 f"{', interrupted' if r.get('interrupted') else ''}, "
                 f"{len(r.get('ran', []))} run, {len(r.get('skipped', []))} kept, "
                 f"{len(r.get('failed', []))} failed")
    tasks: dict[str, float] = {}
    for r in data["runs"]:                   # every attempt of a task costs its time
        for label, wall in (r.get("task_wall_seconds") or {}).items():
            tasks[label] = tasks.get(label, 0.0) + float(wall)
    flutter = sum(w for k, w in tasks.items() if k.startswith("flutter "))
    ramps = {k: w for k, w in tasks.items() if not k.startswith("flutter ")}
    if tasks:
        L += ["", f"Task wall time (summed over workers and attempts): linearised flutter "
                  f"analyses {flutter:.0f} s, ramps {sum(ramps.values()):.0f} s."]
    if ramps:
        name, top = max(ramps.items(), key=lambda x: x[1])
        total = sum(ramps.values())
        L += [f"The longest ramp, {name}, took {top:.0f} s "
              f"({100 * top / total if total else 0:.0f} % of the ramps' time)."]
    timed = [c for c in results["cases"] if c.get("simulated_seconds") and c.get("wall_seconds")]
    if timed:
        simulated = sum(float(c["simulated_seconds"]) for c in timed)
        wall = sum(float(c["wall_seconds"]) for c in timed)
        L += [f"The {len(timed)} finished cases simulated {simulated:.1f} s of flight in "
              f"{wall:.0f} s of worker time: {wall / simulated:.0f} s of wall time per "
              f"simulated second and worker (each worker one core)."]
    L += _cost_split(data.get("benchmark"))
    return L


def _cost_split(bench: dict | None) -> list[str]:
    """What one coupled step costs, from ``benchmark_coupled.json`` (the output of
    ``benchmarks/coupled.py``) where the study folder holds one."""
    if not isinstance(bench, dict) or not bench.get("schemes"):
        return []
    scheme, case = bench["schemes"][0], bench.get("case", {})
    split = scheme.get("wall_per_simulated_second_split") or {}
    total = sum(split.values())
    if not total:
        return []
    parts = ", ".join(f"{name} {value:.0f} s ({100 * value / total:.0f} %)"
                      for name, value in sorted(split.items(), key=lambda x: -x[1]))
    return ["", f"What dominates (`benchmarks/coupled.py`, saved as `benchmark_coupled.json`: "
                f"α = {case.get('alpha_deg')}°, `{case.get('bc')}`, U = {case.get('U')} m/s, "
                f"{case.get('n_chord_elements')} elements along the root chord, "
                f"{scheme.get('method')}, tolerance {case.get('tol')}, "
                f"{scheme.get('subiterations_mean')} subiterations per step): one simulated "
                f"second costs {scheme.get('wall_seconds_per_simulated_second')} s of wall "
                f"time on one core: {parts}. The structure's share is its Newton iterations "
                f"(a residual and a solve with the factored iteration matrix each) and the "
                f"occasional new factorization; `exchange` is the FMI traffic (array ports "
                f"and the FMU states of every rollback)."]


def write_report(out: Path, grid_names=None, thickness: float | None = None,
                 draw_figures: bool = True) -> dict:
    """Write README.md, the figures (unless ``draw_figures`` is false) and results.json
    into ``out``; returns their paths, the figure problems and the claim rows."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = collect(out, grid_names)
    results = results_json(data)
    drawn, problems = figures(out, results, thickness) if draw_figures else ([], [])
    (out / "results.json").write_text(json.dumps(results, indent=1, allow_nan=False) + "\n")
    (out / "README.md").write_text(readme(data, results, drawn, problems))
    return {"readme": out / "README.md", "results": out / "results.json",
            "figures": [out / name for _, name in drawn], "problems": problems,
            "claims": claims(results, data["states"])}
