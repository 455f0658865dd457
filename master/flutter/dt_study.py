"""The linearised onset's convergence in the time step, and its Richardson extrapolation
(``aefmu flutter --dt-study``, and every flutter task of ``aefmu study``).

The onset is the primary instability's (:func:`onset_of`). The analysis runs at three
steps, the aero step ``[aero] dt`` and the structural substep ``[structure] max_substep``
refined together, each a ratio 2 finer than the one before, and once at the paper's steps
(aero 5e-4 s, structure 3.3e-5 s) for comparison. The three steps are the configured
ones divided by ``refinements``:

- :data:`REFINEMENTS` (1, 2, 4): h, h/2, h/4 from the configured step h (``aefmu
  flutter --dt-study``): the configured step is the coarsest;
- :data:`CENTRED` (1/2, 1, 2): 2h, h, h/2 about it (the study's, :data:`MODES`
  ``"centred"``): the configured step, the one the study's ramps run at, is the middle
  value, so that the extrapolation comes from a step coarser and a step finer than the
  ramps' at the cost of one analysis at h/2 (refining h to h/4 would cost about four
  times the analysis at h/2: the wake's rows double with each halving).

The analysis at the configured step is the one the caller may already have (``base``):
it is not run again. It runs over the whole speed grid; the others (the other two steps
and the paper's) over the grid's speeds about its onset (:data:`ONSET_WINDOW`, recorded
as ``window_speeds``), which the finer steps move by a few per cent only: the same onsets
for half the cost. From the three onsets f1, f2, f3 (coarse to fine) the observed
order is

    p = log2((f1 - f2) / (f2 - f3)),

and the extrapolated onset f3 + (f3 - f2) / (2^p - 1), with the error estimate
|extrapolated - f3| (Richardson; Roache, "Verification and Validation in Computational
Science and Engineering", 1998, for the observed order). Where the three values are not
monotone, or the observed order lies outside :data:`ORDER_RANGE`, the sequence is not in
the asymptotic range: the result says so, with the three values, and gives no
extrapolated number.

A study whose finest step would make more wake rows than the lattice allows
(``MAX_WAKE_ROWS`` at the lowest speed of the grid), or a wake influence matrix beyond
:data:`MEMORY_LIMIT_BYTES`, is refused before anything runs.
"""

from __future__ import annotations

import dataclasses
import math

from master.config import Config
from master.flutter.structure import FlutterError

#: refinements of the configured steps: h, h/2, h/4 (``aefmu flutter --dt-study``)
REFINEMENTS = (1, 2, 4)
#: refinements about the configured step: 2h, h, h/2 (the study's)
CENTRED = (0.5, 1, 2)
#: the time-step studies by name (the study's ``CaseSpec.dt_study``)
MODES = {"centred": CENTRED, "refined": REFINEMENTS}
#: the paper's steps (aero, structure), s
PAPER_STEPS = (5.0e-4, 3.3e-5)
#: the observed orders taken as asymptotic: the aero step's first-order difference of the
#: circulation and the structure's second-order integrators bracket what a converging
#: sequence shows
ORDER_RANGE = (0.5, 3.0)
#: the largest wake influence matrix (n_panels x wake rows x n_span, float64) a study may
#: build, bytes
MEMORY_LIMIT_BYTES = 4 * 2**30

#: the band, as factors of the base onset, of the grid's speeds that the analyses at the
#: other steps run over (refining the step moves the onset by up to +6 %, the paper's
#: structural substep by -3 %; the band holds the branch's approach and its dip beyond).
#: Measured on the paper's wing at alpha = 4 deg, 2.5e-4 s: the onset over 17.5-30 m/s
#: against the whole grid 10-60 m/s differs by 4e-10 relative, for half the cost (27.6
#: against 57.3 s), the analysis's set-up being about 20 s whatever the grid
ONSET_WINDOW = (0.8, 1.3)
#: the fewest speeds a window keeps; with fewer, the whole grid is used
WINDOW_MIN_SPEEDS = 4


def onset_window(speeds: tuple, onset: float | None) -> tuple:
    """The speeds of the grid within :data:`ONSET_WINDOW` of the base ``onset`` (the whole
    grid where there is no onset or the window would hold fewer than
    :data:`WINDOW_MIN_SPEEDS`)."""
    if onset is None:
        return speeds
    inside = tuple(u for u in speeds
                   if ONSET_WINDOW[0] * onset <= u <= ONSET_WINDOW[1] * onset)
    return inside if len(inside) >= WINDOW_MIN_SPEEDS else speeds


