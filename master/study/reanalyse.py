"""``aefmu study --reanalyse``: the summaries of a study folder recomputed from the recorded
histories with the current post-processing (nothing is simulated): every case folder with
a summary and a history, and every LCO run of the convergence studies, whose table is
then rebuilt from its cached rows. The report is then the command's to rewrite
(:mod:`master.cli.study`).
"""

from __future__ import annotations

import sys
from pathlib import Path

from master.experiments.folder import RunFolder


def reanalyse_study(out: Path, stream=None) -> tuple[list[str], int]:
    """Re-analyse ``out``'s finished cases (:func:`master.experiments.ramp.reanalyse`) and
    convergence LCO runs; returns (the cases' names, the number of convergence runs). One
    line per case and a total go to ``stream`` (stderr by default)."""
    from master.experiments.ramp import reanalyse
    from master.study import sensitivity

    stream = stream if stream is not None else sys.stderr
    out = Path(out)
    done = []
    for path in sorted((out / "cases").glob("*")) if (out / "cases").is_dir() else []:
        folder = RunFolder(path)
        if folder.has_summary() and folder.has_history():
            reanalyse(path)
            done.append(path.name)
            print(f"study: re-analysed {path.name}", file=stream)
    n = sensitivity.reanalyse(out)
    if n:
        sensitivity.refresh_table(out)
    print(f"study: {len(done)} case(s) and {n} convergence run(s) re-analysed", file=stream)
    return done, n
