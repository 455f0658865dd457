"""The verdicts of the report against the paper (Attar, Dowell & White, "Modeling Delta Wing
Limit-Cycle Oscillations Using a High-Fidelity Structural Model", Journal of Aircraft).

Every verdict beside a claim of the paper is computed from our numbers (``results.json``,
:mod:`master.report.collect`) with the criterion stated next to it; where the numbers are
missing it says "not computed". :class:`Numbers` looks the results up; :func:`claims`
gives one row per claim (claim, paper, ours, criterion, verdict); the further comparisons
are the ramps' onsets against the linearised ones (:func:`onset_comparison`), the second,
weaker instabilities (:func:`second_instabilities`), the subcritical branches of the ramps
down (:func:`subcritical_branches`) and a run at another coupling tolerance
(:func:`tolerance_rows`).
"""

from __future__ import annotations

import math

import numpy as np

from master.report.time_step import NOT_COMPUTED, converged_onset, primary_view
from master.study.grid import TIME_HISTORY_CASE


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


# -- numbers from the results ---------------------------------------------------------------
def fmt(value, unit: str = "", digits: int = 4) -> str:
    """``value`` to ``digits`` significant digits with its unit; "—" for a missing or
    non-finite value."""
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

    def converged(self, theory: str, bc: str, alpha: float) -> dict:
        """The linearised onset extrapolated in the time step
        (:func:`master.report.time_step.converged_onset`)."""
        return converged_onset(self.flutter.get(f"{theory}-{bc}-a{alpha:g}"))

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


#: which of our numbers a comparison with the paper uses, in this order
CONVERGED_FIRST = ("the linearised onset extrapolated in the time step (converged) first, "
                   "else the ramp, else the linearised at the study's step")
EXTRAPOLATED = "linearised, extrapolated in the time step"


def _extrapolated_words(converged: dict, key: str, unit: str) -> str:
    """``ours`` words of the time-step extrapolation of ``key`` (flutter_speed or
    frequency_hz): the number, or why there is none."""
    value = converged.get(key)
    if value is not None:
        error = converged.get("error_estimate") if key == "flutter_speed" else None
        return f"extrapolated in the time step {fmt(value, unit)}" + (
            f" (± {fmt(error, digits=2)}, order {fmt(converged.get('order'), digits=3)})"
            if error is not None else "")
    if converged.get("flutter_speed") is not None:      # the onset, but not the frequency
        return "extrapolated frequency: not in the asymptotic range"
    return f"extrapolation: {converged.get('status') or NOT_COMPUTED}"


def _basis(converged: dict, key: str, ramp, lin) -> tuple[str, float | None]:
    """(which, value) of the number compared with the paper: see :data:`CONVERGED_FIRST`."""
    for which, value in ((EXTRAPOLATED, converged.get(key)), ("ramp", ramp),
                         ("linearised at the study's step", lin)):
        if value is not None:
            return which, value
    return "", None


def _paper_number_row(n: Numbers, alpha: float, speed: float, freq: float) -> list[dict]:
    ramp = n.ramp(f"von_karman-fixed-a{alpha:g}")
    lin = n.linear("von_karman", "fixed", alpha)
    converged = n.converged("von_karman", "fixed", alpha)
    out = []
    for what, paper, unit, key, ckey in (
            ("flutter speed", speed, "m/s", "flutter_speed", "flutter_speed"),
            ("flutter frequency", freq, "Hz", "flutter_frequency_hz", "frequency_hz")):
        r = None if ramp is None else ramp.get(key)
        l = None if lin is None else lin.get(key)
        basis, value = _basis(converged, ckey, r, l)
        ours = (f"ramp {fmt(r, unit)}, linearised {fmt(l, unit)} at the study's step, "
                + _extrapolated_words(converged, ckey, unit))
        if value is None:
            verdict = NOT_COMPUTED
        else:
            rel = abs(value - paper) / paper
            verdict = ("agree" if rel <= PAPER_NUMBER_TOL else "disagree") + \
                f" ({basis}: {100 * (value - paper) / paper:+.1f} %)"
        out.append(_row(f"von Kármán, fixed, α = {alpha:g}°: {what}", f"{paper:g} {unit}",
                        ours, f"|ours − paper| / paper ≤ {PAPER_NUMBER_TOL:.0%} "
                        f"({CONVERGED_FIRST})", verdict))
    return out