def refined(config: Config, factor: float) -> Config:
    """``config`` with its aero step and structural substep divided by ``factor``."""
    return with_steps(config, config.aero.dt / factor, config.structure.max_substep / factor)


def with_steps(config: Config, aero_dt: float, structure_dt: float) -> Config:
    return dataclasses.replace(
        config, aero=dataclasses.replace(config.aero, dt=aero_dt),
        structure=dataclasses.replace(config.structure, max_substep=structure_dt))


def check_steps(config: Config, speeds, refinements=REFINEMENTS) -> None:
    """Refuse a study whose finest step (the configured one over the largest of
    ``refinements``) needs more wake rows than the lattice allows, or a wake influence
    matrix above :data:`MEMORY_LIMIT_BYTES`, at the lowest speed."""
    from fmus.vlm_aero.vortex_lattice import MAX_WAKE_ROWS

    _check_refinements(refinements)
    aero = config.aero
    dt = aero.dt / max(refinements)            # the finest step (not built: it may be refused)
    U = min(speeds)
    rows = math.ceil(aero.wake_chords * config.wing.root_chord / (U * dt))
    if rows > MAX_WAKE_ROWS:
        raise FlutterError(f"--dt-study: the finest aero step {dt:.3g} s at {U:g} m/s makes "
                           f"{rows} wake rows ({aero.wake_chords:g} root chords), more than "
                           f"the lattice's bound MAX_WAKE_ROWS = {MAX_WAKE_ROWS}: start the "
                           f"speeds higher or shorten the wake")
    n_panels = aero.n_chord * aero.n_span
    size = 8 * n_panels * rows * aero.n_span
    if size > MEMORY_LIMIT_BYTES:
        raise FlutterError(f"--dt-study: the finest aero step {dt:.3g} s at {U:g} m/s makes "
                           f"{rows} wake rows, a wake influence matrix of "
                           f"{size / 2**30:.1f} GiB ({n_panels} panels x {rows} rows x "
                           f"{aero.n_span} strips), more than the bound "
                           f"{MEMORY_LIMIT_BYTES / 2**30:g} GiB")


def _check_refinements(refinements) -> None:
    r = tuple(refinements)
    if len(r) != 3 or 1 not in r or any(b != 2 * a for a, b in zip(r, r[1:])):
        raise FlutterError(f"refinements {r}: must be three, each twice the one before, "
                           f"one of them 1 (the configured step)")


def richardson(values, ratio: float = 2.0) -> dict:
    """Extrapolation of three values at steps h, h/ratio, h/ratio^2 -> {"value", "order",
    "error_estimate", "asymptotic", "reason"}; ``value`` None where the sequence is not in
    the asymptotic range (``reason`` says why, with the three values)."""
    v1, v2, v3 = (float(v) for v in values)
    shown = f"{v1:.6g}, {v2:.6g}, {v3:.6g}"
    d1, d2 = v1 - v2, v2 - v3
    if d1 == 0.0 and d2 == 0.0:
        return {"value": v3, "order": None, "error_estimate": 0.0, "asymptotic": True,
                "reason": f"the three values are equal ({shown})"}
    if d1 * d2 <= 0.0:
        return {"value": None, "order": None, "error_estimate": None, "asymptotic": False,
                "reason": f"not in the asymptotic range: the values {shown} are not "
                          f"monotone"}
    order = math.log(d1 / d2) / math.log(ratio)
    if not ORDER_RANGE[0] <= order <= ORDER_RANGE[1]:
        return {"value": None, "order": order, "error_estimate": None, "asymptotic": False,
                "reason": f"not in the asymptotic range: the observed order {order:.3g} of "
                          f"the values {shown} lies outside [{ORDER_RANGE[0]:g}, "
                          f"{ORDER_RANGE[1]:g}]"}
    value = v3 + (v3 - v2) / (ratio**order - 1.0)
    return {"value": value, "order": order, "error_estimate": abs(value - v3),
            "asymptotic": True, "reason": ""}


