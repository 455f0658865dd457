"""The one home of the shell model's scalar parameters: allowed range, unit, meaning.

The wing configuration (``master.config``), the FMU adapter and the core's own checks all
read this table, so a range is stated once. Plain data and one check function; no
imports from the rest of the project (the FMU bundles this package under another name).
"""

from __future__ import annotations

import math

#: name -> (lo, hi, lo_closed, hi_closed, unit, description)
PARAMETERS: dict[str, tuple[float, float, bool, bool, str, str]] = {
    "E": (0.0, math.inf, False, False, "Pa", "Young's modulus of the plate"),
    "nu": (-1.0, 0.5, False, False, "1", "Poisson's ratio of the plate"),
    "rho": (0.0, math.inf, False, False, "kg/m3", "density of the plate material"),
    "thickness": (0.0, math.inf, False, False, "m", "plate thickness h"),
    "beta": (0.0, 1.0, True, True, "s",
             "stiffness-proportional damping coefficient, C = beta*K"),
    "k_translation": (0.0, math.inf, False, False, "N/m",
                      "in-plane root spring stiffness per clamped node (springs root)"),
    "k_rotation": (0.0, math.inf, False, False, "N.m/rad",
                   "drilling root spring stiffness per clamped node (springs root)"),
    "max_substep": (0.0, 1.0, False, True, "s", "largest internal Newmark step"),
    "rho_infinity": (0.0, 1.0, True, True, "1",
                     "spectral radius of the time integrator at infinite frequency: 1 is "
                     "Newmark's average acceleration (no numerical damping), below 1 the "
                     "generalized-alpha method damps the unresolved high frequencies"),
    "amplitude_decay": (0.0, 0.5, True, True, "1",
                        "Newmark's amplitude decay factor gamma (ANSYS TINTP): Newmark "
                        "delta = 1/2 + gamma, alpha = (1 + gamma)^2/4; 0 is the average "
                        "acceleration, above 0 the unresolved high frequencies are damped "
                        "(set rho_infinity = 1 with it)"),
    "guard_rotation_step": (0.0, math.pi, False, True, "rad",
                            "the largest rotation of a node in one time step before the "
                            "step is refused as a runaway (guard.py)"),
    "guard_inplane_ratio": (0.0, math.inf, False, False, "1",
                            "the largest in-plane speed of a node, in multiples of the "
                            "plate's largest out-of-plane speed (with the floor of guard.py), "
                            "before the step is refused as a runaway (guard.py)"),
    "newton_tol": (0.0, 1.0e-2, False, False, "1",
                   "relative residual tolerance of the Newton iteration"),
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