def _above_100_row(n: Numbers) -> dict:
    parts, verdicts = [], []
    for alpha in (3, 4):
        lin = n.linear("von_karman", "fixed", alpha)
        ramp = n.ramp(f"von_karman-fixed-a{alpha}")
        converged = n.converged("von_karman", "fixed", alpha).get("flutter_speed")
        u = None
        top = None
        basis = ""
        if converged is not None:
            u, basis = converged, EXTRAPOLATED
        elif ramp is not None and ramp.get("flutter_speed") is not None:
            u, basis = ramp["flutter_speed"], "ramp"
        elif lin is not None:
            u, basis = lin.get("flutter_speed"), "linearised at the study's step"
            top = max((p["U"] for p in lin.get("points", [])), default=None)
        if lin is None and ramp is None:
            continue
        if u is not None:
            parts.append(f"α = {alpha}°: {fmt(u, 'm/s')} ({basis})")
            verdicts.append(u > 100.0)
        elif top is not None and top >= 100.0:
            parts.append(f"α = {alpha}°: no flutter up to {top:g} m/s")
            verdicts.append(True)
        elif top is not None:
            parts.append(f"α = {alpha}°: no flutter up to {top:g} m/s (range too short)")
    verdict = NOT_COMPUTED if not verdicts else ("agree" if all(verdicts) else "disagree")
    return _row("von Kármán, fixed, α > 2°: flutter speed", "above 100 m/s",
                "; ".join(parts) or "—", "onset > 100 m/s, or none found in a search "
                f"reaching ≥ 100 m/s ({CONVERGED_FIRST})", verdict)


def _fig18_row(n: Numbers) -> dict:
    lo, hi = FIG18_ONSET
    ramp = n.ramp(TIME_HISTORY_CASE)
    lin = n.linear("corotational", "fixed", 4)
    converged = n.converged("corotational", "fixed", 4)
    r = None if ramp is None else ramp.get("flutter_speed")
    l = None if lin is None else lin.get("flutter_speed")
    ours = (f"ramp {fmt(r, 'm/s')}, linearised {fmt(l, 'm/s')} at the study's step, "
            + _extrapolated_words(converged, "flutter_speed", "m/s"))
    basis, value = _basis(converged, "flutter_speed", r, l)
    if value is None:
        verdict = NOT_COMPUTED
    else:
        verdict = ("agree" if lo <= value <= hi else "disagree") + f" ({basis})"
    return _row("corotational, fixed, α = 4°: flutter speed implied by Fig. 18's caption",
                f"21 m/s ≈ 20 % below and 28.5 m/s ≈ 5 % above: {lo:.1f}–{hi:.1f} m/s",
                ours, f"ours in [{lo:.2f}, {hi:.2f}] m/s (21/0.85…21/0.75 ∩ "
                      f"28.5/1.1…28.5/1.0); {CONVERGED_FIRST}", verdict)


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


# -- further comparisons -------------------------------------------------------------------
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
                    f"{f['name']}: primary {fmt(primary.get('flutter_speed'))} m/s at "
                    f"{fmt(primary.get('flutter_frequency_hz'))} Hz (lowest ζ "
                    f"{fmt(primary.get('min_damping_ratio'), digits=3)}); weaker: " +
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
                other.append(f"{p['U']:g} m/s at {fmt(p.get('frequency_hz'))} Hz")
        if hits:
            lines.append(f"{c['name']}: the flutter-mode LCO persists on the way down at "
                         f"{', '.join(f'{u:g}' for u in sorted(hits))} m/s, where the ramp up "
                         f"decayed: subcritical (hysteresis)")
        if other:
            lines.append(f"{c['name']}: on the way down an oscillation of another branch "
                         f"remains at {'; '.join(other)} (not the flutter mode)")
    return n_down, lines


# -- another coupling tolerance -------------------------------------------------------------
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

