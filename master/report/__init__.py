"""The study's report: ``README.md``, PNG figures, ``results.json`` and the decimated time
history ``time_history.csv`` in the study folder.

The report is a function of what the study folder holds (see :mod:`master.study`), so it
can be regenerated at any time (``aefmu study --report-only``), from a clone too: the one
figure drawn from data that is not committed (the time history of Figs. 18–20) keeps a
decimated copy of its data beside the report. Every verdict beside a claim of the paper
(Attar, Dowell & White, "Modeling Delta Wing Limit-Cycle Oscillations Using a
High-Fidelity Structural Model", Journal of Aircraft) is computed from our numbers with
the criterion stated next to it; where the numbers are missing it says "not computed".

Modules, in the order the report is made:

- :mod:`~master.report.collect`: what the study folder holds, read into the report's data;
  ``results.json`` (its format); the time history's data and its decimated copy;
- :mod:`~master.report.claims`: the verdicts against the paper (:class:`Numbers`,
  :func:`claims`, the onsets against the linearised ones, the subcritical branches, the
  run at another coupling tolerance);
- :mod:`~master.report.figures`: the figures, in the paper's layout;
- :mod:`~master.report.markdown`: ``README.md`` and its sections.
"""

from __future__ import annotations

from pathlib import Path

from master.files import atomic_write
from master.report.claims import Numbers, claims
from master.report.collect import (FLUTTER_KEYS, RAMP_KEYS, TIME_HISTORY_FILE, collect,
                                   results_json, time_history, write_results,
                                   write_time_history)
from master.report.figures import figures
from master.report.markdown import readme, rerun_command

__all__ = ["FLUTTER_KEYS", "RAMP_KEYS", "Numbers", "claims", "collect", "results_json",
           "write_report"]


def write_report(out: Path, grid_names=None, thickness: float | None = None,
                 draw_figures: bool = True) -> dict:
    """Write README.md, the figures (unless ``draw_figures`` is false), results.json and,
    where the time-history case's full history is readable, its decimated copy
    (``time_history.csv``) into ``out``; returns their paths, the figure problems and the
    claim rows."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = collect(out, grid_names)
    results = results_json(data)
    history = time_history(out)
    columns, source = history
    kept = write_time_history(out, columns) \
        if columns is not None and source != TIME_HISTORY_FILE else None
    drawn, problems = figures(out, results, thickness, history, rerun_command(data)) \
        if draw_figures else ([], [])
    write_results(out, results)
    atomic_write(out / "README.md", readme(data, results, drawn, problems))
    return {"readme": out / "README.md", "results": out / "results.json",
            "figures": [out / name for _, name in drawn], "problems": problems,
            "time_history": kept, "claims": claims(results, data["states"])}
