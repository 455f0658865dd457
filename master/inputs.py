"""Values the experiments take from their users, checked in one place: speed lists, the
angle of attack, tolerances and other positive numbers; plain checks (raising
:class:`~master.errors.ConfigError` with the value and the allowed range) and their
argparse ``type=`` wrappers for the command line."""

from __future__ import annotations

import argparse
import math

from fmus.shell_structure import parameters as shell_parameters
from fmus.vlm_aero import parameters as aero_parameters

from master.errors import ConfigError

#: the root angle of attack's bound, deg: the aero FMU's own parameter range (one home)
ALPHA_LIMIT_DEG = aero_parameters.PARAMETERS["alpha_deg"][1]
MAX_SPEEDS = 10000


def parse_speeds(text: str) -> tuple[float, ...]:
    """``"20,22,24"`` or ``"start:stop:step"`` (stop included when on the grid), m/s;
    the speeds must be positive and increase strictly."""
    text = str(text).strip()
    try:
        parts = [float(p) for p in text.split(":" if ":" in text else ",") if p.strip()]
    except ValueError:
        parts = []
    if not parts or (":" in text and len(parts) != 3):
        raise ConfigError(f"speeds {text!r}: expected a list like 20,22,24 or a range "
                          f"start:stop:step (m/s)")
    if ":" not in text:
        return check_speeds(parts)
    start, stop, step = parts
    if not (math.isfinite(step) and step > 0):
        raise ConfigError(f"speeds {text!r}: the step {step!r} must be > 0")
    if not (math.isfinite(start) and math.isfinite(stop)) or stop < start:
        raise ConfigError(f"speeds {text!r}: stop must be a number not below start")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > MAX_SPEEDS:
        raise ConfigError(f"speeds {text!r}: {n} speeds, at most {MAX_SPEEDS}")
    return check_speeds(round(start + i * step, 12) for i in range(n))


def check_speeds(speeds) -> tuple[float, ...]:
    """The speeds (m/s) as a tuple of floats; positive, finite and strictly increasing."""
    if isinstance(speeds, str):
        return parse_speeds(speeds)
    speeds = tuple(float(u) for u in speeds)
    if not speeds:
        raise ConfigError("speeds: give at least one speed")
    bad = [u for u in speeds if not (math.isfinite(u) and u > 0)]
    if bad:
        raise ConfigError(f"speeds: {bad[0]!r} m/s is not a positive finite speed")
    if any(b <= a for a, b in zip(speeds, speeds[1:])):
        raise ConfigError(f"speeds {', '.join(f'{u:g}' for u in speeds)}: the speeds must "
                          f"increase strictly")
    return speeds


def check_alpha(alpha_deg, name: str = "alpha") -> float:
    """The root angle of attack in degrees, within +-ALPHA_LIMIT_DEG (``name``: how the
    caller calls it, in the message)."""
    ok = isinstance(alpha_deg, (int, float)) and not isinstance(alpha_deg, bool)
    if not (ok and math.isfinite(alpha_deg) and abs(alpha_deg) <= ALPHA_LIMIT_DEG):
        raise ConfigError(f"{name} = {alpha_deg!r} deg: must lie in [-{ALPHA_LIMIT_DEG:g}, "
                          f"{ALPHA_LIMIT_DEG:g}]")
    return float(alpha_deg)


def check_tolerance(tol, name: str = "tol") -> float:
    """A relative tolerance: a finite number in (0, 1)."""
    ok = isinstance(tol, (int, float)) and not isinstance(tol, bool)
    if not (ok and math.isfinite(tol) and 0.0 < tol < 1.0):
        raise ConfigError(f"{name} = {tol!r}: must be a number in (0, 1)")
    return float(tol)


# -- argparse types ------------------------------------------------------------------------
# Their messages are the rule alone: the command line's parser (master.cli.arguments.Parser)
# shows them as "<option> <value as typed>: <rule>".

def number(text: str) -> float:
    """A float (syntax only; a converter below, or the value's owner, checks its range)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError("not a number") from None


def positive_float(text: str) -> float:
    value = number(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError("must be a finite number > 0")
    return value


def transition(text: str) -> float:
    """--transition: a duration in s, >= 0 (0: the speed steps at once)."""
    value = number(text)
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError("must be a duration >= 0 s")
    return value


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError("not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError("must be an integer >= 1")
    return value


def tolerance(text: str) -> float:
    value = positive_float(text)
    if value >= 1:
        raise argparse.ArgumentTypeError("must lie in (0, 1)")
    return value


def damped_zeta(text: str) -> float | None:
    """--damped-zeta: a damping ratio in (0, 0.2); 0 switches the rule off (None)."""
    value = number(text)
    if value == 0:
        return None
    if not (math.isfinite(value) and 0 < value < 0.2):
        raise argparse.ArgumentTypeError("must lie in (0, 0.2), or be 0 (off)")
    return value


def alpha(text: str) -> float:
    try:
        return check_alpha(number(text))
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def speeds(text: str) -> tuple[float, ...]:
    try:
        return parse_speeds(text)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def shell_parameter(name: str):
    """The argparse converter of the shell parameter ``name`` (e.g. --rho-infinity): a
    number in the range of the shell's parameter table."""
    def convert(text: str) -> float:
        value = number(text)
        message = shell_parameters.parameter_error(name, value)
        if message:
            raise argparse.ArgumentTypeError(message.split(": ", 1)[1])
        return value
    convert.__name__ = name
    return convert
