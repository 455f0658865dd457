"""The report's figures (master.report.figures): the paper's layout, and the time history
drawn from the full history or its decimated copy, or said missing."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from master.report import write_report

from study_fakes import *  # noqa: F401,F403 - the full_study fixture
from study_fakes import THICKNESS, VERDICTS  # noqa: F401


def test_figures_in_the_papers_layout(full_study):
    pytest.importorskip("master.plots")
    pytest.importorskip("matplotlib")
    out, result = full_study
    names = sorted(p.name for p in result.report["figures"])
    assert result.report["problems"] == []
    assert names == sorted(["flutter_vs_alpha.png", "time_history.png"]
                           + [f"lco_a{a}.png" for a in range(5)]
                           + [f"normalised_a{a}.png" for a in (0, 2, 4)])
    for name in names:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({name})" in (out / "README.md").read_text()


def _without_full_history(full_study, tmp_path):
    """A copy of the fake study without the time-history case's history.npz (as in a
    clone: the histories are not committed)."""
    from master.study.grid import TIME_HISTORY_CASE

    out = tmp_path / "clone"
    shutil.copytree(full_study[0], out)
    (out / "cases" / TIME_HISTORY_CASE / "history.npz").unlink()
    return out


def test_the_time_history_is_drawn_from_the_decimated_file_in_a_clone(full_study, tmp_path,
                                                                       monkeypatch):
    pytest.importorskip("matplotlib")
    from master import plots
    from master.report.collect import TIME_HISTORY_FILE, read_time_history_file

    out = _without_full_history(full_study, tmp_path)
    saved = read_time_history_file(out / TIME_HISTORY_FILE)
    drawn = []
    original = plots.plot_tip_components

    def spy(path, t, *args, **kw):
        drawn.append(np.array(t))
        return original(path, t, *args, **kw)

    monkeypatch.setattr(plots, "plot_tip_components", spy)
    written = write_report(out, thickness=THICKNESS)
    assert written["problems"] == [] and out / "time_history.png" in written["figures"]
    assert written["time_history"] is None                 # the file is read, not rewritten
    [t] = drawn
    assert np.array_equal(t, saved["t"][-len(t):]) and len(t) >= len(saved["t"]) - 1
    # the same caption as from the full history
    caption = [line for line in (full_study[0] / "README.md").read_text().splitlines()
               if "(time_history.png)" in line]
    assert caption and caption[0] in written["readme"].read_text()


def test_a_missing_time_history_says_what_is_missing_and_how_to_make_it(full_study,
                                                                        tmp_path):
    from master.report.collect import TIME_HISTORY_FILE
    from master.study.grid import TIME_HISTORY_CASE

    out = _without_full_history(full_study, tmp_path)
    (out / TIME_HISTORY_FILE).unlink()
    written = write_report(out, thickness=THICKNESS)
    assert out / "time_history.png" not in written["figures"]
    [problem] = written["problems"]
    assert problem.startswith(f"time_history.png: no readable history of {TIME_HISTORY_CASE}"
                              f" reaching 21 m/s")
    assert f"`cases/{TIME_HISTORY_CASE}/history.npz`" in problem
    assert f"`{TIME_HISTORY_FILE}`" in problem
    assert f"delete `{out}/cases/{TIME_HISTORY_CASE}/`" in problem
    assert f"`aefmu study --out {out} --cases {TIME_HISTORY_CASE}`" in problem
    assert f"- figure not drawn: {problem}" in written["readme"].read_text()
