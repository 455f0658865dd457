"""``aefmu modes``: natural frequencies (Hz) and mode shapes of the wing, with a one-word
description of each shape."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from master import inputs

log = logging.getLogger(__name__)

#: modes printed by default
DEFAULT_N = 6


def add_parser(subparsers, parents=()) -> None:
    """Register ``aefmu modes``."""
    from master.config import ROOT_BCS

    modes = subparsers.add_parser(
        "modes", parents=list(parents), help="natural frequencies (Hz) of the wing",
        description="Natural frequencies (Hz) and mode shapes of the wing, with a one-word "
                    "description of each shape.")
    modes.add_argument("--config", type=Path, default=None,
                       help="wing configuration TOML (default: the paper's wing)")
    modes.add_argument("--bc", choices=ROOT_BCS, default=None,
                       help="root boundary condition (default: the config's)")
    modes.add_argument("--n", type=inputs.positive_int, default=DEFAULT_N,
                       help=f"number of modes (default: {DEFAULT_N})")
    modes.add_argument("--json", action="store_true", help="print one JSON object")
    modes.set_defaults(func=cmd_modes)


def cmd_modes(args) -> int:
    from fmus.shell_structure.mesh import SLOW_NODES, delta_wing_size, memory_estimate

    from master.flutter.shapes import describe_mode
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
