"""Command-line glue of the coupled experiments: ``aefmu run`` and ``aefmu ramp``.

Both load the two FMUs from the build cache (built on demand), couple them with
:mod:`master.coupling.engine` and write their results into ``--out`` (default
``results/<command>-<timestamp>/``). ``--json`` prints the summary as one JSON object on
stdout and nothing else there; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from master.experiments.case import Case
from master.config import ROOT_BCS, THEORIES, load_config
from master.coupling.engine import CRITERIA, METHODS, CouplingSettings
from master.errors import ConfigError
from master.coupling.predictors import PREDICTORS
from master import inputs as arguments
from master.experiments.ramp import Progress, Ramp, RampOptions, load_run_options, saved_options

DEFAULTS = {"tol": 1e-6, "method": "iqn-ils", "alpha": 0.0, "bc": "fixed",
            "theory": "corotational", "speeds": "20:24:2", "dwell": 1.0, "time": 1.0,
            "U": 25.0}


def _common(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--config", type=Path, default=None,
                        help="wing configuration TOML (default: the paper's wing)")
    parser.add_argument("--alpha", type=arguments.alpha, default=DEFAULTS["alpha"], metavar="DEG",
                        help="root angle of attack in degrees, within +-15 (default 0)")
    parser.add_argument("--bc", choices=ROOT_BCS, default=DEFAULTS["bc"],
                        help="root boundary condition (default fixed)")
    parser.add_argument("--theory", choices=THEORIES, default=DEFAULTS["theory"],
                        help="structural theory (default corotational)")
    parser.add_argument("--tol", type=arguments.tolerance, default=DEFAULTS["tol"],
                        help="relative coupling tolerance of every transferred field "
                             "(default 1e-6)")
    parser.add_argument("--method", choices=METHODS, default=DEFAULTS["method"],
                        help="interface update scheme (default iqn-ils)")
    parser.add_argument("--criterion", choices=CRITERIA, default="change",
                        help="convergence test: change between subiterations (the paper's) "
                             "or fixed-point residual (default change)")
    parser.add_argument("--predictor", choices=PREDICTORS, default="newmark",
                        help="first iterate of a step: Taylor series of order 2 (the "
                             "paper's) or 3, or Newmark-consistent u, v from an extrapolated "
                             "acceleration (default newmark)")
    parser.add_argument("--max-subiterations", type=int, default=25,
                        help="subiterations before a step is rejected and halved (default 25)")
    parser.add_argument("--start", choices=("static", "rest"), default="static",
                        help="start from the static aeroelastic equilibrium at the first "
                             "speed, or from the undeformed wing at rest (default static)")
    parser.add_argument("--disturbance", type=float, default=2.0, metavar="PA",
                        help="amplitude of the half-sine pressure pulse (10 ms) applied "
                             "once every speed is reached, Pa (default 2; 0 for none)")
    parser.add_argument("--vtu", action="store_true",
                        help="also write VTU snapshots of the structure for ParaView")
    parser.add_argument("--out", type=Path, default=None,
                        help=f"output folder (default results/{what}-<timestamp>/)")
    parser.add_argument("--json", action="store_true",
                        help="print the summary as one JSON object on stdout")


def add_parsers(subparsers, parents=()) -> None:
    """Register ``run`` and ``ramp``."""
    run = subparsers.add_parser("run", parents=list(parents),
                                help="one coupled simulation at a fixed speed")
    _common(run, "run")
    run.add_argument("--U", type=arguments.positive_float, default=DEFAULTS["U"], metavar="M_S",
                     help="free-stream speed in m/s (default 25)")
    run.add_argument("--time", type=arguments.positive_float, default=DEFAULTS["time"], metavar="S",
                     help="simulated time in s (default 1)")
    run.set_defaults(func=cmd_run)

    ramp = subparsers.add_parser("ramp", parents=list(parents),
                                 help="speed-ramp experiment: flutter onset and LCO")
    _common(ramp, "ramp")
    ramp.add_argument("--speeds", type=arguments.speeds,
                      default=arguments.parse_speeds(DEFAULTS["speeds"]),
                      metavar="LIST|A:B:S",
                      help="speeds in m/s, increasing: 20,22,24 or start:stop:step "
                           "(default 20:24:2, around the wing's flutter onset at 0 deg)")
    ramp.add_argument("--dwell", type=arguments.positive_float, default=DEFAULTS["dwell"],
                      metavar="S", help="longest hold at one speed, s (default 1)")
    ramp.add_argument("--damped-zeta", type=arguments.damped_zeta, default=0.005,
                      metavar="ZETA",
                      help="end a hold once every mode fitted on the tip deflection has at "
                           "least this damping ratio and the motion decays (default 0.005; "
                           "0: hold until it decays below the floor or the dwell ends)")
    ramp.add_argument("--transition", type=arguments.transition,
                      default=RampOptions.transition_s, metavar="S",
                      help="duration of each speed change, along a smooth profile, s "
                           "(default 0.01; 0: a step, which at alpha != 0 sets the plate's "
                           "undamped ~300 Hz modes ringing); less than the 0.3 s before a "
                           "hold's first verdict")
    ramp.add_argument("--down", action="store_true",
                      help="after the highest speed, ramp back down the same speeds")
    ramp.add_argument("--resume", type=Path, default=None, metavar="DIR",
                      help="continue an interrupted ramp from its output folder")
    ramp.add_argument("--reanalyse", type=Path, default=None, metavar="DIR",
                      help="recompute a ramp folder's summary from its recorded history "
                           "with the current post-processing (nothing is simulated)")
    ramp.set_defaults(func=cmd_ramp)


def _out_folder(args, what: str) -> Path:
    if args.out is not None:
        out = Path(args.out)
    else:
        out = Path("results") / f"{what}-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {out}: cannot create the folder: {err.strerror}") from None
    return out


def _settings(args) -> CouplingSettings:
    return CouplingSettings(method=args.method, tol=args.tol, criterion=args.criterion,
                            max_iterations=args.max_subiterations, predictor=args.predictor)


def _report(summary: dict, args, what: str) -> int:
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{what}: {summary['simulated_seconds']:.3f} s simulated in "
              f"{summary['wall_seconds']:.0f} s; flutter speed "
              f"{_fmt(summary['flutter_speed'])} m/s (damping), "
              f"{_fmt(summary['flutter_speed_from_amplitude'])} m/s (LCO amplitude)")
        for p in summary["points"]:
            print(f"  U = {p['U']:6.2f} ({p['branch']:>4}): tip uz amplitude "
                  f"{_fmt(p['tip_uz_amplitude_over_h'])} h, f = {_fmt(p['frequency_hz'])} Hz, "
                  f"damping {_fmt(p['damping_ratio'])}, {_fmt(p['subiterations_mean'])} "
                  f"subit/step")
    print(f"wrote {summary['out']}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _fmt(value) -> str:
    return "n/a" if value is None else f"{value:.4g}"


def cmd_ramp(args) -> int:
    if args.reanalyse is not None:
        from master.experiments.ramp import reanalyse
        summary = reanalyse(args.reanalyse)
        summary["out"] = str(args.reanalyse)
        return _report(summary, args, "ramp (re-analysed)")
    if args.resume is not None:
        saved = load_run_options(args.resume)
        from master.config import config_from_dict
        config = config_from_dict(saved["config"], f"{args.resume}/run.json")
        case = Case(**saved["case"])
        settings = dict(saved["settings"])
        if settings.get("floors") is not None:
            settings["floors"] = tuple(settings["floors"])
        ramp = Ramp(config, case, saved_options(saved), CouplingSettings(**settings),
                    args.resume, progress=Progress(),
                    start_equilibrium=saved["start_equilibrium"])
        return _report(ramp.run(resume=True), args, "ramp")
    config = load_config(args.config)
    case = Case(alpha_deg=args.alpha, bc=args.bc, theory=args.theory)
    options = RampOptions(speeds=args.speeds, down=args.down, dwell=args.dwell,
                          min_dwell=min(0.3, args.dwell), disturbance_pa=args.disturbance,
                          damped_zeta=args.damped_zeta, transition_s=args.transition,
                          vtu=args.vtu)
    out = _out_folder(args, "ramp")
    ramp = Ramp(config, case, options, _settings(args), out,
                progress=Progress(total_sim_s=args.dwell * len(options.schedule())),
                start_equilibrium=args.start == "static")
    return _report(ramp.run(), args, "ramp")


def cmd_run(args) -> int:
    config = load_config(args.config)
    case = Case(alpha_deg=args.alpha, bc=args.bc, theory=args.theory)
    options = RampOptions(speeds=(args.U,), dwell=args.time, min_dwell=args.time,
                          transition_s=0.0, disturbance_pa=args.disturbance, vtu=args.vtu)
    out = _out_folder(args, "run")
    ramp = Ramp(config, case, options, _settings(args), out,
                progress=Progress(total_sim_s=args.time),
                start_equilibrium=args.start == "static")
    return _report(ramp.run(), args, "run")
