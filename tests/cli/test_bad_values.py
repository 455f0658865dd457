"""Every option of every command, given a bad value, is refused with one line.

The line, on stderr, names the option as the user types it, the value and the allowed
range; the exit status is 2; nothing is written (no ``--out`` folder) and nothing is built
(the FMU cache stays empty). The options are read from the parsers themselves, so an
option added without a case here fails :func:`test_every_option_has_a_case`.

Before: 10-12 lines of usage first; ``aefmu run --tol -1e-4`` said only "expected one
argument"; ``aefmu run --max-subiterations 0 --out /tmp/x`` named the internal
``max_iterations`` and left an empty ``/tmp/x`` behind.
"""

from __future__ import annotations

import argparse

import pytest

from master.cli import main as cli

COMMANDS = ("build", "modes", "run", "ramp", "flutter", "study")

# placeholders filled in per test: {missing} a file that does not exist, {file} a file
# that is not a folder, {empty} an empty folder. (A file that can be read but holds a bad
# field or line is named by its path, field or line and range: tests/test_config.py,
# tests/fmi/test_build.py.)
MISSING, FILE, EMPTY = "{missing}", "{file}", "{empty}"

#: what the shared options of ``run`` and ``ramp`` refuse: (value, words of the rule)
_COUPLED = {
    "--config": [(MISSING, "cannot read configuration")],
    "--alpha": [("20", "must lie in [-15, 15]"), ("-16", "must lie in [-15, 15]"),
                ("x", "not a number")],
    "--bc": [("hinged", "must be one of fixed, springs")],
    "--theory": [("kirchhoff", "must be one of corotational, von_karman, linear")],
    "--tol": [("-1e-4", "(0, 1)"), ("1", "(0, 1)"), ("abc", "not a number")],
    "--method": [("newton", "must be one of iqn-ils, aitken, constant, explicit")],
    "--criterion": [("energy", "must be one of change, residual")],
    "--predictor": [("taylor4", "must be one of taylor2, taylor3, newmark")],
    "--max-subiterations": [("0", ">= 1"), ("-3", ">= 1"), ("2.5", "not an integer")],
    "--start": [("cold", "must be one of static, rest")],
    "--disturbance": [("-1", ">= 0"), ("nan", ">= 0")],
    "--out": [(FILE, "not a folder")],
    "--rho-infinity": [("1.5", "must lie in [0, 1]"), ("-0.1", "must lie in [0, 1]"),
                       ("nan", "must lie in [0, 1]"), ("x", "not a number")],
    "--amplitude-decay": [("0.6", "must lie in [0, 0.5]"), ("-0.01", "must lie in [0, 0.5]")],
}
#: the integrator's options, shared by every command that runs the structure in time
_INTEGRATOR = {option: _COUPLED[option] for option in ("--rho-infinity", "--amplitude-decay")}

