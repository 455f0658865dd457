"""Wing configuration: frozen dataclasses loaded from TOML and validated when built.

The defaults are the paper's wing (docs/architecture.md); ``configs/duke_delta_wing.toml``
spells the same values out, and a test keeps the two equal. The ranges of the physical
parameters have one home, the cores' ``parameters.py`` tables; the size bounds of the
structural mesh live in ``fmus/shell_structure/mesh.py``, those of the lattice here.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fmus.shell_structure import ROOT_BCS, THEORIES
from fmus.shell_structure import mesh as shell_mesh
from fmus.shell_structure import parameters as shell_parameters
from fmus.vlm_aero import parameters as aero_parameters
from fmus.vlm_aero import vortex_lattice as _vortex_lattice

from master.errors import ConfigError

__all__ = ["AeroConfig", "Config", "ConfigError", "MaterialConfig", "StructureConfig",
           "WingConfig", "ROOT_BCS", "THEORIES", "MIN_LATTICE_DIVISIONS", "MAX_AERO_PANELS",
           "MAX_WAKE_ROWS", "START_U_INF", "wake_rows",
           "config_from_dict", "load_config", "read_text"]

#: Fewest lattice divisions along the chord and along the span. With one chordwise panel
#: (or one spanwise) the delta wing's pressure points are collinear and the pressure
#: transfer has no triangle to interpolate in (scipy's Qhull fails when the aero FMU
#: initialises); 2 x 2 is the smallest lattice the interface is built for.
MIN_LATTICE_DIVISIONS = 2
#: Most vortex rings on the wing (the paper's lattice has 900). A_b is dense, n_panels²
#: doubles, and the wake matrix grows with it: measured at 50 x 50 = 2500 panels, 0.6 GB
#: peak and 3 s per wake-matrix build; beyond it a lattice is refused.
MAX_AERO_PANELS = 2500
#: Start value of the aero FMU's U_inf input (m/s), written into its build file: a speed of
#: the paper's range, so that the FMU's default experiment gives a result.
START_U_INF = 25.0
#: Most wake rows at the start speed: the aero core's own bound (the paper's wing at
#: dt = 2.5e-4 s carries 244 rows, the longest wake allowed, 100 root chords, 6096), so a
#: tiny dt that would make tens of thousands of rows is refused when the config is read.
MAX_WAKE_ROWS = _vortex_lattice.MAX_WAKE_ROWS


def _parameter(section: str, name: str, value: Any, table) -> None:
    """Check ``value`` against the range of ``name`` in a core's parameter table (the one
    home of the ranges: fmus/*/parameters.py)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        message = f"{name} = {value!r}: must be a number"
    else:
        message = table.parameter_error(name, value)
    if message is not None:
        raise ConfigError(f"[{section}] {message}")


def _choice(section: str, name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"[{section}] {name} = {value!r}: must be one of {', '.join(allowed)}")


def _integer(section: str, name: str, value: int, lo: int) -> None:
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= lo):
        raise ConfigError(f"[{section}] {name} = {value!r}: must be an integer >= {lo}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclass(frozen=True)
class WingConfig:
    """Right-triangle planform: apex (0,0), root trailing edge (c,0), tip (c,b)."""

    root_chord: float = 0.381
    span: float = 0.381
    clamp_start: float = 0.2
    clamp_end: float = 0.8

    def __post_init__(self) -> None:
        for name in ("root_chord", "span"):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value > 0):
                raise ConfigError(f"[wing] {name} = {value!r}: must be a finite length > 0 m")
        for name in ("clamp_start", "clamp_end"):
            value = getattr(self, name)
            if not (_is_number(value) and 0.0 <= value <= 1.0):
                raise ConfigError(f"[wing] {name} = {value!r}: must lie in [0, 1] "
                                  f"(fraction of the root chord)")
        if not self.clamp_end > self.clamp_start:
            raise ConfigError(f"[wing] clamp_end = {self.clamp_end} must exceed "
                              f"clamp_start = {self.clamp_start}")


@dataclass(frozen=True)
class MaterialConfig:
    E: float = 3.3e9
    nu: float = 0.35
    rho: float = 1299.0
    thickness: float = 1.6e-3

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _parameter("material", f.name, getattr(self, f.name), shell_parameters)


@dataclass(frozen=True)
class StructureConfig:
    theory: str = "corotational"
    root_bc: str = "fixed"
    beta: float = 0.0
    k_translation: float = 1.0e6
    k_rotation: float = 1.0e3
    n_chord_elements: int = 33
    #: the structure follows the aero step (see AeroConfig.dt)
    max_substep: float = 2.5e-4
    newton_tol: float = 1.0e-6
    #: the generalized alpha at rho_infinity = 0.9 (docs/study, "The structure's time
    #: integrator": the onsets within 1e-6 of the average acceleration's, and the runaways of
    #: the average acceleration's undamped high modes gone)
    rho_infinity: float = 0.9
    amplitude_decay: float = 0.0
    guard_rotation_step: float = 0.1
    guard_inplane_ratio: float = 10.0

    def __post_init__(self) -> None:
        _choice("structure", "theory", self.theory, THEORIES)
        _choice("structure", "root_bc", self.root_bc, ROOT_BCS)
        for name in ("beta", "k_translation", "k_rotation", "max_substep", "newton_tol",
                     "rho_infinity", "amplitude_decay", "guard_rotation_step",
                     "guard_inplane_ratio"):
            _parameter("structure", name, getattr(self, name), shell_parameters)
        if self.rho_infinity != 1.0 and self.amplitude_decay != 0.0:
            raise ConfigError(f"[structure] rho_infinity = {self.rho_infinity!r} and "
                              f"amplitude_decay = {self.amplitude_decay!r}: choose one "
                              f"integrator (rho_infinity < 1: generalized alpha; "
                              f"amplitude_decay > 0: Newmark with amplitude decay; the "
                              f"other at its neutral value, 1 or 0)")
        _integer("structure", "n_chord_elements", self.n_chord_elements, 5)
        if (message := shell_mesh.size_error(self.n_chord_elements)) is not None:
            raise ConfigError(f"[structure] {message}")


@dataclass(frozen=True)
class AeroConfig:
    rho_air: float = 1.225
    n_chord: int = 30
    n_span: int = 30
    wake_chords: float = 4.0
    #: half the paper's 5e-4 s: there the linearised onsets are 3.1-3.3 % below those at
    #: 2.5e-4 s and 5.3-5.8 % below the converged ones (docs/study, "Linearised onsets
    #: converged in the time step"); here 2.1-2.3 % below them, for 1.3-1.4 times the
    #: wall time per simulated second of the study's ramps. configs/paper_steps.toml
    #: ([aero] dt = 5e-4, [structure] max_substep = 5e-4) gives the paper's steps, and
    #: every result from before this default
    dt: float = 2.5e-4
    alpha_deg: float = 2.0      # the aero FMU's default (experiments set their own)

    def __post_init__(self) -> None:
        for name in ("rho_air", "wake_chords", "dt", "alpha_deg"):
            _parameter("aero", name, getattr(self, name), aero_parameters)
        _integer("aero", "n_chord", self.n_chord, MIN_LATTICE_DIVISIONS)
        _integer("aero", "n_span", self.n_span, MIN_LATTICE_DIVISIONS)
        if self.n_chord * self.n_span > MAX_AERO_PANELS:
            raise ConfigError(f"[aero] n_chord * n_span = {self.n_chord} * {self.n_span} = "
                              f"{self.n_chord * self.n_span} panels: must be at most "
                              f"{MAX_AERO_PANELS}")


@dataclass(frozen=True)
class Config:
    wing: WingConfig = field(default_factory=WingConfig)
    material: MaterialConfig = field(default_factory=MaterialConfig)
    structure: StructureConfig = field(default_factory=StructureConfig)
    aero: AeroConfig = field(default_factory=AeroConfig)

    def __post_init__(self) -> None:
        rows = wake_rows(self, START_U_INF)
        if rows > MAX_WAKE_ROWS:
            a = self.aero
            dt_min = a.wake_chords * self.wing.root_chord / (START_U_INF * MAX_WAKE_ROWS)
            raise ConfigError(
                f"[aero] dt = {a.dt!r}: at the aero FMU's start speed U_inf = "
                f"{START_U_INF:g} m/s the wake of {a.wake_chords:g} root chords holds "
                f"{rows} rows; the limit is {MAX_WAKE_ROWS} rows (dt >= {dt_min:.3g} s, or "
                f"a shorter wake)")


def wake_rows(config: Config, U_inf: float) -> int:
    """Wake rows the lattice carries at the speed ``U_inf`` (m/s): the wake length over
    the distance U_inf*dt it convects per aerodynamic step."""
    a = config.aero
    return math.ceil(a.wake_chords * config.wing.root_chord / (U_inf * a.dt) - 1e-9)


_SECTIONS = {f.name: f.default_factory for f in dataclasses.fields(Config)}  # type: ignore[misc]


def _section(name: str, table: Any, source: str):
    cls = _SECTIONS[name]
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [{name}] must be a table")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise ConfigError(f"{source}: [{name}] has unknown field(s) {', '.join(unknown)}; "
                          f"known: {', '.join(known)}")
    values = {}
    for key, value in table.items():
        default = getattr(cls(), key)
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not type(default):
            raise ConfigError(f"{source}: [{name}] {key} = {value!r}: expected "
                              f"{type(default).__name__}")
        values[key] = value
    if cls is StructureConfig:
        values = _one_integrator(values)
    try:
        return cls(**values)
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}") from None


#: the fields that select the shell's time integrator, and the value of each that leaves
#: the other one in charge (rho_infinity = 1 with amplitude_decay; amplitude_decay = 0 with
#: rho_infinity)
INTEGRATOR_FIELDS = {"rho_infinity": 1.0, "amplitude_decay": 0.0}


def _one_integrator(values: dict) -> dict:
    """A structure table that names one integrator field: the other takes its neutral value
    (not its default), so that a configuration asking for the generalized alpha gets it
    whatever the default integrator is. Both named: left as given (and refused where both
    are active)."""
    named = [k for k in INTEGRATOR_FIELDS if k in values]
    if len(named) == 1:
        other = next(k for k in INTEGRATOR_FIELDS if k not in values)
        values = values | {other: INTEGRATOR_FIELDS[other]}
    return values


def with_integrator(config: Config, field: str, value: float) -> Config:
    """``config`` with the shell's time integrator ``field`` (rho_infinity or
    amplitude_decay) set to ``value`` and the other one neutral: a command line's
    ``--rho-infinity`` / ``--amplitude-decay``. :class:`ConfigError` for a value out of its
    range."""
    if field not in INTEGRATOR_FIELDS:
        raise ConfigError(f"{field!r} is not an integrator field: "
                          f"{', '.join(INTEGRATOR_FIELDS)}")
    values = dict(INTEGRATOR_FIELDS) | {field: value}
    return dataclasses.replace(config, structure=dataclasses.replace(config.structure,
                                                                     **values))


def config_from_dict(data: dict, source: str = "<dict>") -> Config:
    """Build a validated :class:`Config`; missing sections or fields take the defaults."""
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise ConfigError(f"{source}: unknown section(s) {', '.join(unknown)}; "
                          f"known: {', '.join(_SECTIONS)}")
    return Config(**{name: _section(name, data[name], source) for name in data})


def load_config(path: str | Path | None = None) -> Config:
    """Load a wing configuration from TOML; ``None`` gives the paper's wing."""
    if path is None:
        return Config()
    path = Path(path)
    text = read_text(path, "configuration", MAX_CONFIG_BYTES)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    return config_from_dict(data, str(path))


#: A wing configuration is a few hundred bytes; a larger file is not one (e.g. a device).
MAX_CONFIG_BYTES = 1_000_000


def read_text(path: Path, what: str, max_bytes: int) -> str:
    """The UTF-8 text of an input file. A file that cannot be read, is larger than
    ``max_bytes``, binary or not UTF-8 raises :class:`ConfigError` naming the file."""
    try:
        with path.open("rb") as stream:
            raw = stream.read(max_bytes + 1)
    except OSError as err:
        raise ConfigError(f"cannot read {what} {path}: {err.strerror or err}") from None
    if len(raw) > max_bytes:
        raise ConfigError(f"{path}: larger than {max_bytes} bytes, not a {what} file")
    nul = raw.find(b"\0")
    if nul >= 0:
        raise ConfigError(f"{path}: binary file (NUL byte at offset {nul}), expected a "
                          f"UTF-8 text {what} file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[:err.start].count(b"\n") + 1
        raise ConfigError(f"{path}: not UTF-8 text (byte 0x{raw[err.start]:02x} at offset "
                          f"{err.start}, line {line}); save the {what} file as UTF-8") from None
