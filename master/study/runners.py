"""The study's default tasks: the linearised flutter analysis of a case
(:func:`run_flutter_analysis`, ``aefmu flutter --json``, with the time-step study of
``aefmu flutter --dt-study`` about the case's step unless the case switches it off) and
its ramp (:func:`run_ramp_case`, ``aefmu ramp --json``, resumed from its checkpoint).

They run in the workers, which may sit in another folder or on another machine: the wing
is built from the configuration's text the case carries (:func:`case_config`), never from
its path. The cores are imported when a task runs (they are heavy, and the workers
spawn).
"""

from __future__ import annotations

import dataclasses
import logging
import tomllib
from pathlib import Path

from master.errors import ConfigError
from master.study.grid import CaseSpec

log = logging.getLogger(__name__)


def case_config(spec: CaseSpec):
    """The case's wing configuration: built from ``spec.config_text`` where the case
    carries it (messages name ``spec.config_path``), else read from ``spec.config_path``
    (None: the paper's wing); with the integrator and the steps the case sets
    (``spec.integrator``, ``spec.steps``)."""
    from master.config import config_from_dict, load_config, with_integrator

    if spec.config_text is None:
        config = load_config(spec.config_path)
    else:
        source = spec.config_path or "<configuration>"
        try:
            data = tomllib.loads(spec.config_text)
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{source}: not valid TOML: {err}") from None
        config = config_from_dict(data, str(source))
    for field, value in spec.integrator.items():
        config = with_integrator(config, field, value)
    steps = spec.steps
    if steps:
        config = dataclasses.replace(
            config,
            aero=dataclasses.replace(config.aero, dt=steps.get("aero_dt", config.aero.dt)),
            structure=dataclasses.replace(config.structure, max_substep=steps.get(
                "structure_dt", config.structure.max_substep)))
    return config


def run_flutter_analysis(spec: CaseSpec) -> dict:
    """``aefmu flutter --json`` for the case's α, root condition and theory (with every
    crossing and the primary instability), and, where ``spec.dt_study`` names one, its
    time-step study as ``dt_extrapolated`` (:func:`master.flutter.dt_study.dt_study` about
    the analysis just run, which it does not run again; a study too fine for the lattice
    is refused before the analysis runs)."""
    from master.flutter.sweep import flutter

    config = case_config(spec)
    refinements = None
    if spec.dt_study is not None:
        from master.flutter.dt_study import MODES, check_steps
        from master.inputs import check_speeds

        refinements = MODES[spec.dt_study]
        check_steps(config, check_speeds(spec.flutter_speeds), refinements)
    result = flutter(config, spec.alpha_deg, spec.bc, spec.theory, spec.flutter_speeds,
                     spec.modes)
    summary = result.summary() | result.details()
    if refinements is not None:
        from master.flutter.dt_study import dt_study

        summary["dt_extrapolated"] = dt_study(config, spec.alpha_deg, spec.bc, spec.theory,
                                              spec.flutter_speeds, spec.modes, base=result,
                                              refinements=refinements)
    return summary


def run_ramp_case(spec: CaseSpec, out_dir: Path, lco_change: float | None = None) -> dict:
    """The case's ramp (``aefmu ramp --json`` summary) into ``out_dir``; resumed from its
    checkpoint when ``spec.resume`` and the saved schedule is the spec's. ``lco_change``:
    the LCO verdict's largest amplitude change per cycle (fraction) where not the ramp's
    default (``RampOptions.lco_change``)."""
    from master.coupling.engine import CouplingSettings
    from master.experiments.case import Case
    from master.experiments.folder import RunFolder
    from master.experiments.ramp import CheckpointMismatch, Progress, Ramp, RampOptions

    out_dir = Path(out_dir)
    config = case_config(spec)
    shortest = next(f.default for f in dataclasses.fields(RampOptions)
                    if f.name == "min_dwell")
    options = RampOptions(speeds=spec.speeds, down=spec.down, dwell=spec.dwell,
                          min_dwell=min(shortest, spec.dwell), damped_zeta=spec.damped_zeta,
                          transition_s=spec.transition_s,
                          **({} if lco_change is None else {"lco_change": lco_change}))
    resume = spec.resume
    if resume:
        folder = RunFolder(out_dir)
        saved = folder.run_options() if folder.is_run() else {}
        if tuple(saved.get("options", {}).get("speeds", ())) != tuple(options.speeds):
            log.warning("%s: the checkpoint's speeds differ from the case's; starting afresh",
                        spec.name)
            resume = False
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "progress.log", "a") as stream:
        def ramp():
            return Ramp(config, Case(spec.alpha_deg, spec.bc, spec.theory), options,
                        CouplingSettings(method=spec.method, tol=spec.tol), out_dir,
                        progress=Progress(stream=stream,
                                          total_sim_s=spec.dwell * spec.schedule_length))
        if resume:
            try:
                return ramp().run(resume=True, same_fmus=True)
            except CheckpointMismatch as err:   # a case's results come from one build
                log.warning("%s: %s; starting afresh", spec.name, err)
                print(f"checkpoint not resumed: {err}; starting afresh", file=stream)
        return ramp().run()
