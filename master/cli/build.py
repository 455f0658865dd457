"""``aefmu build``: build shell_structure.fmu and vlm_aero.fmu from one wing
configuration (:func:`master.fmi.build.build_fmus`)."""

from __future__ import annotations

from pathlib import Path

#: the build's folder by default
DEFAULT_OUT = Path("build")


def add_parser(subparsers, parents=()) -> None:
    """Register ``aefmu build``."""
    build = subparsers.add_parser(
        "build", parents=list(parents), help="build shell_structure.fmu and vlm_aero.fmu",
        description=f"Build shell_structure.fmu and vlm_aero.fmu from one wing "
                    f"configuration. The default folder {DEFAULT_OUT}/ is also where pip puts "
                    f"its own build artefacts; use --out to choose another.")
    build.add_argument("--config", type=Path, default=None,
                       help="wing configuration TOML (default: the paper's wing)")
    build.add_argument("--interface-nodes", type=Path, default=None,
                       help="CSV of x, y structural node coordinates for the aero FMU "
                            "(default: the shell mesh nodes)")
    build.add_argument("--out", type=Path, default=DEFAULT_OUT,
                       help=f"output folder (default: {DEFAULT_OUT}/)")
    build.set_defaults(func=cmd_build)


def cmd_build(args) -> int:
    from master.config import load_config
    from master.fmi.build import build_fmus

    config = load_config(args.config)
    paths = build_fmus(config, args.out, interface_nodes_csv=args.interface_nodes)
    for path in paths.values():
        print(f"wrote {path}")
    return 0