#: (command, option) -> [(bad value, words the line must hold: the rule, or None where the
#: words are the owner's to choose)]
CASES = {
    ("build", "--config"): [(MISSING, "cannot read configuration")],
    ("build", "--interface-nodes"): [(MISSING, "cannot read interface nodes"),
                                     (EMPTY, "cannot read interface nodes")],
    ("build", "--out"): [(FILE, "not a folder")],
    ("modes", "--config"): [(MISSING, "cannot read configuration")],
    ("modes", "--bc"): [("hinged", "must be one of fixed, springs")],
    ("modes", "--n"): [("0", ">= 1"), ("x", "not an integer")],
    **{("run", option): cases for option, cases in _COUPLED.items()},
    ("run", "--U"): [("0", "not a positive finite speed"),
                     ("-25", "not a positive finite speed")],
    ("run", "--time"): [("0", "> 0"), ("-1", "> 0")],
    **{("ramp", option): cases for option, cases in _COUPLED.items()},
    ("ramp", "--speeds"): [("24,20", "must increase strictly"),
                           ("-5,20", "not a positive finite speed"),
                           ("20:10:1", "stop must be a number not below start")],
    ("ramp", "--dwell"): [("0", "> 0"), ("-1", "> 0")],
    ("ramp", "--damped-zeta"): [("0.3", "must lie in (0, 0.2), or be 0 (off)"),
                                ("-0.1", "must lie in (0, 0.2), or be 0 (off)")],
    ("ramp", "--transition"): [("-0.01", "must be a number in [0, "),
                               ("0.3", "must be a number in [0, ")],
    ("ramp", "--resume"): [(EMPTY, "not a ramp output folder")],
    ("ramp", "--resume-from"): [(EMPTY, "not a checkpoint of a ramp output folder")],
    ("ramp", "--reanalyse"): [(EMPTY, "not a ramp output folder")],
    # the flutter and study options as they are today (master/cli/flutter.py, study.py)
    ("flutter", "--alpha"): [("20", "must lie in [-15, 15]")],
    ("flutter", "--bc"): [("hinged", "must be one of fixed, springs")],
    ("flutter", "--theory"): [("kirchhoff", "must be one of")],
    ("flutter", "--speeds"): [("20,10", "must increase strictly")],
    ("flutter", "--modes"): [("0", ">= 1")],
    ("flutter", "--config"): [(MISSING, "cannot read configuration")],
    ("flutter", "--out"): [(FILE, None)],
    **{("flutter", option): cases for option, cases in _INTEGRATOR.items()},
    **{("study", option): cases for option, cases in _INTEGRATOR.items()},
    ("study", "--cases"): [("no-such-case", "no such case")],
    ("study", "--workers"): [("0", ">= 1")],
    ("study", "--scheduler"): [("tcp://127.0.0.1:1", "cannot reach a Dask scheduler")],
    ("study", "--out"): [(FILE, None)],
    ("study", "--config"): [(MISSING, "cannot read configuration")],
    ("study", "--n-speeds"): [("1", ">= 2")],
    ("study", "--dwell"): [("0", "> 0")],
    ("study", "--tol"): [("1", "(0, 1)")],
    ("study", "--aero-dt"): [("0", "> 0"), ("-1e-4", "> 0"), ("x", "not a number")],
    ("study", "--structure-dt"): [("0", "> 0"), ("nan", "> 0")],
    ("study", "--dt-study"): [("quartered", "must be one of centred, refined, off")],
    ("study", "--flutter-speeds"): [("10:5:1", "stop must be a number not below start")],
    ("study", "--modes"): [("0", ">= 1")],
    ("study", "--convergence"): [("no_such_study", "valid names")],
}


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(actions[0].choices)


def _options_with_values() -> set[tuple[str, str]]:
    """(command, option) of every option of every command that takes a value."""
    found = set()
    for command, sub in _subparsers(cli.parser()).items():
        for action in sub._actions:
            if action.option_strings and action.nargs != 0:
                found.add((command, max(action.option_strings, key=len)))
    return found


def test_every_option_has_a_case():
    found = _options_with_values()
    assert {command for command, _ in found} >= set(COMMANDS)
    assert sorted(found - set(CASES)) == [], "options without a bad-value case"
    assert sorted(set(CASES) - found) == [], "cases of options that do not exist"


def _params():
    return [pytest.param(command, option, value, words, id=f"{command} {option} {value}")
            for (command, option), cases in sorted(CASES.items()) for value, words in cases]


