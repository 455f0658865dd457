"""One speed hold of the ramp judged once: the verdict (decayed, damped, LCO or
transient) and the hold's summary point.

The same rule decides when a hold may end (the ramp's stopping rule, every
``check_interval`` from ``min_dwell`` on) and what its point says (:func:`summarize_point`,
also when a folder is re-analysed). Both look at the same record: the samples after the
speed change and the disturbance pulse that follows it, resampled onto the base step
(rejected steps leave a record with halved steps in places), and at least 32 of them.
On the tip velocity v_z of that record (:func:`master.signals.steady_state`)
the hold is

* **decayed** when the amplitude of v_z over its last cycle is below ``decay_floor_vz`` —
  unless the response grows: the per-cycle amplitude of v_z over its last four cycles
  rises, or the mode fitted on the tip deflection (the point's ``damping_ratio``) has a
  negative damping ratio; it is then ``transient``;
* **damped** when it is otherwise transient and
  :func:`master.signals.damped_response` says so (not for a hold that starts
  in the LCO of the speed before: its amplitude falls toward a smaller limit cycle as a
  damped response's falls toward rest; nor with ``damped_zeta`` None);
* **lco** when the amplitude changes by less than ``lco_change`` per cycle over the last
  ``lco_cycles`` cycles and is at least ``lco_floor_vz``, both by the half range of its
  last cycle and by the mean amplitude of its last three cycles (the point's
  ``tip_vz_amplitude``); a smaller one is near neutral, and ``transient``;
* **transient** otherwise, or where the record is too short.

Before this module the stopping rule and the point summary each had their own version:
the stopping rule judged the record as recorded (not resampled), refused ``decayed``
only for a growing v_z and the LCO floor on the last cycle's half range; the summary
refused ``decayed`` only for a negative fitted damping and the floor on the three-cycle
mean. Each of those refusals now holds for both (see :func:`verdict`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from master import signals as pp

log = logging.getLogger(__name__)

DECAYED, DAMPED, LCO, TRANSIENT = "decayed", "damped", "lco", "transient"
#: the verdicts that end a hold before its dwell
STEADY = (DECAYED, DAMPED, LCO)
#: the states of a hold whose motion has died out
AT_REST = (DECAYED, DAMPED)
#: fewest samples after the pulse that a verdict is taken on
MIN_SAMPLES = 32
#: cycles of v_z whose per-cycle amplitude must not rise for a hold to count as decayed
GROWTH_CYCLES = 4
#: cycles of v_z over which an LCO's amplitude (``tip_vz_amplitude``) is measured
AMPLITUDE_CYCLES = 3
TIP_CHANNELS = ("tip_uz", "tip_vz", "tip_ux", "tip_uy")


@dataclass(frozen=True)
class Verdict:
    """What a hold is (``state``: decayed, damped, lco or transient) and why."""

    state: str
    reason: str

    @property
    def steady(self) -> bool:
        """Whether the hold may end here."""
        return self.state in STEADY


def judged_record(t: np.ndarray, tips: dict, t_settled: float, disturbance_s: float,
                  channels=TIP_CHANNELS) -> tuple[np.ndarray, dict] | None:
    """The record a verdict looks at: the samples of ``t`` (n,) s and of the tip
    ``channels`` (each (n,)) from the end of the pulse (``t_settled``, the end of the
    speed change, plus ``disturbance_s``) on, resampled onto the base step: (t_u, {name:
    (m,)}); None when fewer than :data:`MIN_SAMPLES` samples are left."""
    after = t >= t_settled + disturbance_s - 1e-12
    if after.sum() < MIN_SAMPLES:
        return None
    ta = t[after]
    resampled = {}
    for name in channels:
        ta_u, resampled[name] = pp.resample_uniform(ta, tips[name][after])
    return ta_u, resampled


def verdict(t: np.ndarray, uz: np.ndarray, vz: np.ndarray, options, from_lco: bool = False,
            *, damping_ratio=None) -> Verdict:
    """The verdict on a hold's :func:`judged_record` (t (m,) s uniform, tip u_z (m,) m,
    tip v_z (m,) m/s) under ``options`` (:class:`~master.experiments.ramp.RampOptions`:
    ``decay_floor_vz``, ``lco_change``, ``lco_cycles``, ``lco_floor_vz``,
    ``damped_zeta``); ``from_lco``: the hold started in the LCO of the speed before.

    ``damping_ratio``: the fitted damping of the tip deflection where the caller has it
    (:func:`summarize_point`, from :func:`master.signals.speed_point`); else
    it is fitted here, the same way, when the rule needs it (a decayed record)."""
    try:
        state = pp.steady_state(t, vz, decay_floor=options.decay_floor_vz,
                                lco_change=options.lco_change, min_cycles=options.lco_cycles)
    except pp.PostprocessError as err:
        return Verdict(TRANSIENT, str(err))
    if state.verdict == TRANSIENT:
        if not from_lco:
            damped = _damped(t, uz, vz, options)
            if damped is not None and damped.damped:
                return Verdict(DAMPED, damped.reason)
        return Verdict(TRANSIENT, state.reason)
    if state.verdict == DECAYED:
        if _growing(t, vz):
            return Verdict(TRANSIENT, state.reason + "; but the tip velocity grows")
        if damping_ratio is None:
            damping_ratio = _fitted_damping(t, uz)
        if (damping_ratio or 0.0) < 0.0:
            return Verdict(TRANSIENT, state.reason + "; but the fitted mode grows")
        return Verdict(DECAYED, state.reason)
    amplitude = lco_amplitude(t, vz)
    if amplitude is None or min(amplitude, state.amplitude) < options.lco_floor_vz:
        return Verdict(TRANSIENT, state.reason + f"; but the amplitude is below the LCO "
                                                 f"floor {options.lco_floor_vz:g} m/s")
    return Verdict(LCO, state.reason)


def lco_amplitude(t: np.ndarray, vz: np.ndarray) -> float | None:
    """The mean amplitude of the last :data:`AMPLITUDE_CYCLES` cycles of v_z (m/s), as
    :func:`master.signals.speed_point` reports it; None where it has fewer."""
    found = safely(pp.lco_amplitude, t, vz, n_cycles=AMPLITUDE_CYCLES)
    return None if found is None else found.amplitude


def summarize_point(t: np.ndarray, tips: dict, U: float, branch: str, thickness: float,
                    t_start: float, options, iterations: np.ndarray,
                    rejections: np.ndarray, from_lco: bool = False,
                    transition: float = 0.0) -> dict:
    """The summary of one speed hold (the keys of an ``aefmu ramp --json`` point, plus
    ``state``, ``steady_reason``, ``inplane_component``, ``tip_vz_harmonics``,
    ``damping_from``, ``damping_amplitude``, ``landau_saturation``, ``t_start``,
    ``transition_s`` and ``t_end``).

    The samples after the speed change (``transition`` s from ``t_start``) and the
    disturbance pulse that follows it are resampled onto the base step first: rejected
    steps leave a record with halved steps in places. ``state`` is the :func:`verdict`
    on them; ``from_lco``: the hold started in the LCO of the speed before (the previous
    point's state), so it is not called damped (see the module docstring).
    """
    point = {"U": U, "branch": branch, "state": TRANSIENT, "steady_reason": "too short",
             "mean_tip_uz": None, "tip_vz_amplitude": None, "tip_uz_amplitude_over_h": None,
             "frequency_hz": None, "inplane_frequency_hz": None, "inplane_component": None,
             "tip_vz_harmonics": None, "damping_ratio": None, "damping_from": None,
             "damping_amplitude": None, "landau_saturation": None,
             "subiterations_mean": float(np.mean(iterations)) if len(iterations) else None,
             "rejected_steps": int(np.sum(rejections)), "t_start": t_start,
             "transition_s": transition, "t_end": float(t[-1]) if len(t) else t_start}
    record = judged_record(t, tips, t_start + transition, options.disturbance_s)
    if record is None:
        return point
    ta_u, channels = record
    try:
        numbers = pp.speed_point(ta_u, channels["tip_uz"], channels["tip_vz"],
                                 channels["tip_ux"], channels["tip_uy"], thickness,
                                 vz_floor=options.decay_floor_vz,
                                 lco_change=options.lco_change,
                                 min_cycles=options.lco_cycles)
    except pp.PostprocessError as err:
        point["steady_reason"] = str(err)
        return point
    found = numbers.pop("verdict")
    point.update(numbers)
    judged = verdict(ta_u, channels["tip_uz"], channels["tip_vz"], options, from_lco,
                     damping_ratio=point["damping_ratio"])
    point["state"], point["steady_reason"] = judged.state, judged.reason
    if found == LCO and judged.state != LCO:       # near-neutral and small: not an LCO
        point["tip_vz_amplitude"] = point["tip_uz_amplitude_over_h"] = None
        point["tip_vz_harmonics"] = None
    return point


def starts_in_lco(points: list[dict]) -> bool:
    """Whether the next hold starts in a limit cycle: the last hold's state."""
    return bool(points) and points[-1]["state"] == LCO


def _damped(t: np.ndarray, uz: np.ndarray, vz: np.ndarray,
            options) -> pp.DampedResponse | None:
    """:func:`master.signals.damped_response` of a hold's uniformly resampled tip
    records after the pulse; None where the rule is off or the record too short."""
    if options.damped_zeta is None:
        return None
    return safely(pp.damped_response, t, uz, vz, zeta_min=options.damped_zeta,
                 cycles=options.lco_cycles)


def _growing(t: np.ndarray, y: np.ndarray, cycles: int = GROWTH_CYCLES) -> bool:
    """Whether the per-cycle amplitude of the last ``cycles`` cycles grows."""
    peaks = safely(pp.cycle_peaks, t, y)
    if peaks is None or peaks.amplitude.size < 3:
        return False
    return pp.amplitude_change_per_cycle(peaks.amplitude[-cycles:]) > 0.0


def _fitted_damping(t: np.ndarray, uz: np.ndarray) -> float | None:
    """The damping ratio of the critical pole of the pencil fit of the whole record, as
    :func:`master.signals.speed_point` finds it for a decayed record."""
    fit = safely(pp.fit_damping, t, uz)
    mode = None if fit is None else pp.critical_pole(fit)
    return None if mode is None else mode.damping_ratio


def safely(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, or None (logged) where the signal cannot give it (a
    :class:`~master.signals.PostprocessError`: too short, flat, no cycles...)."""
    try:
        return fn(*args, **kwargs)
    except pp.PostprocessError as err:
        log.info("%s: %s", fn.__name__, err)
        return None
