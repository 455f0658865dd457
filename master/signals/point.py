"""The summary of one hold of a ramp: :func:`speed_point` gathers the numbers of one speed
from its tip signals (verdict, amplitudes, frequencies, damping) under the keys of
``aefmu ramp --json``.
"""

from __future__ import annotations

import logging

import numpy as np

from master.signals.cycles import (LCO, TRANSIENT, CyclePeaks, cycle_peaks, growth_window,
                                   lco_amplitude, steady_state)
from master.signals.damping import critical_pole, fit_damping, landau_fit, linear_growth
from master.signals.prepare import _or_none, _positive, _signal, _uniform_step
from master.signals.spectrum import dominant_frequency, harmonic_amplitudes

log = logging.getLogger(__name__)


def _tail(t: np.ndarray, peaks: CyclePeaks, n_cycles: int) -> np.ndarray:
    """Boolean mask (n,) of the last n_cycles cycles (all of t when there are fewer)."""
    if peaks.t_max.size > n_cycles:
        return t >= peaks.t_max[-(n_cycles + 1)]
    return np.ones(t.size, bool)


def speed_point(t, tip_uz, tip_vz, tip_ux, tip_uy, thickness: float, *,
                vz_floor: float, lco_change: float, min_cycles: int = 3,
                n_cycles: int = 3, spectrum_cycles: int = 10) -> dict:
    """The numbers of one speed of a ramp, keyed as a point of ``aefmu ramp --json``.

    t (n,) s uniformly sampled over the dwell at this speed; tip_uz, tip_ux, tip_uy (n,) m;
    tip_vz (n,) m/s; thickness h (m). The verdict is :func:`steady_state` of the tip
    velocity (no static offset) with the floor ``vz_floor`` m/s. Returns a dict with

    - ``verdict``, ``steady_reason``: the verdict and why;
    - ``mean_tip_uz`` (m): centre line of u_z over the last ``n_cycles`` cycles;
    - ``tip_vz_amplitude`` (m/s), ``tip_uz_amplitude_over_h`` (–): over the last
      ``n_cycles`` cycles, only for a limit cycle (None otherwise);
    - ``frequency_hz``: dominant frequency of u_z over the last ``spectrum_cycles`` cycles
      for a limit cycle; the fitted mode's frequency otherwise;
    - ``inplane_frequency_hz``: dominant frequency of the larger in-plane tip motion
      (u_x or u_y) over the same cycles, limit cycles only;
    - ``inplane_component``: "ux" or "uy", the one used;
    - ``tip_vz_harmonics`` (m/s): amplitudes of the first three harmonics of v_z at
      ``frequency_hz`` over the last ``n_cycles`` cycles (:func:`harmonic_amplitudes`),
      limit cycles only; the first is the LCO's own 16 Hz motion, the peak amplitude
      adds what rides on it;
    - ``damping_ratio``: for a dwell whose tip deflection grows by half or more toward a
      limit cycle, the zero-amplitude limit of its growth (:func:`landau_fit`), and its
      frequency ``frequency_hz`` unless it ends in a limit cycle, except where that growth
      is linear over both halves of the dwell (:func:`linear_growth`); otherwise the
      matrix-pencil fit of the tip deflection over the part of the dwell before its
      amplitude reaches 0.2 of its maximum for a limit cycle whose growth is not linear
      (:func:`growth_window`), over the whole dwell otherwise; the pole of
      :func:`critical_pole`; None when no lightly damped oscillatory mode is found;
    - ``damping_from``: "landau" or "pencil", which of the two gave ``damping_ratio``
      (None without one);
    - ``damping_amplitude`` (m): the mean cycle amplitude of u_z over the samples the
      pencil fitted (None otherwise): a finite-amplitude damping departs from the linear
      one by about l·A²/ω, with l the Landau saturation of a growing hold;
    - ``landau_saturation`` (1/(m² s)): that l, for a Landau fit (None otherwise).

    A value that cannot be found is None, and the reason is logged at INFO level.
    """
    t, uz = _signal(t, tip_uz, name="tip_uz")
    vz = _signal(t, tip_vz, name="tip_vz")[1]
    ux = _signal(t, tip_ux, name="tip_ux")[1]
    uy = _signal(t, tip_uy, name="tip_uy")[1]
    _uniform_step(t)
    h = _positive("thickness", thickness)
    state = steady_state(t, vz, decay_floor=vz_floor, lco_change=lco_change,
                         min_cycles=min_cycles)
    peaks_uz = cycle_peaks(t, uz)
    if peaks_uz.n_cycles:
        mean_uz = float(np.mean(peaks_uz.mean[-n_cycles:]))
    else:
        mean_uz = float(np.mean(uz[t >= t[0] + 0.5 * (t[-1] - t[0])]))
    # for a response that has settled into a limit cycle, only its small-amplitude growth
    # is linear; a decay, or a growth still on its way, is fitted whole
    # (a dwell that starts at a finite amplitude, or saturates, is not one exponential:
    # the zero-amplitude limit of its growth is)
    # (and a growth that the pencil finds linear over both halves is fitted whole: what
    # slows it is the decay of the other modes a pulse excites, not saturation)
    mode = landau = amplitude = None
    linear = False
    if state.verdict in (LCO, TRANSIENT):
        landau = _or_none("zero-amplitude growth", landau_fit, t, uz)
        if landau is not None and linear_growth(t, uz):
            log.info("the growth is linear over both halves of the dwell (the Landau "
                     "fit's damping %.4f set aside)", landau.damping_ratio)
            landau, linear = None, True
        mode = landau
    damping_from = "landau" if mode is not None else None
    if mode is None:
        window = (growth_window(t, uz, max_fraction=0.2) if state.verdict == LCO
                  and not linear else slice(None))
        fit = _or_none("damping fit", fit_damping, t[window], uz[window])
        mode = None if fit is None else critical_pole(fit)
        damping_from = None if mode is None else "pencil"
        cycles = peaks_uz.amplitude[(peaks_uz.time >= t[window][0])
                                    & (peaks_uz.time <= t[window][-1])]
        amplitude = float(np.mean(cycles)) if mode is not None and cycles.size else None
    point = {"verdict": state.verdict, "steady_reason": state.reason,
             "mean_tip_uz": mean_uz, "tip_vz_amplitude": None,
             "tip_uz_amplitude_over_h": None,
             "frequency_hz": mode.frequency_hz if mode else None,
             "inplane_frequency_hz": None, "inplane_component": None,
             "tip_vz_harmonics": None,
             "damping_ratio": mode.damping_ratio if mode else None,
             "damping_from": damping_from, "damping_amplitude": amplitude,
             "landau_saturation": None if landau is None else landau.saturation}
    if state.verdict != LCO:
        return point
    v_amp = _or_none("tip v_z amplitude", lco_amplitude, t, vz, n_cycles=n_cycles)
    u_amp = _or_none("tip u_z amplitude", lco_amplitude, t, uz, n_cycles=n_cycles)
    # cycles counted on u_z: at large amplitude v_z carries harmonics whose extra peaks
    # would make the spectrum's window too short for the fundamental
    tail = _tail(t, cycle_peaks(t, uz), spectrum_cycles)
    inplane = max((("ux", ux), ("uy", uy)), key=lambda c: float(np.std(c[1][tail])))
    point.update(
        tip_vz_amplitude=v_amp.amplitude if v_amp else None,
        tip_uz_amplitude_over_h=u_amp.amplitude / h if u_amp else None,
        frequency_hz=_or_none("frequency", dominant_frequency, t[tail], uz[tail]),
        inplane_frequency_hz=_or_none("in-plane frequency", dominant_frequency, t[tail],
                                      inplane[1][tail]),
        inplane_component=inplane[0])
    if point["frequency_hz"]:
        harmonics = _or_none("v_z harmonics", harmonic_amplitudes, t, vz,
                             point["frequency_hz"], n_cycles=n_cycles)
        point["tip_vz_harmonics"] = None if harmonics is None else [float(a) for a in
                                                                    harmonics]
    return point
