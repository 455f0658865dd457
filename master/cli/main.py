"""The aefmu command line.

    aefmu [-v] [--version] <command> [-v] [options]
    aefmu modes [--config F] [--bc fixed|springs] [--n 6] [--json]
    aefmu build [--config F] [--interface-nodes CSV] [--out DIR]

Errors in the input exit with status 2 and one line on stderr, ``aefmu <command>: error:
<option> <value>: <rule>``, before anything is built or written; -v (INFO) or -vv (DEBUG)
logs progress to stderr, before or after the command name.

This module holds the parser, the dispatch and the error handling; each command is a
module of this package. Adding a command: write a module with ``add_parser(subparsers,
parents)`` that calls ``subparsers.add_parser(name, parents=parents, ...)`` and
``set_defaults(func=...)`` (the function takes the parsed arguments and returns the exit
status; its input checks raise the owners' errors, named by option with
:func:`master.cli.arguments.options_named`), then add one line ``"module:add_parser"`` to
:data:`SUBCOMMANDS`. Every parser is a :class:`master.cli.arguments.Parser`.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import sys
from pathlib import Path


from master.cli import arguments
from master.errors import AefmuError

log = logging.getLogger(__name__)

#: "module:function" of every subcommand's add_parser(subparsers, parents); one line each
SUBCOMMANDS = (
    "master.cli.modes:add_parser",
    "master.cli.build:add_parser",
    "master.cli.run:add_parser",
    "master.cli.ramp:add_parser",
    "master.cli.flutter:add_parser",
    "master.cli.study:add_parser",
)


def version() -> str:
    """The installed distribution's version, else the source tree's pyproject.toml."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    if pyproject.is_file():                     # running from a source tree: trust it
        import tomllib
        try:
            return str(tomllib.loads(pyproject.read_text("utf-8"))["project"]["version"])
        except (OSError, ValueError, KeyError):
            pass
    try:
        return dist_version("aefmu")
    except PackageNotFoundError:
        return "unknown"


# ----------------------------------------------------------------------------- modes


# ----------------------------------------------------------------------------- parser


def _verbose_parent(dest: str) -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="count", default=0, dest=dest,
                        help="log progress to stderr (-v INFO, -vv DEBUG)")
    return common


class _Parser(arguments.Parser):
    """The top-level parser: ``verbose`` is the count of -v before and after the command
    (argparse parses the command's options into a namespace of their own)."""

    def parse_known_args(self, args=None, namespace=None):
        namespace, rest = super().parse_known_args(args, namespace)
        namespace.verbose += vars(namespace).pop(_VERBOSE_AFTER, 0)
        return namespace, rest

    def parse_args(self, args=None, namespace=None):
        namespace, rest = self.parse_known_args(args, namespace)
        if rest:                  # the command's own options are the ones misspelt
            self.exit(2, f"{self.prog} {namespace.command}: error: unrecognized "
                         f"arguments: {' '.join(rest)}\n")
        return namespace


_VERBOSE_AFTER = "verbose_after_command"


def parser() -> argparse.ArgumentParser:
    """The aefmu argument parser with every registered subcommand."""
    top = _Parser(prog="aefmu", parents=[_verbose_parent("verbose")],
                  description=__doc__.split("\n")[0].rstrip("."))
    top.add_argument("--version", action="version", version=f"aefmu {version()}")
    subparsers = top.add_subparsers(dest="command", required=True, metavar="<command>",
                                    parser_class=arguments.Parser)
    parents = [_verbose_parent(_VERBOSE_AFTER)]
    for entry in SUBCOMMANDS:
        module, function = entry.split(":")
        getattr(importlib.import_module(module), function)(subparsers, parents)
    return top


@contextlib.contextmanager
def _stderr_logging(verbosity: int):
    """Log records of the level chosen by ``verbosity`` (0 WARNING, 1 INFO, 2+ DEBUG) to
    the current stderr for the duration of one command."""
    level = (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbosity, 2)]
    root = logging.getLogger()
    handler = logging.StreamHandler(sys.stderr)
    handler.setLevel(level)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    old_level = root.level
    root.addHandler(handler)
    root.setLevel(min(level, old_level) if old_level else level)
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)


def main(argv: list[str] | None = None) -> int:
    """Run ``aefmu argv``; returns the exit status (0, 1 for a failed system call, 2 for
    bad input, 130 interrupted). A usage error exits (SystemExit 2) with one line."""
    args = parser().parse_args(argv)
    with _stderr_logging(args.verbose):
        try:
            return args.func(args)
        except (AefmuError, ValueError) as err:
            message = arguments.name_the_path_option(_one_line(err), args)
            print(f"aefmu {args.command}: error: {message}", file=sys.stderr)
            return 2
        except OSError as err:
            message = arguments.name_the_path_option(_one_line(err), args)
            print(f"aefmu {args.command}: error: {message}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print(f"aefmu {args.command}: interrupted", file=sys.stderr)
            return 130


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())


if __name__ == "__main__":
    sys.exit(main())
