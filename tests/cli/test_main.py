"""The aefmu command line as a user meets it: --version, -v everywhere, plain help text."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from master.cli import main as cli

REPO = Path(__file__).resolve().parents[2]


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert len(actions) == 1
    return dict(actions[0].choices)


def test_version_is_the_projects(capsys):
    expected = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    with pytest.raises(SystemExit) as info:
        cli.main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"aefmu {expected}"


def test_every_subcommand_takes_verbose_before_and_after():
    """Before: ``aefmu modes -v`` was a usage error (-v existed only before the command)."""
    parser = cli.parser()
    commands = _subparsers(parser)
    assert {"modes", "build"} <= set(commands)
    for name, sub in commands.items():
        assert {"-v", "--verbose"} <= set(sub._option_string_actions), name
    for name in ("modes", "build"):                 # no required arguments
        assert parser.parse_args([name]).verbose == 0
        assert parser.parse_args(["-v", name]).verbose == 1
        assert parser.parse_args([name, "-v"]).verbose == 1
        assert parser.parse_args([name, "--verbose"]).verbose == 1
        assert parser.parse_args(["-v", name, "-v"]).verbose == 2


def test_subcommands_register_with_one_line_each():
    for entry in cli.SUBCOMMANDS:
        module, function = entry.split(":")
        assert callable(getattr(__import__(module, fromlist=[function]), function))


@pytest.mark.parametrize("where", ["before", "after"])
def test_verbose_really_logs_progress(capsys, where):
    argv = ["modes", "--n", "2", "--json"]
    argv = ["-v"] + argv if where == "before" else argv + ["-v"]
    assert cli.main(argv) == 0
    captured = capsys.readouterr()
    info = [line for line in captured.err.splitlines() if line.startswith("INFO ")]
    assert any("595 nodes, 561 elements, 3570 dofs" in line for line in info)
    assert any(re.search(r"eigen-solution in \d+\.\d+ s", line) for line in info)
    assert captured.out.count("\n") == 1                 # --json: one object on stdout


def test_quiet_by_default(capsys):
    assert cli.main(["modes", "--n", "2"]) == 0
    assert capsys.readouterr().err == ""


def test_help_has_no_restructuredtext(capsys):
    """Before: the description read 'The ``aefmu`` command line.'"""
    parser = cli.parser()
    texts = [parser.format_help()] + [p.format_help() for p in _subparsers(parser).values()]
    for text in texts:
        assert "`" not in text
        assert ":func:" not in text and ":class:" not in text


def test_help_says_where_build_writes():
    text = _subparsers(cli.parser())["build"].format_help()
    assert "default: build/" in " ".join(text.split())
    assert "pip" in text


def test_console_entry_point_exit_status(tmp_path):
    """The module runs as a program: status 2 and one line on a bad config, no traceback."""
    path = tmp_path / "wing.toml"
    path.write_text("[aero]\ndt = 1e-300\n")
    env = {"PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    done = subprocess.run([sys.executable, "-m", "master.cli.main", "build", "--config", str(path),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True,
                          env=env, timeout=60, cwd=tmp_path)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().splitlines() == [
        f"aefmu build: error: {path}: [aero] dt = 1e-300: must lie in [1e-06, 0.1] s"]
