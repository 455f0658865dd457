"""The ``aefmu`` command line.

    aefmu modes [--config F] [--bc fixed|springs] [--n 6] [--json]
    aefmu build [--config F] [--interface-nodes CSV] [--out DIR]

Errors in the input exit with status 2 and a one-line message naming the problem.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np

from .config import ROOT_BCS, Config, load_config
from .errors import AefmuError
from .models import shell_model

log = logging.getLogger(__name__)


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


def _cmd_modes(args) -> int:
    config = load_config(args.config)
    bc = args.bc or config.structure.root_bc
    mesh, model = shell_model(config, root_bc=bc)
    f_hz, shapes = model.modes(args.n)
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


def _cmd_build(args) -> int:
    from .build import build_fmus

    config = load_config(args.config)
    paths = build_fmus(config, args.out, interface_nodes_csv=args.interface_nodes)
    for name, path in paths.items():
        print(f"wrote {path}")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="aefmu", description=__doc__.split("\n")[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", required=True)

    modes = sub.add_parser("modes", help="natural frequencies (Hz) of the wing")
    modes.add_argument("--config", type=Path, default=None,
                       help="wing configuration TOML (default: the paper's wing)")
    modes.add_argument("--bc", choices=ROOT_BCS, default=None,
                       help="root boundary condition (default: the config's)")
    modes.add_argument("--n", type=_positive_int, default=6, help="number of modes")
    modes.add_argument("--json", action="store_true", help="print one JSON object")
    modes.set_defaults(func=_cmd_modes)

    build = sub.add_parser("build", help="build shell_structure.fmu and vlm_aero.fmu")
    build.add_argument("--config", type=Path, default=None,
                       help="wing configuration TOML (default: the paper's wing)")
    build.add_argument("--interface-nodes", type=Path, default=None,
                       help="CSV of x, y structural node coordinates for the aero FMU")
    build.add_argument("--out", type=Path, default=Path("build"), help="output directory")
    build.set_defaults(func=_cmd_build)
    return parser


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        return args.func(args)
    except (AefmuError, ValueError) as err:
        print(f"aefmu {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
