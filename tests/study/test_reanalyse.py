"""``aefmu study --reanalyse`` (master/study/reanalyse.py): which folders are re-analysed."""

from __future__ import annotations

import io

from master.study.reanalyse import reanalyse_study


def test_only_cases_with_a_summary_and_a_history_are_reanalysed(tmp_path, monkeypatch):
    from master.experiments import ramp
    from master.study import sensitivity

    again = []
    monkeypatch.setattr(ramp, "reanalyse", lambda folder: again.append(folder))
    monkeypatch.setattr(sensitivity, "reanalyse", lambda out: 0)
    stream = io.StringIO()
    assert reanalyse_study(tmp_path, stream) == ([], 0)                 # no cases/ at all
    for name, files in (("b-both", ("summary.json", "history.npz")),
                        ("a-summary-only", ("summary.json",)),
                        ("c-history-only", ("history.npz",)),
                        ("d-both", ("summary.json", "history.npz"))):
        (tmp_path / "cases" / name).mkdir(parents=True)
        for f in files:
            (tmp_path / "cases" / name / f).write_text("")
    assert reanalyse_study(tmp_path, stream) == (["b-both", "d-both"], 0)
    assert again == [tmp_path / "cases" / "b-both", tmp_path / "cases" / "d-both"]
    lines = stream.getvalue().splitlines()
    assert lines[-3:] == ["study: re-analysed b-both", "study: re-analysed d-both",
                          "study: 2 case(s) and 0 convergence run(s) re-analysed"]


def test_the_convergence_table_is_refreshed_when_a_run_was_reanalysed(tmp_path, monkeypatch):
    from master.study import sensitivity

    refreshed = []
    monkeypatch.setattr(sensitivity, "reanalyse", lambda out: 3)
    monkeypatch.setattr(sensitivity, "refresh_table", lambda out: refreshed.append(out))
    assert reanalyse_study(tmp_path, io.StringIO()) == ([], 3)
    assert refreshed == [tmp_path]