def onset_of(result) -> dict:
    """{"flutter_speed", "frequency_hz", "branch"} of the analysis's primary instability
    (the branch whose damping falls lowest over the grid, the onset the study reports),
    the first crossing where there is no primary one: a weak high-frequency branch that
    crosses first at one step only must not be extrapolated with the flutter branch."""
    primary = result.primary
    if primary is not None:
        return {"flutter_speed": primary["flutter_speed"],
                "frequency_hz": primary["flutter_frequency_hz"],
                "branch": "primary"}
    return {"flutter_speed": result.flutter_speed,
            "frequency_hz": result.flutter_frequency_hz, "branch": "first crossing"}


def dt_study(config: Config, alpha_deg: float, root_bc: str | None, theory: str | None,
             speeds, n_modes: int, progress=None, base=None, refinements=REFINEMENTS) -> dict:
    """The ``dt_extrapolated`` object: the onsets and frequencies at the three steps of
    ``refinements`` (coarse to fine, see the module docstring), their extrapolation (onset
    and frequency each with the observed order of the onset's sequence and its own), and
    the paper's steps as a row beside them. ``base``: the analysis at the configured steps
    where the caller has it (a :class:`~master.flutter.sweep.FlutterResult` of the same
    case and speeds), used instead of running it again. ``refinements`` other than
    :data:`REFINEMENTS` are recorded in the object (``"refinements"``)."""
    from master.flutter.sweep import flutter
    from master.inputs import check_speeds

    refinements = tuple(refinements)
    speeds = check_speeds(speeds)
    check_steps(config, speeds, refinements)
    if progress:
        progress(f"time-step study: aero step {config.aero.dt:.4g} s, structural substep "
                 f"{config.structure.max_substep:.4g} s"
                 + (" (the analysis at the configured steps, already run)" if base else ""))
    if base is None:
        base = flutter(config, alpha_deg, root_bc, theory, speeds, n_modes)
    window = onset_window(speeds, onset_of(base)["flutter_speed"])

    def analysis(c):
        """The analysis at the configuration ``c``'s steps over the window about the base
        onset; over the whole grid again where the window finds no onset."""
        result = flutter(c, alpha_deg, root_bc, theory, window, n_modes)
        if window != speeds and onset_of(result)["flutter_speed"] is None:
            result = flutter(c, alpha_deg, root_bc, theory, speeds, n_modes)
        return result

    steps = []
    for factor in refinements:
        c = refined(config, factor)
        if progress and factor != 1:
            progress(f"time-step study: aero step {c.aero.dt:.4g} s, structural substep "
                     f"{c.structure.max_substep:.4g} s")
        result = base if factor == 1 else analysis(c)
        steps.append({"aero_dt": c.aero.dt, "structure_dt": c.structure.max_substep}
                     | onset_of(result))
    if progress:
        progress(f"time-step study: the paper's steps, aero {PAPER_STEPS[0]:g} s, structure "
                 f"{PAPER_STEPS[1]:g} s")
    paper = analysis(with_steps(config, *PAPER_STEPS))
    out = {"steps": steps,
           "paper_steps": {"aero_dt": PAPER_STEPS[0], "structure_dt": PAPER_STEPS[1]}
           | onset_of(paper)}
    if refinements != REFINEMENTS:
        out["refinements"] = list(refinements)
    if window != speeds:
        out["window_speeds"] = list(window)
    onsets = [s["flutter_speed"] for s in steps]
    if any(v is None for v in onsets):
        return out | {"flutter_speed": None, "frequency_hz": None, "order": None,
                      "error_estimate": None, "asymptotic": False,
                      "reason": "no flutter onset at one of the steps"}
    speed = richardson(onsets)
    frequency = richardson([s["frequency_hz"] for s in steps])
    return out | {"flutter_speed": speed["value"], "frequency_hz": frequency["value"],
                  "order": speed["order"], "error_estimate": speed["error_estimate"],
                  "asymptotic": speed["asymptotic"], "reason": speed["reason"],
                  "frequency_order": frequency["order"],
                  "frequency_error_estimate": frequency["error_estimate"],
                  "frequency_reason": frequency["reason"]}


def configured_index(study: dict) -> int:
    """The index in ``study["steps"]`` of the configured steps (the study's step)."""
    return list(study.get("refinements", REFINEMENTS)).index(1)
