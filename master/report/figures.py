"""The report's figures, in the paper's layout: the flutter speed and frequency against α
(Figs. 3–4), the LCO amplitude and frequency against U per α (Figs. 5–14), the normalised
LCO amplitude (Figs. 15–17) and the tip time history of the α = 4° fixed ramp
(Figs. 18–20), drawn by :mod:`master.plots` into the study folder.

The time history is drawn from the case's full ``history.npz`` where it is readable, else
from the decimated copy the report keeps beside it (:data:`~master.report.collect.
TIME_HISTORY_FILE`); where neither is, the problem names what is missing and the command
that makes it.
"""

from __future__ import annotations

from pathlib import Path

from master.report.collect import TIME_HISTORY_FILE, time_history, tip_history
from master.report.time_step import primary_view
from master.study.grid import TIME_HISTORY_CASE, TIME_HISTORY_SPEEDS


def figures(out: Path, results: dict, thickness: float | None, history=None,
            rerun: str = "aefmu study") -> tuple[list, list]:
    """Draw the paper-layout figures into ``out``: ([(title, file name)], [problems]).
    ``history``: (columns, file) of the time-history case as
    :func:`~master.report.collect.time_history` gives them (read from ``out`` when None);
    ``rerun``: the study command that reruns the case where its history is missing."""
    drawn, problems = [], []
    try:
        from master import plots
    except ImportError as err:
        return drawn, [f"no figures: master.plots unavailable ({err})"]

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
        columns, source = time_history(out) if history is None else history
        tip = tip_history(columns, from_speed=TIME_HISTORY_SPEEDS[0])
        stopped = "" if th.get("error") is None else \
            f" — up to t = {tip['t'][-1]:.2f} s, where the run stopped" \
            if tip is not None else ""
        if tip is None:
            problems.append(_missing_history(out, source, rerun))
        else:
            draw(f"Tip u_z/h, u_x/h, u_y/h against time, α = 4°, fixed, from "
                 f"{TIME_HISTORY_SPEEDS[0]:g} m/s (t = {tip['t'][0]:.2f} s of the "
                 f"{TIME_HISTORY_CASE} ramp; Figs. 18–20)" + stopped,
                 "time_history.png", plots.plot_tip_components, tip["t"],
                 tip["tip_ux"], tip["tip_uy"], tip["tip_uz"], thickness,
                 tip["steps"])
    return drawn, problems


def _missing_history(out: Path, source: str | None, rerun: str) -> str:
    """Why the time history is not drawn, and the command that makes what it needs."""
    case = f"cases/{TIME_HISTORY_CASE}"
    if source is not None:
        return (f"time_history.png: the history in `{source}` does not reach "
                f"{TIME_HISTORY_SPEEDS[0]:g} m/s")
    return (f"time_history.png: no readable history of {TIME_HISTORY_CASE} reaching "
            f"{TIME_HISTORY_SPEEDS[0]:g} m/s: neither `{case}/history.npz` (the full "
            f"history, not committed) nor `{TIME_HISTORY_FILE}` (its decimated copy, "
            f"written by the report where it finds the full one) is in `{out}`; rerun the "
            f"case to make them: delete `{out}/{case}/`, then "
            f"`{rerun} --cases {TIME_HISTORY_CASE}`")
