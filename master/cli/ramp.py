"""``aefmu ramp``: the speed-ramp experiment, flutter onset and LCO (see
:mod:`master.cli.coupled` for the options it shares with ``aefmu run``); also the resume
of an interrupted ramp and the re-analysis of a finished one."""

from __future__ import annotations

import dataclasses

from pathlib import Path

from master.cli import arguments, coupled
from master.cli.arguments import default, fmt
from master.config import config_from_dict, load_config
from master.experiments.case import Case
from master.experiments.ramp import (Progress, Ramp, RampOptions, load_run_options,
                                     saved_options, saved_settings)
from master import inputs

#: the command line's speeds: around the wing's flutter onset at 0 deg
DEFAULT_SPEEDS = "20:24:2"


def add_parser(subparsers, parents=()) -> None:
    """Register ``aefmu ramp``."""
    ramp = subparsers.add_parser("ramp", parents=list(parents),
                                 help="speed-ramp experiment: flutter onset and LCO")
    coupled.add_common(ramp, "ramp")
    dwell, min_dwell = default(RampOptions, "dwell"), default(RampOptions, "min_dwell")
    zeta, transition = default(RampOptions, "damped_zeta"), default(RampOptions, "transition_s")
    ramp.add_argument("--speeds", type=inputs.speeds, default=inputs.parse_speeds(DEFAULT_SPEEDS),
                      metavar="LIST|A:B:S",
                      help=f"speeds in m/s, increasing: 20,22,24 or start:stop:step "
                           f"(default {DEFAULT_SPEEDS}, around the wing's flutter onset at 0 deg)")
    ramp.add_argument("--dwell", type=arguments.number, default=dwell, metavar="S",
                      help=f"longest hold at one speed, s (default {fmt(dwell)})")
    ramp.add_argument("--damped-zeta", type=arguments.number_or_off, default=zeta,
                      metavar="ZETA",
                      help=f"end a hold once every mode fitted on the tip deflection has at "
                           f"least this damping ratio and the motion decays (default "
                           f"{fmt(zeta)}; 0: hold until it decays below the floor or the "
                           f"dwell ends)")
    ramp.add_argument("--transition", type=arguments.number, default=transition, metavar="S",
                      help=f"duration of each speed change, along a smooth profile, s "
                           f"(default {fmt(transition)}; 0: a step, which at alpha != 0 sets "
                           f"the plate's undamped ~300 Hz modes ringing); less than the "
                           f"{fmt(min_dwell)} s before a hold's first verdict")
    ramp.add_argument("--down", action="store_true",
                      help="after the highest speed, ramp back down the same speeds")
    ramp.add_argument("--resume", type=Path, default=None, metavar="DIR",
                      help="continue an interrupted ramp from its output folder")
    ramp.add_argument("--reanalyse", type=Path, default=None, metavar="DIR",
                      help="recompute a ramp folder's summary from its recorded history "
                           "with the current post-processing (nothing is simulated)")
    ramp.set_defaults(func=cmd_ramp)


def options_from(args) -> RampOptions:
    """The ramp's options; a dwell too short for a hold's verdicts is refused with the
    minimum (RampOptions.shortest_hold), never shortened to fit."""
    with arguments.options_named(args, coupled.FIELD_OPTIONS):
        options = RampOptions(speeds=args.speeds, down=args.down, dwell=args.dwell,
                              disturbance_pa=args.disturbance, damped_zeta=args.damped_zeta,
                              transition_s=args.transition, vtu=args.vtu)
        if options.shortest_hold() > options.min_dwell + 1e-9:
            # a longer speed change: the first verdict waits for a record as long as ever
            options = dataclasses.replace(options, min_dwell=options.shortest_hold())
        return options


def cmd_ramp(args) -> int:
    if args.reanalyse is not None:
        from master.experiments.ramp import reanalyse
        with arguments.naming("--reanalyse", args.reanalyse):
            summary = reanalyse(args.reanalyse)
        summary["out"] = str(args.reanalyse)
        return coupled.report(summary, args, "ramp (re-analysed)")
    if args.resume is not None:
        with arguments.naming("--resume", args.resume):
            saved = load_run_options(args.resume)
        config = config_from_dict(saved["config"], f"{args.resume}/run.json")
        case = Case(**saved["case"])
        ramp = Ramp(config, case, saved_options(saved), saved_settings(saved),
                    args.resume, progress=Progress(),
                    start_equilibrium=saved["start_equilibrium"])
        return coupled.report(ramp.run(resume=True), args, "ramp")
    case, settings, options = coupled.case_from(args), coupled.settings_from(args), \
        options_from(args)
    config = load_config(args.config)
    out = coupled.out_path(args, "ramp")
    with arguments.options_named(args, coupled.FIELD_OPTIONS):
        ramp = Ramp(config, case, options, settings, out,
                    progress=Progress(total_sim_s=args.dwell * len(options.schedule())),
                    start_equilibrium=args.start == "static")
    coupled.create(out)
    return coupled.report(ramp.run(), args, "ramp")
