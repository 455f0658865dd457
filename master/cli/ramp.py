"""``aefmu ramp``: the speed-ramp experiment, flutter onset and LCO (see
:mod:`master.cli.coupled` for the options it shares with ``aefmu run``); also the resume
of an interrupted ramp and the re-analysis of a finished one.

``--resume OUT`` continues from ``OUT/checkpoint``. A missing, damaged or mixed checkpoint
is refused in one line naming the file and what is wrong (exit status 2), and nothing is
restarted in its place: the line says to rerun without ``--resume`` where there is no
checkpoint yet, and offers an older intact checkpoint where one exists, as the command
option that resumes from it (``--resume-from OUT/checkpoint.prev``)."""

from __future__ import annotations

import dataclasses

from pathlib import Path

from master.cli import arguments, coupled
from master.cli.arguments import default, fmt
from master.config import config_from_dict
from master.errors import ConfigError
from master.experiments.case import Case
from master.experiments.folder import CheckpointError, RunFolder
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
    ramp.add_argument("--resume-from", type=Path, default=None, metavar="CHECKPOINT",
                      help="continue an interrupted ramp from one checkpoint folder of its "
                           "output folder, e.g. OUT/checkpoint.prev (the one before the "
                           "last, which --resume offers when the last is damaged)")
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
    if args.resume is not None or args.resume_from is not None:
        return resume(args)
    return coupled.run_new(args, "ramp", options_from, coupled.FIELD_OPTIONS,
                           lambda options: args.dwell * len(options.schedule()))


def resume(args) -> int:
    """``--resume OUT`` or ``--resume-from OUT/<checkpoint>``: the rest of the schedule
    from the checkpoint, or one line saying why not and what to do instead."""
    option, value = (("--resume-from", args.resume_from) if args.resume_from is not None
                     else ("--resume", args.resume))
    out = args.resume if args.resume is not None else args.resume_from.parent
    if (given := arguments.integrator_option(args)) is not None:
        raise ConfigError(f"{given[0]} {arguments.fmt(given[1])}: a resumed ramp goes on with "
                          f"the time integrator of its run.json; rerun without {given[0]}, "
                          f"or start a new ramp")
    if args.resume is not None and args.resume_from is not None and \
            args.resume_from.resolve().parent != args.resume.resolve():
        raise ConfigError(f"--resume-from {args.resume_from}: not a checkpoint folder of "
                          f"--resume {args.resume}")
    if args.resume is None and not RunFolder(out).is_run():
        raise ConfigError(f"--resume-from {value}: not a checkpoint of a ramp output folder "
                          f"({out}: no run.json); cannot resume")
    with arguments.naming(option, value):
        saved = load_run_options(out)
    config = config_from_dict(saved["config"], f"{out}/run.json")
    case = Case(**saved["case"])
    ramp = Ramp(config, case, saved_options(saved), saved_settings(saved), out,
                progress=Progress(), start_equilibrium=saved["start_equilibrium"])
    try:
        summary = ramp.run(resume=True, checkpoint=args.resume_from)
    except CheckpointError as err:
        raise ConfigError(f"{option} {refused(err)}") from None
    return coupled.report(summary, args, "ramp")


def refused(err: CheckpointError) -> str:
    """The one line of a refused checkpoint, with what the user can do instead."""
    message = " ".join(str(err).split())
    if err.older is not None:
        return f"{message}: to resume from it, use --resume-from {err.older}"
    return f"{message}; rerun the ramp without --resume to start it afresh"
