"""The argparse glue of master/cli/arguments.py: one-line errors, negative values, the
owners' defaults and errors named by option."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from master.cli import arguments
from master.errors import ConfigError


def _parser():
    parser = arguments.Parser(prog="aefmu try")
    parser.add_argument("--tol", type=arguments.number, default=1e-6)
    parser.add_argument("--n", type=arguments.integer, default=3)
    parser.add_argument("--zeta", type=arguments.number_or_off, default=0.005)
    parser.add_argument("--kind", choices=("a", "b"), default="a")
    parser.add_argument("--config", type=Path, default=None)
    return parser


@pytest.mark.parametrize("argv, line", [
    (["--tol", "abc"], "aefmu try: error: --tol abc: not a number"),
    (["--n", "2.5"], "aefmu try: error: --n 2.5: not an integer"),
    (["--kind", "c"], "aefmu try: error: --kind c: must be one of a, b"),
    (["--kind", ""], "aefmu try: error: --kind '': must be one of a, b"),
    (["--tol"], "aefmu try: error: --tol: expected one argument"),
    (["--frob"], "aefmu try: error: unrecognized arguments: --frob"),
])
def test_errors_are_one_line(capsys, argv, line):
    with pytest.raises(SystemExit) as info:
        _parser().parse_args(argv)
    assert info.value.code == 2
    assert capsys.readouterr().err.splitlines() == [line]


@pytest.mark.parametrize("text, value", [("-1e-4", -1e-4), ("-.5", -0.5), ("-3", -3.0),
                                         ("-inf", float("-inf"))])
def test_negative_numbers_are_values(text, value):
    assert _parser().parse_args(["--tol", text]).tol == value


def test_typed_values_are_kept_as_typed():
    args = _parser().parse_args(["--tol", "-1e-4", "--n", "07"])
    assert getattr(args, arguments.TYPED) == {"--tol": ("tol", "-1e-4"), "--n": ("n", "07")}


def test_zero_switches_off():
    assert _parser().parse_args(["--zeta", "0"]).zeta is None
    assert _parser().parse_args(["--zeta", "0.01"]).zeta == 0.01


@dataclasses.dataclass(frozen=True)
class _Owner:
    """Stands for CouplingSettings after its rename of max_iterations."""

    max_subiterations: int = 25
    speeds: tuple = dataclasses.field(default_factory=lambda: (20.0, 22.0))

    def __post_init__(self):
        if self.max_subiterations < 1:
            raise ConfigError(f"max_subiterations = {self.max_subiterations!r}: must be an "
                              f"integer >= 1")


def test_defaults_are_read_from_the_owner():
    assert arguments.default(_Owner, "max_subiterations") == 25
    assert arguments.default(_Owner, "speeds") == (20.0, 22.0)
    with pytest.raises(KeyError):
        arguments.default(_Owner, "tol")


def test_owner_errors_are_named_by_option_with_the_value_as_typed():
    parser = arguments.Parser(prog="aefmu try")
    parser.add_argument("--max-subiterations", type=arguments.integer)
    args = parser.parse_args(["--max-subiterations", "-0"])
    table = {"max_subiterations": arguments.FieldOption("--max-subiterations"),
             "max_iterations": arguments.FieldOption("--max-subiterations")}
    with pytest.raises(ConfigError) as info:
        with arguments.options_named(args, table):
            _Owner(max_subiterations=args.max_subiterations)
    assert str(info.value) == "--max-subiterations -0: must be an integer >= 1"
    with pytest.raises(ConfigError, match=r"^other = 1: left alone$"):
        with arguments.options_named(args, table):
            raise ConfigError("other = 1: left alone")


def test_path_options_are_named_where_the_message_does_not():
    args = _parser().parse_args(["--config", "nowhere.toml"])
    assert arguments.name_the_path_option(
        "cannot read configuration nowhere.toml: No such file", args) == \
        "--config nowhere.toml: cannot read configuration nowhere.toml: No such file"
    # about the file's content: the file, the field and the range say it already
    assert arguments.name_the_path_option("nowhere.toml: [aero] dt = 0: must lie in", args) \
        == "nowhere.toml: [aero] dt = 0: must lie in"
