"""The study's grid: its cases, what each varies and is run with, and the settings
common to all (ramp speeds about the onset, dwell, tolerance, the cases ramped down and
the one whose time history is Figs. 18-20); what a case's recorded run depends on (its
inputs, kept beside it as ``inputs.json``), and when a case folder holds a finished case.

A case carries the text of its configuration file (``config_text``, read once where the
study starts, :func:`with_config_text`), not only its path: a worker of a cluster may run
in another folder or on another machine, where the path names nothing.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from master.config import MAX_CONFIG_BYTES, read_text
from master.errors import AefmuError
from master.experiments.folder import RunFolder
from master.flutter.dt_study import MODES as DT_STUDY_MODES
from master.flutter.sweep import DEFAULT_MODES
from master.experiments.ramp import AT_REST, RampOptions
from master.files import read_json_or_none

#: ramp speeds per case, and the ramp's span about the onset (fraction below and above)
N_SPEEDS = 7

SPAN = 0.2

#: the longest hold at one speed, s: the LCO holds of the paper's wing settle in 0.6–1.4 s
#: (the study's own value, on purpose not the ramp's default ``RampOptions.dwell``: the
#: committed cases were run with it, and a case run with another is rerun)
DWELL = 1.5

#: the coupling tolerance of the study's ramps: their onsets and LCO amplitudes are those
#: of 1e-6 (docs/study, "Coupling tolerance"), at 25–40 % fewer subiterations
TOL = 1e-4

#: how long each speed change of a ramp takes, s (the ramp's default; a case run with
#: another value is rerun)
TRANSITION_S = RampOptions().transition_s

#: the cases ramped back down as well by default (whether an LCO branch is subcritical)
DOWN_CASES = ("corotational-fixed-a0", "corotational-fixed-a2")

#: the speeds (m/s) of the time history of Figs. 18–20, and the ramp case that holds them
TIME_HISTORY_SPEEDS = (21.0, 22.5, 24.0, 25.5, 27.0, 28.5)

TIME_HISTORY_CASE = "corotational-fixed-a4"

#: the onset (m/s) a ramp is centred on when the flutter analysis finds none
NOMINAL_ONSET = 27.0

PAPER_ONSETS = {("von_karman", "fixed", 1.0): 36.0, ("von_karman", "fixed", 2.0): 57.0}

#: flutter-analysis speed grids, m/s ("start:stop:step")
FLUTTER_SPEEDS = "10:60:2.5"

FLUTTER_SPEEDS_VK_FIXED = "10:80:2.5"

FLUTTER_SPEEDS_ABOVE_100 = "10:110:2.5"

KINDS = ("ramp", "time_history", "flutter")

#: the time-step study each flutter task runs beside its analysis (``CaseSpec.dt_study``):
#: "centred", 2h, h, h/2 about the study's step h (:data:`master.flutter.dt_study.CENTRED`):
#: at the default 2.5e-4 s, 5e-4, 2.5e-4 and 1.25e-4 s, in the asymptotic range (observed
#: order 1.28-1.29 on every analysis at these steps), for the cost of one analysis at h/2
#: where "refined" (h, h/2, h/4, as ``aefmu flutter --dt-study``) adds one at h/4. At 5e-4 s
#: "refined" is the one: 2h = 1e-3 s is not in the asymptotic range (the onset falls 12 %).
DT_STUDY = "centred"


class StudyError(AefmuError, ValueError):
    """Bad study input (case names, workers, scheduler) found before anything runs."""


@dataclass(frozen=True)
class CaseSpec:
    """One case of the study: what it varies and how it is run (picklable).

    ``speeds`` (m/s, increasing) is empty until derived from the flutter analysis (ramp
    cases) or given (``time_history``: a ramp at fixed speeds, e.g. a figure's);
    ``resume`` is set by the study when the case's folder holds a checkpoint;
    ``onset_source`` says where the ramp's centre came from. ``config_path`` is the
    configuration as the user named it (recorded), ``config_text`` its content (what the
    workers build from; None for the paper's wing or until :func:`with_config_text`).
    """

    name: str
    kind: str
    alpha_deg: float
    bc: str
    theory: str
    speeds: tuple[float, ...] = ()
    flutter_speeds: str = FLUTTER_SPEEDS
    config_path: str | None = None
    dwell: float = DWELL
    down: bool = False
    tol: float = TOL
    method: str = "iqn-ils"
    modes: int = DEFAULT_MODES
    damped_zeta: float | None = RampOptions().damped_zeta
    transition_s: float = TRANSITION_S
    resume: bool = False
    onset_source: str = ""
    config_text: str | None = None
    #: the shell's time integrator replacing the configuration's (``aefmu study
    #: --rho-infinity`` / ``--amplitude-decay``); None: the configuration's
    rho_infinity: float | None = None
    amplitude_decay: float | None = None
    #: the aero step and the structural substep (s) replacing the configuration's (``aefmu
    #: study --aero-dt`` / ``--structure-dt``); None: the configuration's
    aero_dt: float | None = None
    structure_dt: float | None = None
    #: the time-step study of the flutter task (a name of
    #: :data:`master.flutter.dt_study.MODES`: "centred" 2h, h, h/2 about the case's step,
    #: "refined" h, h/2, h/4 below it); None: none (the analysis alone, as before)
    dt_study: str | None = DT_STUDY

    def __post_init__(self) -> None:
        if self.dt_study is not None and self.dt_study not in DT_STUDY_MODES:
            raise StudyError(f"dt_study = {self.dt_study!r}: must be one of "
                             f"{', '.join(DT_STUDY_MODES)}, or None (off)")
        for name in ("aero_dt", "structure_dt"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float))
                                          and not isinstance(value, bool)
                                          and math.isfinite(value) and value > 0):
                raise StudyError(f"{name} = {value!r}: must be a step > 0 s, or None (the "
                                 f"configuration's)")

    @property
    def steps(self) -> dict:
        """{aero_dt, structure_dt} of the steps the case sets over its configuration."""
        return {k: v for k, v in (("aero_dt", self.aero_dt),
                                  ("structure_dt", self.structure_dt)) if v is not None}

    @property
    def integrator(self) -> dict:
        """{field: value} of the integrator the case sets over its configuration."""
        return {k: v for k, v in (("rho_infinity", self.rho_infinity),
                                  ("amplitude_decay", self.amplitude_decay))
                if v is not None}

    @property
    def flutter_key(self) -> str:
        """The flutter analysis this case needs (shared by cases of equal α, bc, theory)."""
        return f"{self.theory}-{self.bc}-a{self.alpha_deg:g}"

    @property
    def schedule_length(self) -> int:
        n = len(self.speeds)
        return n + (n - 1 if self.down and n else 0)


def case_default(name: str):
    """The default of the :class:`CaseSpec` field ``name`` (the command line's defaults)."""
    return next(f.default for f in dataclasses.fields(CaseSpec) if f.name == name)


def with_config_texts(cases: list[CaseSpec]) -> list[CaseSpec]:
    """The cases with the text of their configuration file (read here, once per file, in
    the process that starts the study); :class:`StudyError` naming the file when it cannot
    be read."""
    texts: dict[str, str] = {}
    out = []
    for spec in cases:
        if spec.config_path is not None and spec.config_text is None:
            if spec.config_path not in texts:
                try:
                    texts[spec.config_path] = read_text(Path(spec.config_path),
                                                        "configuration", MAX_CONFIG_BYTES)
                except AefmuError as err:
                    raise StudyError(f"--config {spec.config_path}: {err}") from None
            spec = dataclasses.replace(spec, config_text=texts[spec.config_path])
        out.append(spec)
    return out


def case_grid(**options) -> list[CaseSpec]:
    """The study's cases in a fixed order; ``options`` are CaseSpec fields common to all
    (``config_path``, ``dwell``, ``down``, ``tol``, ``method``, ``modes``); ``down`` False
    (the default) still ramps the ``DOWN_CASES`` back down, True every ramp case."""
    down = bool(options.pop("down", False))
    rows = [("corotational", bc, a) for bc in ("fixed", "springs") for a in (0, 1, 2, 3, 4)]
    rows += [("von_karman", "springs", a) for a in (0, 2, 4)]
    rows += [("von_karman", "fixed", a) for a in (1, 2)]
    grid = []
    for theory, bc, alpha in rows:
        speeds = FLUTTER_SPEEDS_VK_FIXED if (theory, bc) == ("von_karman", "fixed") \
            else FLUTTER_SPEEDS
        name = f"{theory}-{bc}-a{alpha}"
        grid.append(CaseSpec(name, "ramp", float(alpha), bc, theory, flutter_speeds=speeds,
                             down=down or name in DOWN_CASES, **options))
    for alpha in (3, 4):
        grid.append(CaseSpec(f"von_karman-fixed-a{alpha}", "flutter", float(alpha), "fixed",
                             "von_karman", flutter_speeds=FLUTTER_SPEEDS_ABOVE_100, **options))
    return grid


def select_cases(grid: list[CaseSpec], patterns) -> list[CaseSpec]:
    """The cases whose names match any of ``patterns`` (names or shell globs), in grid
    order; all of them when ``patterns`` is empty. An unmatched pattern is an error that
    lists the valid names."""
    if not patterns:
        return list(grid)
    names = [c.name for c in grid]
    unmatched = [p for p in patterns if not fnmatch.filter(names, p)]
    if unmatched:
        raise StudyError(f"--cases {', '.join(unmatched)}: no such case; valid names: "
                         f"{', '.join(names)}")
    return [c for c in grid if any(fnmatch.fnmatchcase(c.name, p) for p in patterns)]


def ramp_speeds(onset: float, n: int = N_SPEEDS, span: float = SPAN) -> tuple[float, ...]:
    """``n`` evenly spaced speeds (m/s, rounded to 0.01) from (1 − span)·onset to
    (1 + span)·onset."""
    if not (math.isfinite(onset) and onset > 0):
        raise StudyError(f"onset = {onset!r} m/s: must be a positive finite speed")
    if n < 2:
        raise StudyError(f"n_speeds = {n}: must be >= 2")
    lo, hi = (1 - span) * onset, (1 + span) * onset
    return tuple(round(lo + k * (hi - lo) / (n - 1), 2) for k in range(n))


def with_speeds(spec: CaseSpec, flutter: dict | None, n: int = N_SPEEDS) -> CaseSpec:
    """The ramp case with its speeds centred on the flutter analysis's onset (or the
    nominal onset when there is none); ``TIME_HISTORY_CASE`` keeps those below the first
    of ``TIME_HISTORY_SPEEDS`` and then holds those."""
    if spec.kind != "ramp":
        return spec
    onset = None if flutter is None else primary_onset(flutter)[0]
    if onset is not None and math.isfinite(onset) and onset > 0:
        source = "linearised flutter analysis (primary instability)"
    else:
        onset = PAPER_ONSETS.get((spec.theory, spec.bc, spec.alpha_deg), NOMINAL_ONSET)
        source = f"nominal {onset:g} m/s (no onset from the flutter analysis)"
    speeds = ramp_speeds(float(onset), n)
    if spec.name == TIME_HISTORY_CASE:
        speeds = tuple(U for U in speeds if U < TIME_HISTORY_SPEEDS[0]) + TIME_HISTORY_SPEEDS
        source += f"; from {TIME_HISTORY_SPEEDS[0]:g} m/s the speeds of Figs. 18-20"
    return dataclasses.replace(spec, speeds=speeds, onset_source=source)

#: the cost of a hold at or above the onset (a growing response or an LCO: held longer,
#: and each step dearer) against one below it, for ordering the ramps
ABOVE_ONSET_COST = 3.0


def expected_cost(spec: CaseSpec, flutter: dict | None) -> float:
    """A ramp's cost in units of a hold below the onset: every hold of its schedule, those
    at or above the linearised onset (``ABOVE_ONSET_COST``) dearer. The ramps start the
    dearest first, so that the last to finish is a short one (longest processing time
    first: the workers then finish within about one short case of each other)."""
    onset = None if flutter is None else primary_onset(flutter)[0]
    onset = onset if onset is not None and math.isfinite(onset) else math.inf
    holds = list(spec.speeds) + (list(spec.speeds[:-1]) if spec.down else [])
    return sum(ABOVE_ONSET_COST if U >= onset else 1.0 for U in holds)


def primary_onset(flutter: dict) -> tuple[float | None, float | None]:
    """(speed m/s, frequency Hz) of a flutter summary's primary instability (the branch
    that becomes the most unstable, see :func:`master.flutter.tracking.primary_branch`); the first
    crossing for a summary without one."""
    primary = flutter.get("primary")
    if isinstance(primary, dict) and primary.get("flutter_speed") is not None:
        return primary["flutter_speed"], primary.get("flutter_frequency_hz")
    return flutter.get("flutter_speed"), flutter.get("flutter_frequency_hz")


# -- what a recorded run depends on ---------------------------------------------------------
#: the stored flutter summary's layout (2: with "crossings" and "primary"); a cached
#: summary of another layout is recomputed
FLUTTER_SUMMARY_VERSION = 2


def _config_record(spec: CaseSpec) -> str | None:
    """The configuration as recorded in the inputs: the file's text (None for the paper's
    wing; the path where the text is neither carried nor readable)."""
    if spec.config_path is None:
        return None
    if spec.config_text is not None:
        return spec.config_text
    try:
        return Path(spec.config_path).read_text()
    except OSError:
        return spec.config_path


def _configuration(spec: CaseSpec):
    """The case's configuration as read here (before the case's own settings), None where
    it is not readable here (e.g. a path only a cluster's workers see)."""
    from master.config import config_from_dict, load_config

    try:
        if spec.config_text is not None:
            return config_from_dict(tomllib.loads(spec.config_text))
        return load_config(spec.config_path)
    except (AefmuError, tomllib.TOMLDecodeError):
        return None


def effective_integrator(spec: CaseSpec) -> dict:
    """{rho_infinity, amplitude_decay} of the structure's time integrator the case runs
    with (:func:`master.study.runners.case_config`'s; the configuration's where it is not
    readable here, e.g. a path only a cluster's workers see)."""
    from master.config import with_integrator

    config = _configuration(spec)
    if config is None:
        return dict(spec.integrator)
    for field, value in spec.integrator.items():
        config = with_integrator(config, field, value)
    return {"rho_infinity": config.structure.rho_infinity,
            "amplitude_decay": config.structure.amplitude_decay}


def effective_steps(spec: CaseSpec) -> dict:
    """{aero_dt, structure_dt} (s) of the steps the case runs with: the case's own
    (``spec.steps``), else its configuration's (``[aero] dt``, ``[structure]
    max_substep``), else the code's defaults, as :func:`master.study.runners.case_config`
    builds them (only the case's own where the configuration is not readable here)."""
    config = _configuration(spec)
    if config is None:
        return dict(spec.steps)
    return {"aero_dt": config.aero.dt, "structure_dt": config.structure.max_substep} \
        | spec.steps


def flutter_inputs(spec: CaseSpec) -> dict:
    """What a cached flutter summary depends on (besides the code), with the steps it ran
    at and its time-step study: a summary recorded before the steps were has no such
    entry, and is computed again; one recorded before the time-step study was (no
    ``dt_study`` entry) is the same input as ``dt_study`` None."""
    return {"alpha_deg": spec.alpha_deg, "bc": spec.bc, "theory": spec.theory,
            "flutter_speeds": spec.flutter_speeds, "modes": spec.modes,
            "config": _config_record(spec), "summary": FLUTTER_SUMMARY_VERSION,
            "integrator": effective_integrator(spec), "steps": effective_steps(spec),
            "dt_study": spec.dt_study}


def run_inputs(spec: CaseSpec) -> dict:
    """What a case's recorded run depends on (besides the code): its spec and the text of
    its configuration file. A case is kept or resumed only where these are unchanged.
    The flutter analysis's settings act through the speeds only (the same onset gives
    the same ramp), so they are left out."""
    ignored = ("resume", "flutter_speeds", "modes", "onset_source", "config_text",
               "rho_infinity", "amplitude_decay", "aero_dt", "structure_dt", "dt_study")
    inputs = {k: v for k, v in dataclasses.asdict(spec).items() if k not in ignored}
    # the integrator and the steps the case runs with, its configuration's or the code's
    # defaults where the case sets none: a new default reruns a case recorded before it
    # (records without these entries differ)
    inputs["integrator"] = effective_integrator(spec)
    inputs["steps"] = effective_steps(spec)
    inputs["speeds"] = list(inputs["speeds"])
    inputs["config"] = _config_record(spec)
    return inputs


def spec_record(spec: CaseSpec) -> dict:
    """The case's ``spec.json``: its fields but the configuration's text (which its
    ``inputs.json`` holds)."""
    return {k: v for k, v in dataclasses.asdict(spec).items() if k != "config_text"}


def changed_inputs(case_dir: Path, inputs: dict) -> list[str]:
    """The names of the inputs that differ from those recorded in ``case_dir`` (empty when
    equal, or when the folder records none: a run from before inputs were recorded)."""
    recorded = read_json_or_none(Path(case_dir) / "inputs.json")
    if not isinstance(recorded, dict):
        return []
    return differing_inputs(recorded, inputs)


def differing_inputs(recorded: dict, inputs: dict) -> list[str]:
    """The names of the inputs whose values differ; a configuration's text counts as the
    same where both parse to the same TOML (an edited comment does not rerun a case)."""
    return sorted(k for k in set(recorded) | set(inputs)
                  if not _same_input(k, recorded.get(k), inputs.get(k)))


def _same_input(key: str, a, b) -> bool:
    if key == "config" and isinstance(a, str) and isinstance(b, str) and a != b:
        try:
            return tomllib.loads(a) == tomllib.loads(b)
        except tomllib.TOMLDecodeError:
            return False
    return a == b


def finished_summary(spec: CaseSpec, case_dir: Path) -> dict | None:
    """The case's summary if it is complete: it is this case's, with one point per speed
    of the way up and, for a case ramped down, per speed of the way down until it came to
    rest (the ramp ends the way down there: the state of its last point in
    ``points.json`` is decayed or damped); else None."""
    folder = RunFolder(case_dir)
    summary = folder.summary_or_none()
    if not isinstance(summary, dict) or not isinstance(summary.get("points"), list):
        return None
    same = (summary.get("alpha_deg") == spec.alpha_deg and summary.get("bc") == spec.bc
            and summary.get("theory") == spec.theory)
    up = [p.get("U") for p in summary["points"] if p.get("branch", "up") == "up"]
    down = [p.get("U") for p in summary["points"] if p.get("branch") == "down"]
    down_schedule = list(reversed(spec.speeds[:-1])) if spec.down else []
    if not same or len(up) != len(spec.speeds) or len(down) > len(down_schedule) or \
            len(up) + len(down) != len(summary["points"]) or \
            any(abs(a - b) > 1e-9
                for a, b in zip(up + down, list(spec.speeds) + down_schedule)):
        return None
    if len(down) < len(down_schedule):
        points = folder.points_or_none()
        last = points[-1] if isinstance(points, list) and len(points) == len(
            summary["points"]) and points else {}
        if not down or last.get("branch") != "down" or last.get("state") not in AT_REST:
            return None
    return summary


def command_line(settings: dict, out: str = "docs/study") -> str:
    """The ``aefmu study`` command that reruns with ``settings`` (see :func:`_settings`)."""
    words = ["aefmu study"]
    if settings.get("config_path"):
        words.append(f"--config {settings['config_path']}")
    if settings.get("n_speeds", N_SPEEDS) != N_SPEEDS:
        words.append(f"--n-speeds {settings['n_speeds']}")
    if settings.get("dwell", DWELL) != DWELL:
        words.append(f"--dwell {settings['dwell']:g}")
    if settings.get("down"):
        words.append("--down")
    if settings.get("tol", TOL) != TOL:
        words.append(f"--tol {settings['tol']:g}")
    if settings.get("modes", case_default("modes")) != case_default("modes"):
        words.append(f"--modes {settings['modes']}")
    for name in ("rho_infinity", "amplitude_decay", "aero_dt", "structure_dt"):
        if settings.get(name) is not None:
            words.append(f"--{name.replace('_', '-')} {settings[name]:g}")
    if settings.get("dt_study", DT_STUDY) != DT_STUDY:
        words.append(f"--dt-study {settings['dt_study'] or 'off'}")
    return " ".join(words + [f"--out {out}"])
