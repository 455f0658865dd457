"""The aefmu command line.

    aefmu [-v] [--version] <command> [-v] [options]
    aefmu modes [--config F] [--bc fixed|springs] [--n 6] [--json]
    aefmu build [--config F] [--interface-nodes CSV] [--out DIR]

Errors in the input exit with status 2 and a one-line message naming the problem; -v
(INFO) or -vv (DEBUG) logs progress to stderr, before or after the command name.

Adding a command: write a module with ``add_parser(subparsers, parents)`` that calls
``subparsers.add_parser(name, parents=parents, ...)`` and ``set_defaults(func=...)`` (the
function takes the parsed arguments and returns the exit status), then add one line
``"module:add_parser"`` to :data:`SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

from master import inputs as arguments
from master.errors import AefmuError

log = logging.getLogger(__name__)

#: "module:function" of every subcommand's add_parser(subparsers, parents); one line each
SUBCOMMANDS = (
    "master.cli.main:add_modes_parser",
    "master.fmi.build:add_parser",
    "master.cli.commands:add_parsers",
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


def describe_mode(shape: np.ndarray) -> str:
    """One word for a mode shape (n_nodes, 6).

    ``in-plane`` where in-plane translation dominates; otherwise by the slope energy:
    ``bending`` where the spanwise slope (rx = dw/dy) holds over twice the chordwise one
    (ry = -dw/dx), ``torsion`` where the chordwise slope holds over twice the spanwise
    one, ``mixed`` between.
    """
    translation = np.sum(shape[:, :3] ** 2)
    if np.sum(shape[:, :2] ** 2) > 0.5 * translation:
        return "in-plane"
    spanwise, chordwise = np.sum(shape[:, 3] ** 2), np.sum(shape[:, 4] ** 2)
    if spanwise > 2 * chordwise:
        return "bending"
    if chordwise > 2 * spanwise:
        return "torsion"
    return "mixed"


def add_modes_parser(subparsers, parents) -> None:
    """Register ``aefmu modes``."""
    from master.config import ROOT_BCS

    modes = subparsers.add_parser(
        "modes", parents=parents, help="natural frequencies (Hz) of the wing",
        description="Natural frequencies (Hz) and mode shapes of the wing, with a one-word "
                    "description of each shape.")
    modes.add_argument("--config", type=Path, default=None,
                       help="wing configuration TOML (default: the paper's wing)")
    modes.add_argument("--bc", choices=ROOT_BCS, default=None,
                       help="root boundary condition (default: the config's)")
    modes.add_argument("--n", type=arguments.positive_int, default=6,
                       help="number of modes (default: 6)")
    modes.add_argument("--json", action="store_true", help="print one JSON object")
    modes.set_defaults(func=_cmd_modes)


def _cmd_modes(args) -> int:
    from fmus.shell_structure.mesh import SLOW_NODES, delta_wing_size, memory_estimate

    from master.config import load_config
    from master.models import shell_model

    config = load_config(args.config)
    bc = args.bc or config.structure.root_bc
    n_nodes, n_elements = delta_wing_size(config.structure.n_chord_elements)
    log.info("wing mesh: %d nodes, %d elements, %d dofs (about %.2f GB)", n_nodes,
             n_elements, 6 * n_nodes, memory_estimate(n_nodes) / 1e9)
    if n_nodes > SLOW_NODES:
        log.warning("%d nodes: the modes take tens of seconds (measured: 16 s at 5151 "
                    "nodes, 40 s at 11476 on 2 cores)", n_nodes)
    t0 = time.perf_counter()
    mesh, model = shell_model(config, root_bc=bc)
    log.info("model assembled in %.2f s (%s theory, root bc %r); solving for %d modes",
             time.perf_counter() - t0, model.theory, bc, args.n)
    t0 = time.perf_counter()
    f_hz, shapes = model.modes(args.n)
    log.info("eigen-solution in %.2f s", time.perf_counter() - t0)
    words = [describe_mode(s) for s in shapes]
    if args.json:
        print(json.dumps({"frequencies_hz": [float(f) for f in f_hz],
                          "n_nodes": int(mesh.n_nodes), "n_elements": int(mesh.n_elements),
                          "bc": bc, "theory": model.theory, "descriptions": words}))
        return 0
    print(f"delta wing, {mesh.n_nodes} nodes, {mesh.n_elements} elements, root bc '{bc}', "
          f"{model.theory}")
    print(f"{'mode':>4}  {'frequency (Hz)':>14}  shape")
    for k, (f, word) in enumerate(zip(f_hz, words), start=1):
        print(f"{k:>4}  {f:>14.3f}  {word}")
    return 0


# ----------------------------------------------------------------------------- parser


def _verbose_parent(dest: str) -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="count", default=0, dest=dest,
                        help="log progress to stderr (-v INFO, -vv DEBUG)")
    return common


class _Parser(argparse.ArgumentParser):
    """The top-level parser: ``verbose`` is the count of -v before and after the command
    (argparse parses the command's options into a namespace of their own)."""

    def parse_known_args(self, args=None, namespace=None):
        namespace, rest = super().parse_known_args(args, namespace)
        namespace.verbose += vars(namespace).pop(_VERBOSE_AFTER, 0)
        return namespace, rest


_VERBOSE_AFTER = "verbose_after_command"


def parser() -> argparse.ArgumentParser:
    """The aefmu argument parser with every registered subcommand."""
    top = _Parser(prog="aefmu", parents=[_verbose_parent("verbose")],
                  description=__doc__.split("\n")[0].rstrip("."))
    top.add_argument("--version", action="version", version=f"aefmu {version()}")
    subparsers = top.add_subparsers(dest="command", required=True, metavar="<command>",
                                    parser_class=argparse.ArgumentParser)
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
    args = parser().parse_args(argv)
    with _stderr_logging(args.verbose):
        try:
            return args.func(args)
        except (AefmuError, ValueError) as err:
            print(f"aefmu {args.command}: error: {_one_line(err)}", file=sys.stderr)
            return 2
        except OSError as err:
            print(f"aefmu {args.command}: error: {_one_line(err)}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print(f"aefmu {args.command}: interrupted", file=sys.stderr)
            return 130


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())


if __name__ == "__main__":
    sys.exit(main())
