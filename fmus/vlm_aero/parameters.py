"""The one home of the vortex-lattice model's scalar parameters: range, unit, meaning.

The wing configuration (``master.config``), the FMU adapter and the core read this table,
so a range is stated once. Plain data and one check function; no imports from the rest of
the project (the FMU bundles this package under another name).
"""

from __future__ import annotations

import math

#: name -> (lo, hi, lo_closed, hi_closed, unit, description)
PARAMETERS: dict[str, tuple[float, float, bool, bool, str, str]] = {
    "rho_air": (0.0, math.inf, False, False, "kg/m3", "free-stream air density"),
    "alpha_deg": (-15.0, 15.0, True, True, "deg", "root angle of attack"),
    "wake_chords": (0.0, 100.0, False, True, "1", "wake length in root chords"),
    "dt": (1.0e-6, 1.0e-1, True, True, "s", "time step of the lattice"),
}


def parameter_error(name: str, value) -> str | None:
    """None if ``value`` is a finite number in the range of ``name``, else a message that
    names the parameter, the value and the allowed range."""
    lo, hi, lo_closed, hi_closed, unit, _ = PARAMETERS[name]
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    ok = math.isfinite(x) and (lo <= x if lo_closed else lo < x) and (
        x <= hi if hi_closed else x < hi)
    if ok:
        return None
    unit = "" if unit == "1" else f" {unit}"          # "1": dimensionless
    return (f"{name} = {value!r}: must lie in {'[' if lo_closed else '('}{lo:g}, {hi:g}"
            f"{']' if hi_closed else ')'}{unit}")
