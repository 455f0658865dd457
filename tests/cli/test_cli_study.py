"""``aefmu study`` (master/cli/study.py): its arguments, refused before anything runs, and
the report it writes."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import pytest
from study_fakes import full_study  # noqa: F401  (a fixture)

from master.cli import study as cli_study
from master.study.grid import StudyError


def _parser():
    parser = argparse.ArgumentParser(prog="aefmu")
    sub = parser.add_subparsers(dest="command", required=True)
    cli_study.add_parser(sub)
    return parser


def test_cli_refuses_bad_input_before_running(tmp_path, capsys):
    parser = _parser()
    with pytest.raises(SystemExit):
        parser.parse_args(["study", "--workers", "0"])
    assert "must be an integer >= 1" in capsys.readouterr().err
    args = parser.parse_args(["study", "--cases", "nope", "--out", str(tmp_path / "o")])
    with pytest.raises(StudyError, match="no such case"):
        args.func(args)
    assert not (tmp_path / "o").exists()
    for bad in ("10:5:1", "10:40:0", "a:b:c", "20,10", "-5,10"):
        with pytest.raises(SystemExit):
            parser.parse_args(["study", "--flutter-speeds", bad])
    assert parser.parse_args(["study", "--flutter-speeds", "15:45:2.5"]).flutter_speeds == \
        "15:45:2.5"
    args = parser.parse_args(["study", "--list"])
    assert args.func(args) == 0
    assert "von_karman-fixed-a4" in capsys.readouterr().out
    args = parser.parse_args(["study"])
    assert args.out == Path("docs/study") and args.workers is None


def test_cli_report_only_rewrites_the_report(full_study, tmp_path, capsys):  # noqa: F811
    out = tmp_path / "copy"
    shutil.copytree(full_study[0], out)
    (out / "README.md").unlink()
    (out / "results.json").unlink()
    args = _parser().parse_args(["study", "--report-only", "--out", str(out)])
    assert args.func(args) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out / 'README.md'}"
    assert json.loads((out / "results.json").read_text()) == \
        json.loads((full_study[0] / "results.json").read_text())


def test_cli_checks_the_tolerance_and_the_speed_count_before_running(tmp_path):
    from master.errors import ConfigError
    parser = _parser()
    for option, value, error in (("tol", 2.0, ConfigError), ("n_speeds", 1, StudyError)):
        args = parser.parse_args(["study", "--out", str(tmp_path / "o")])
        setattr(args, option, value)             # as built by a caller, not by argparse
        with pytest.raises(error, match=f"--{option.replace('_', '-')}"):
            args.func(args)
    assert not (tmp_path / "o").exists()


def test_cli_defaults_are_the_studys():
    from master.study import grid
    args = _parser().parse_args(["study"])
    assert (args.dwell, args.tol, args.n_speeds, args.modes) == (
        grid.DWELL, grid.TOL, grid.N_SPEEDS, grid.case_default("modes"))


def test_cli_convergence_runs_the_studies_then_the_report(full_study, tmp_path, capsys,  # noqa: F811
                                                          monkeypatch):
    from master.study import sensitivity
    out = tmp_path / "copy"
    shutil.copytree(full_study[0], out)
    (out / "README.md").unlink()
    calls = []
    monkeypatch.setattr(sensitivity, "run", lambda where, names: calls.append((where, names)))
    parser = _parser()
    args = parser.parse_args(["study", "--convergence", "vlm_mesh", "--out", str(out)])
    assert args.func(args) == 0
    assert calls == [(out, ["vlm_mesh"])]
    assert capsys.readouterr().out.strip() == f"wrote {out / 'README.md'}"
    assert (out / "README.md").is_file()
    args = parser.parse_args(["study", "--convergence", "nope", "--out", str(out)])
    with pytest.raises(StudyError, match="--convergence nope: no such study"):
        args.func(args)
    assert calls == [(out, ["vlm_mesh"])]


def test_cli_reanalyse_rewrites_the_report(full_study, tmp_path, capsys,  # noqa: F811
                                           monkeypatch):
    from master.experiments import ramp
    out = tmp_path / "copy"
    shutil.copytree(full_study[0], out)
    (out / "README.md").unlink()
    again = []
    monkeypatch.setattr(ramp, "reanalyse", lambda folder: again.append(folder.name))
    args = _parser().parse_args(["study", "--reanalyse", "--out", str(out)])
    assert args.func(args) == 0
    # the stand-in ramps record a history for the time-history case only
    assert again == ["corotational-fixed-a4"]
    captured = capsys.readouterr()
    assert captured.out.strip() == f"wrote {out / 'README.md'}"
    assert "study: 1 case(s) and 0 convergence run(s) re-analysed" in captured.err


def test_cli_steps_and_time_step_study_reach_every_case(tmp_path, monkeypatch):
    """``--aero-dt``, ``--structure-dt`` and ``--dt-study`` set the CaseSpec fields of every
    case (the default: the configuration's steps, the centred time-step study)."""
    from master.study import grid

    seen = {}

    def capture(cases, out, **kw):
        seen["cases"] = cases
        raise SystemExit(0)

    monkeypatch.setattr(cli_study, "study_and_report", capture)
    parser = _parser()
    args = parser.parse_args(["study", "--cases", "corotational-fixed-a0", "--aero-dt",
                              "2.5e-4", "--structure-dt", "2.5e-4", "--dt-study", "off",
                              "--workers", "1", "--out", str(tmp_path / "o")])
    with pytest.raises(SystemExit):
        args.func(args)
    spec = seen["cases"][0]
    assert (spec.aero_dt, spec.structure_dt, spec.dt_study) == (2.5e-4, 2.5e-4, None)
    args = parser.parse_args(["study", "--cases", "corotational-fixed-a0", "--workers", "1",
                              "--out", str(tmp_path / "p")])
    with pytest.raises(SystemExit):
        args.func(args)
    spec = seen["cases"][0]
    assert (spec.aero_dt, spec.structure_dt, spec.dt_study) == (None, None, grid.DT_STUDY)
    for bad in (["--dt-study", "quartered"], ["--aero-dt", "0"], ["--structure-dt", "-1"]):
        with pytest.raises(SystemExit):
            parser.parse_args(["study", *bad])
