"""Wing configuration: frozen dataclasses loaded from TOML and validated when built.

The defaults are the paper's wing (DESIGN.md section 3); ``configs/duke_delta_wing.toml``
spells the same values out, and a test keeps the two equal.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ConfigError

THEORIES = ("corotational", "von_karman", "linear")
ROOT_BCS = ("fixed", "springs")


def _positive(section: str, name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"[{section}] {name} = {value!r}: must be a finite number > 0")


def _in_range(section: str, name: str, value: float, lo: float, hi: float,
              closed: bool = False) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value)
    ok = ok and ((lo <= value <= hi) if closed else (lo < value < hi))
    if not ok:
        brackets = "[]" if closed else "()"
        raise ConfigError(f"[{section}] {name} = {value!r}: must lie in "
                          f"{brackets[0]}{lo}, {hi}{brackets[1]}")


def _choice(section: str, name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"[{section}] {name} = {value!r}: must be one of {', '.join(allowed)}")


def _integer(section: str, name: str, value: int, lo: int) -> None:
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= lo):
        raise ConfigError(f"[{section}] {name} = {value!r}: must be an integer >= {lo}")


@dataclass(frozen=True)
class WingConfig:
    """Right-triangle planform: apex (0,0), root trailing edge (c,0), tip (c,b)."""

    root_chord: float = 0.381
    span: float = 0.381
    clamp_start: float = 0.2
    clamp_end: float = 0.8

    def __post_init__(self) -> None:
        _positive("wing", "root_chord", self.root_chord)
        _positive("wing", "span", self.span)
        _in_range("wing", "clamp_start", self.clamp_start, 0.0, 1.0, closed=True)
        _in_range("wing", "clamp_end", self.clamp_end, 0.0, 1.0, closed=True)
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
        _positive("material", "E", self.E)
        _in_range("material", "nu", self.nu, -1.0, 0.5)
        _positive("material", "rho", self.rho)
        _positive("material", "thickness", self.thickness)


@dataclass(frozen=True)
class StructureConfig:
    theory: str = "corotational"
    root_bc: str = "fixed"
    beta: float = 0.0
    k_translation: float = 1.0e6
    k_rotation: float = 1.0e3
    n_chord_elements: int = 33
    max_substep: float = 5.0e-4
    newton_tol: float = 1.0e-6

    def __post_init__(self) -> None:
        _choice("structure", "theory", self.theory, THEORIES)
        _choice("structure", "root_bc", self.root_bc, ROOT_BCS)
        _in_range("structure", "beta", self.beta, 0.0, 1.0, closed=True)
        _positive("structure", "k_translation", self.k_translation)
        _positive("structure", "k_rotation", self.k_rotation)
        _integer("structure", "n_chord_elements", self.n_chord_elements, 5)
        _positive("structure", "max_substep", self.max_substep)
        _in_range("structure", "newton_tol", self.newton_tol, 0.0, 1.0e-2)


@dataclass(frozen=True)
class AeroConfig:
    rho_air: float = 1.225
    n_chord: int = 30
    n_span: int = 30
    wake_chords: float = 4.0
    dt: float = 5.0e-4
    alpha_deg: float = 0.0

    def __post_init__(self) -> None:
        _positive("aero", "rho_air", self.rho_air)
        _integer("aero", "n_chord", self.n_chord, 1)
        _integer("aero", "n_span", self.n_span, 1)
        _positive("aero", "wake_chords", self.wake_chords)
        _positive("aero", "dt", self.dt)
        _in_range("aero", "alpha_deg", self.alpha_deg, -15.0, 15.0, closed=True)


@dataclass(frozen=True)
class Config:
    wing: WingConfig = field(default_factory=WingConfig)
    material: MaterialConfig = field(default_factory=MaterialConfig)
    structure: StructureConfig = field(default_factory=StructureConfig)
    aero: AeroConfig = field(default_factory=AeroConfig)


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
    try:
        return cls(**values)
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}") from None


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
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"cannot read configuration {path}: {err.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    return config_from_dict(data, str(path))
