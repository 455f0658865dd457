"""``aefmu run``: one coupled simulation at a fixed speed (see :mod:`master.cli.coupled`
for the options it shares with ``aefmu ramp``).

The run is a ramp of one speed ``--U`` held for ``--time`` s, stepped at once (no
transition) and held to the end (the shortest hold is the whole run).
"""

from __future__ import annotations

from master.cli import arguments, coupled
from master.cli.arguments import fmt
from master.experiments.ramp import RampOptions

#: the run's own defaults (no dataclass owns them): free-stream speed, m/s; simulated time, s
DEFAULT_U = 25.0
DEFAULT_TIME = 1.0


def add_parser(subparsers, parents=()) -> None:
    """Register ``aefmu run``."""
    run = subparsers.add_parser("run", parents=list(parents),
                                help="one coupled simulation at a fixed speed")
    coupled.add_common(run, "run")
    run.add_argument("--U", type=arguments.number, default=DEFAULT_U, metavar="M_S",
                     help=f"free-stream speed in m/s (default {fmt(DEFAULT_U)})")
    run.add_argument("--time", type=arguments.number, default=DEFAULT_TIME, metavar="S",
                     help=f"simulated time in s (default {fmt(DEFAULT_TIME)})")
    run.set_defaults(func=cmd_run)


def options_from(args) -> RampOptions:
    with arguments.options_named(args, coupled.RUN_FIELD_OPTIONS):
        return RampOptions(speeds=(args.U,), dwell=args.time, min_dwell=args.time,
                           transition_s=0.0, disturbance_pa=args.disturbance, vtu=args.vtu)


def cmd_run(args) -> int:
    return coupled.run_new(args, "run", options_from, coupled.RUN_FIELD_OPTIONS,
                           lambda options: args.time)
