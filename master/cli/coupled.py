"""What ``aefmu run`` and ``aefmu ramp`` share: the options of the case and of the
coupling, the output folder and the printed summary.

Both load the two FMUs from the build cache (built on demand), couple them with
:mod:`master.coupling.engine` and write their results into ``--out`` (default
``results/<command>-<timestamp>/``). ``--json`` prints the summary as one JSON object on
stdout and nothing else there; progress goes to stderr.

Every default is read from the dataclass that owns it (:class:`Case`,
:class:`CouplingSettings`, :class:`RampOptions`); every value is checked by building those
dataclasses before the output folder is created, and an owner's error is named by the
option (:data:`FIELD_OPTIONS`, the one table field -> option).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from master.cli import arguments
from master.cli.arguments import FieldOption, default, fmt
from master.config import ROOT_BCS, THEORIES, load_config
from master.coupling.engine import CRITERIA, METHODS, CouplingSettings
from master.coupling.predictors import PREDICTORS
from master.errors import ConfigError
from master.experiments.case import Case
from master.experiments.ramp import Progress, Ramp, RampOptions
from master import inputs

#: the option of each field of Case, CouplingSettings and RampOptions the commands set
FIELD_OPTIONS = {
    "alpha": FieldOption("--alpha"), "alpha_deg": FieldOption("--alpha"),
    "bc": FieldOption("--bc"), "theory": FieldOption("--theory"),
    "tol": FieldOption("--tol"), "method": FieldOption("--method"),
    "criterion": FieldOption("--criterion"), "predictor": FieldOption("--predictor"),
    "max_subiterations": FieldOption("--max-subiterations"),
    "disturbance_pa": FieldOption("--disturbance"),
    "speeds": FieldOption("--speeds"),
    "dwell": FieldOption("--dwell", (("transition_s ", "--transition "),
                                     ("disturbance_s ", "pulse "),
                                     ("min_record_s ", "record "))),
    "damped_zeta": FieldOption("--damped-zeta", (("be None (off)", "be 0 (off)"),)),
    "transition_s": FieldOption("--transition", (
        ("min_dwell = ", "the time before a hold's first verdict = "),)),
}
#: ``aefmu run`` holds one speed, --U, for --time
RUN_FIELD_OPTIONS = FIELD_OPTIONS | {"speeds": FieldOption("--U"),
                                     "dwell": FieldOption("--time"),
                                     "min_dwell": FieldOption("--time")}

START_CHOICES = ("static", "rest")


def add_common(parser: argparse.ArgumentParser, what: str) -> None:
    """The options of the case, the coupling and the output of ``aefmu <what>``."""
    case = {name: default(Case, name) for name in ("alpha_deg", "bc", "theory")}
    coupling = {name: default(CouplingSettings, name)
                for name in ("tol", "method", "criterion", "predictor", "max_subiterations")}
    parser.add_argument("--config", type=Path, default=None,
                        help="wing configuration TOML (default: the paper's wing)")
    parser.add_argument("--alpha", type=inputs.alpha, default=case["alpha_deg"],
                        metavar="DEG",
                        help=f"root angle of attack in degrees, within "
                             f"+-{inputs.ALPHA_LIMIT_DEG:g} (default {fmt(case['alpha_deg'])})")
    parser.add_argument("--bc", choices=ROOT_BCS, default=case["bc"],
                        help=f"root boundary condition (default {case['bc']})")
    parser.add_argument("--theory", choices=THEORIES, default=case["theory"],
                        help=f"structural theory (default {case['theory']})")
    parser.add_argument("--tol", type=arguments.number, default=coupling["tol"],
                        help=f"relative coupling tolerance of every transferred field "
                             f"(default {fmt(coupling['tol'])})")
    parser.add_argument("--method", choices=METHODS, default=coupling["method"],
                        help=f"interface update scheme (default {coupling['method']})")
    parser.add_argument("--criterion", choices=CRITERIA, default=coupling["criterion"],
                        help=f"convergence test: change between subiterations (the paper's) "
                             f"or fixed-point residual (default {coupling['criterion']})")
    parser.add_argument("--predictor", choices=PREDICTORS, default=coupling["predictor"],
                        help=f"first iterate of a step: Taylor series of order 2 (the "
                             f"paper's) or 3, or Newmark-consistent u, v from an extrapolated "
                             f"acceleration (default {coupling['predictor']})")
    parser.add_argument("--max-subiterations", type=arguments.integer,
                        default=coupling["max_subiterations"],
                        help=f"subiterations before a step is rejected and halved (default "
                             f"{coupling['max_subiterations']})")
    arguments.add_integrator(parser)
    parser.add_argument("--start", choices=START_CHOICES, default=START_CHOICES[0],
                        help=f"start from the static aeroelastic equilibrium at the first "
                             f"speed, or from the undeformed wing at rest (default "
                             f"{START_CHOICES[0]})")
    disturbance = default(RampOptions, "disturbance_pa")
    pulse_ms = 1e3 * default(RampOptions, "disturbance_s")
    parser.add_argument("--disturbance", type=arguments.number, default=disturbance,
                        metavar="PA",
                        help=f"amplitude of the half-sine pressure pulse ({pulse_ms:g} ms) "
                             f"applied once every speed is reached, Pa (default "
                             f"{fmt(disturbance)}; 0 for none)")
    parser.add_argument("--vtu", action="store_true",
                        help="also write VTU snapshots of the structure for ParaView")
    parser.add_argument("--out", type=Path, default=None,
                        help=f"output folder (default results/{what}-<timestamp>/)")
    parser.add_argument("--json", action="store_true",
                        help="print the summary as one JSON object on stdout")




def case_from(args) -> Case:
    with arguments.options_named(args, FIELD_OPTIONS):
        return Case(alpha_deg=args.alpha, bc=args.bc, theory=args.theory)


def settings_from(args) -> CouplingSettings:
    with arguments.options_named(args, FIELD_OPTIONS):
        return CouplingSettings(method=args.method, tol=args.tol, criterion=args.criterion,
                                predictor=args.predictor,
                                max_subiterations=args.max_subiterations)


def run_new(args, what: str, options_from, fields: dict, total_sim_s) -> int:
    """``aefmu run`` / ``aefmu ramp`` (``what``) from its parsed arguments: the case, the
    coupling settings and ``options_from(args)`` (checked in that order), the configuration
    with the integrator option, the output folder, the run, and its printed summary;
    ``fields`` names the owners' errors by option, ``total_sim_s(options)`` is the progress
    line's whole simulated time."""
    case, settings, options = case_from(args), settings_from(args), options_from(args)
    config = arguments.with_integrator(load_config(args.config), args)
    out = out_path(args, what)
    with arguments.options_named(args, fields):
        ramp = Ramp(config, case, options, settings, out,
                    progress=Progress(total_sim_s=total_sim_s(options)),
                    start_equilibrium=args.start == "static")
    create(out)
    return report(ramp.run(), args, what)


def out_path(args, what: str) -> Path:
    """``--out``, by default ``results/<what>-<timestamp>``; refused if it is a file."""
    if args.out is not None:
        out = Path(args.out)
    else:
        out = Path("results") / f"{what}-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    return out


def create(out: Path) -> Path:
    """Create the output folder: the last step before a command runs, once every value is
    checked."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {out}: cannot create the folder: {err.strerror}") from None
    return out


def report(summary: dict, args, what: str) -> int:
    """Print the summary (one JSON object with ``--json``) and where it was written."""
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