@pytest.mark.parametrize("command, option, value, words", _params())
def test_bad_value_is_one_line_naming_option_value_and_range(
        tmp_path, monkeypatch, capsys, command, option, value, words):
    cache = tmp_path / "cache"
    monkeypatch.setenv("AEFMU_CACHE", str(cache))
    monkeypatch.chdir(tmp_path)                       # a default results/ would land here
    places = {MISSING: tmp_path / "missing.toml", FILE: tmp_path / "a-file",
              EMPTY: tmp_path / "empty"}
    places[FILE].write_text("not a folder\n")
    places[EMPTY].mkdir()
    value = str(places.get(value, value))
    has_out = (command, "--out") in CASES
    out = tmp_path / "x"
    argv = [command, option, value]
    if has_out and option != "--out":
        argv += ["--out", str(out)]
    before = sorted(p.name for p in tmp_path.iterdir())
    try:
        status = cli.main(argv)
    except SystemExit as exit_info:
        status = exit_info.code
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert status == 2, lines
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith(f"aefmu {command}: error: "), line
    assert option in line and value in line, line
    assert words is None or words in line, line
    assert "usage:" not in line and "max_iterations" not in line
    assert captured.out == ""
    assert not out.exists()                            # nothing written
    assert not cache.exists() or not any(cache.iterdir())   # nothing built
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize("argv, line", [
    (["run", "--tol", "-1e-4"], "aefmu run: error: --tol -1e-4: must be a number in (0, 1)"),
    (["run", "--max-subiterations", "0", "--out", "{tmp}/x"],
     "aefmu run: error: --max-subiterations 0: must be an integer >= 1"),
    (["ramp", "--damped-zeta", "0.3"],
     "aefmu ramp: error: --damped-zeta 0.3: must lie in (0, 0.2), or be 0 (off)"),
    (["run", "--bc", "hinged"], "aefmu run: error: --bc hinged: must be one of fixed, springs"),
    (["ramp", "--frobnicate", "3"], "aefmu ramp: error: unrecognized arguments: --frobnicate 3"),
    (["run", "--tol"], "aefmu run: error: --tol: expected one argument"),
])
def test_the_lines_the_readme_quotes(tmp_path, capsys, argv, line):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    try:
        status = cli.main(argv)
    except SystemExit as exit_info:
        status = exit_info.code
    assert status == 2
    assert capsys.readouterr().err.splitlines() == [line]
    assert not (tmp_path / "x").exists()


def test_negative_values_parse_where_they_are_in_range(monkeypatch):
    """``--alpha -5`` is a value, not an unknown option (before: 'expected one argument'
    for any value argparse took for an option, e.g. ``--tol -1e-4``)."""
    args = cli.parser().parse_args(["ramp", "--alpha", "-5", "--speeds", "20,22"])
    assert args.alpha == -5.0 and args.speeds == (20.0, 22.0)
    args = cli.parser().parse_args(["flutter", "--alpha", "-2.5e0"])
    assert args.alpha == -2.5


def test_defaults_are_the_owners():
    """The command line restates no default: each is read from the dataclass owning it."""
    import dataclasses

    from master.coupling.engine import CouplingSettings
    from master.experiments.case import Case
    from master.experiments.ramp import RampOptions

    subs = _subparsers(cli.parser())
    coupling, options, case = CouplingSettings(), RampOptions(), Case()
    max_sub = next(f.name for f in dataclasses.fields(CouplingSettings)
                   if f.name in ("max_subiterations", "max_iterations"))
    for command in ("run", "ramp"):
        args = subs[command].parse_args([])
        assert (args.tol, args.method, args.criterion, args.predictor) == (
            coupling.tol, coupling.method, coupling.criterion, coupling.predictor)
        assert args.max_subiterations == getattr(coupling, max_sub)
        assert args.disturbance == options.disturbance_pa
        assert (args.alpha, args.bc, args.theory) == (case.alpha_deg, case.bc, case.theory)
        help_text = " ".join(subs[command].format_help().split())
        assert f"(default {getattr(coupling, max_sub)})" in help_text
        assert f"(default {coupling.tol:g})" in help_text
    args = subs["ramp"].parse_args([])
    assert (args.dwell, args.damped_zeta, args.transition) == (
        options.dwell, options.damped_zeta, options.transition_s)
    assert f"(default {options.dwell:g})" in " ".join(subs["ramp"].format_help().split())
