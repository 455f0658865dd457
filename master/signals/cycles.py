"""Cycles of an oscillating record: its extrema and the amplitude, period and mean of each
cycle (:func:`cycle_peaks`), the verdict on its end (:func:`steady_state`, the ramp's "hold
until steady": decayed, limit cycle or transient), the relative amplitude change per cycle
(:func:`amplitude_change_per_cycle`), the amplitude of a limit cycle
(:func:`lco_amplitude`) and the part of a growing record before it saturates
(:func:`growth_window`).

t (n,) s, strictly increasing, need not be uniform; y (n,) in any unit. The amplitude of a
cycle is half its peak-to-peak excursion, in the unit of y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from master.signals.prepare import (PostprocessError, _noise_dominated, _positive, _signal,
                                    _uniform_step, noise_level)
from master.signals.spectrum import dominant_frequency


@dataclass(frozen=True)
class CyclePeaks:
    """Extrema and cycles of an oscillating signal (units: s, and the unit of y).

    A cycle runs from one maximum to the next; n_c = max(n_max - 1, 0) cycles.
    ``amplitude[k]`` is half the drop from the mean of the cycle's two maxima to its
    minimum; ``mean[k]`` the midpoint between them; ``time[k]`` the time of the minimum.
    """

    t_max: np.ndarray       # (n_max,) s, times of the maxima (sub-sample, parabolic)
    y_max: np.ndarray       # (n_max,) values at the maxima
    t_min: np.ndarray       # (n_min,) s
    y_min: np.ndarray       # (n_min,)
    time: np.ndarray        # (n_c,) s, centre (minimum) of each cycle
    amplitude: np.ndarray   # (n_c,) half peak-to-peak
    period: np.ndarray      # (n_c,) s, time between the two maxima
    mean: np.ndarray        # (n_c,) centre line of each cycle
    hysteresis: float       # the excursion (unit of y) that confirmed an extremum

    @property
    def n_cycles(self) -> int:
        return int(self.amplitude.size)


def _confirmed_extrema(v: np.ndarray, delta: float, relative: float = 0.0
                       ) -> tuple[list[int], list[int]]:
    """Indices of maxima and minima of v (n,) confirmed by a reversal of more than delta,
    and, once a swing (a maximum and a minimum) is known, of more than ``relative`` times
    the latest swing: ripple on a non-sinusoidal waveform (harmonics, a weak high-frequency
    mode) makes small local extrema inside a swing, which this does not count as cycles.

    Extrema alternate. The last, unconfirmed extremum is not returned.
    """
    # only local extrema of the samples can be confirmed extrema: scan those
    d = np.diff(v)
    cand = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1])) + 1
    cand = np.concatenate(([0], cand, [v.size - 1]))
    maxima, minima = [], []
    hi_i = lo_i = cand[0]
    hi = lo = v[cand[0]]
    looking_for_max = None            # undecided until the first reversal
    threshold = delta
    for i in cand[1:]:
        x = v[i]
        if x > hi:
            hi, hi_i = x, i
        if x < lo:
            lo, lo_i = x, i
        if looking_for_max is not False and x < hi - threshold:
            maxima.append(hi_i)
            if minima:
                threshold = max(delta, relative * (v[hi_i] - v[minima[-1]]))
            lo, lo_i = x, i
            looking_for_max = False
        elif looking_for_max is not True and x > lo + threshold:
            minima.append(lo_i)
            if maxima:
                threshold = max(delta, relative * (v[maxima[-1]] - v[lo_i]))
            hi, hi_i = x, i
            looking_for_max = True
    return maxima, minima


def _refine(t: np.ndarray, y: np.ndarray, idx: np.ndarray, half_width: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """Sub-sample (time, value) of extrema at sample indices idx (k,).

    A quartic fitted by least squares to the 2·half_width+1 samples around each extremum
    (half_width >= 2; interpolating when half_width = 2), its vertex found by Newton's
    method from the vertex of the quadratic part. Falls back to the sample where the
    vertex leaves the window, and where the window runs past either end of the record
    (too few distinct samples for the quartic).
    """
    if idx.size == 0:
        return np.empty(0), np.empty(0)
    w = np.arange(-half_width, half_width + 1)
    win = np.clip(idx[:, None] + w[None, :], 0, t.size - 1)          # (k, 2w+1)
    tc = t[idx][:, None]
    tau = t[win] - tc
    scale = np.max(np.abs(tau), axis=1, keepdims=True)
    scale[scale == 0.0] = 1.0
    s = tau / scale                                                   # (k, 2w+1) in [-1, 1]
    basis = s[..., None] ** np.arange(5)                              # (k, 2w+1, 5)
    ata = np.einsum("kni,knj->kij", basis, basis)
    aty = np.einsum("kni,kn->ki", basis, y[win])
    clipped = (idx < half_width) | (idx > t.size - 1 - half_width)
    ata[clipped], aty[clipped] = np.eye(5), 0.0                       # c = 0: keep the sample
    c = np.linalg.solve(ata, aty[..., None])[..., 0]                  # (k, 5)
    t_out, y_out = t[idx].astype(float), y[idx].astype(float)
    ok = np.abs(c[:, 2]) > 0.0
    v = np.where(ok, -c[:, 1] / np.where(ok, 2.0 * c[:, 2], 1.0), 0.0)
    for _ in range(8):                                                # Newton on p'(v) = 0
        d1 = c[:, 1] + v * (2 * c[:, 2] + v * (3 * c[:, 3] + v * 4 * c[:, 4]))
        d2 = 2 * c[:, 2] + v * (6 * c[:, 3] + v * 12 * c[:, 4])
        step = np.where(d2 != 0.0, d1 / np.where(d2 != 0.0, d2, 1.0), 0.0)
        v = np.clip(v - step, -2.0, 2.0)
    ok &= np.abs(v) <= 1.0
    value = c[:, 0] + v * (c[:, 1] + v * (c[:, 2] + v * (c[:, 3] + v * c[:, 4])))
    t_out[ok] = tc[ok, 0] + v[ok] * scale[ok, 0]
    y_out[ok] = value[ok]
    return t_out, y_out


#: a reversal confirms an extremum only beyond this fraction of the latest swing
RIPPLE_FRACTION = 0.25
#: cycles are found on the signal low-passed at this multiple of its dominant frequency
SEGMENT_CUTOFF = 1.5


def _fundamental_extrema(t: np.ndarray, y: np.ndarray, relative: float
                         ) -> tuple[list[int], list[int]] | None:
    """Maxima and minima of y (indices) found cycle by cycle on the dominant motion: the
    extrema of y low-passed (zero-phase, 4th-order Butterworth) at SEGMENT_CUTOFF × its
    dominant frequency f0 locate the cycles, and each is the extremum of y itself within a
    quarter period of there. Ripple of any size (harmonics, a weaker mode at a higher
    frequency) then cannot make cycles. None where it does not apply: non-uniform
    sampling, a record too short for a dominant frequency, or f0 near the Nyquist limit."""
    import scipy.signal

    if t.size < 32:
        return None
    try:
        dt = _uniform_step(t)
        f0 = dominant_frequency(t, y)
    except PostprocessError:
        return None
    fs = 1.0 / dt
    if not (f0 > 0.0 and SEGMENT_CUTOFF * f0 < 0.4 * fs):
        return None
    sos = scipy.signal.butter(4, SEGMENT_CUTOFF * f0, fs=fs, output="sos")
    # odd padding, anchored at the ends, over a few impulse-response lengths
    pad = min(y.size - 1, int(4 * fs / (SEGMENT_CUTOFF * f0)))
    smooth = scipy.signal.sosfiltfilt(sos, y, padlen=pad)
    span = float(np.ptp(smooth))
    if span == 0.0:
        return None
    delta = max(8.0 * noise_level(smooth), 1e-9 * span)
    smax, smin = _confirmed_extrema(smooth, delta, relative)
    q = max(1, int(round(0.25 * fs / f0)))

    def nearest(indices, pick):
        out = []
        for i in indices:
            lo, hi = max(0, i - q), min(y.size, i + q + 1)
            out.append(lo + int(pick(y[lo:hi])))
        return out

    return nearest(smax, np.argmax), nearest(smin, np.argmin)


def cycle_peaks(t, y, *, hysteresis: float | None = None,
                half_width: int | None = None,
                ripple_fraction: float = RIPPLE_FRACTION) -> CyclePeaks:
    """Maxima, minima and per-cycle amplitude, period and mean of an oscillating signal.

    t (n,) s, strictly increasing (need not be uniform); y (n,). An extremum counts once the
    signal has turned back from it by more than ``hysteresis`` (unit of y; default 8× the
    noise level of :func:`noise_level`, at least 1e-9 of the range of y), so noise and a
    nonzero or drifting mean do not make spurious peaks; after the first swing, also by
    more than ``ripple_fraction`` of the latest swing (peak to peak), so the ripple of a
    non-sinusoidal waveform (a large-amplitude LCO's harmonics, a weak high-frequency mode)
    does not make spurious cycles, while a decay of up to ~75 % per half cycle is still
    followed. On a uniformly sampled record the cycles are first located on the dominant
    motion (:func:`_fundamental_extrema`: the signal low-passed at 1.5× its dominant
    frequency), each extremum then being that of the signal itself within a quarter
    period, so ripple of any size cannot make cycles. Extrema on the first or last sample
    are dropped (they are the record's ends). Each extremum is refined by a quartic
    fitted to the 2·half_width+1 samples around it: by default through 5 samples on a
    smooth signal, and by least squares over 1/16 of a period each side where white noise
    dominates the signal's third differences. On a clean sinusoid the amplitude error is
    1.4e-4 relative at 10 samples per period, 3e-6 at 20, ~1e-8 at 30–50, 1e-11 at 120
    (measured in tests/signals/test_cycles.py).
    """
    t, y = _signal(t, y)
    span = float(np.ptp(y))
    sigma = noise_level(y)
    if hysteresis is None:
        delta = max(8.0 * sigma, 1e-9 * span)
    else:
        delta = _positive("hysteresis", hysteresis, allow_zero=True)
    empty = np.empty(0)
    if span == 0.0:
        return CyclePeaks(empty, empty, empty, empty, empty, empty, empty, empty, delta)
    if not (isinstance(ripple_fraction, (int, float)) and 0.0 <= ripple_fraction < 1.0):
        raise PostprocessError(f"ripple_fraction = {ripple_fraction!r}: must lie in [0, 1)")
    found = _fundamental_extrema(t, y, float(ripple_fraction))
    imax, imin = found if found is not None else _confirmed_extrema(
        y, delta, float(ripple_fraction))
    imax = np.array([i for i in imax if 0 < i < y.size - 1], dtype=int)
    imin = np.array([i for i in imin if 0 < i < y.size - 1], dtype=int)
    if half_width is None:
        spacing = np.median(np.diff(imax)) if imax.size > 1 else 0.0
        half_width = max(2, int(round(spacing / 16.0))) if _noise_dominated(y) else 2
    else:
        half_width = int(_positive("half_width", half_width, integer=True))
        if half_width < 2:
            raise PostprocessError(f"half_width must be >= 2: got {half_width}")
    t_max, y_max = _refine(t, y, imax, half_width)
    t_min, y_min = _refine(t, y, imin, half_width)
    if t_max.size < 2:
        return CyclePeaks(t_max, y_max, t_min, y_min, empty, empty, empty, empty, delta)
    # the one minimum between two consecutive maxima (extrema alternate)
    j = np.searchsorted(t_min, t_max[:-1], side="right")
    valid = (j < t_min.size)
    valid[valid] &= t_min[j[valid]] < t_max[1:][valid]
    k = np.flatnonzero(valid)
    j = j[k]
    top = 0.5 * (y_max[k] + y_max[k + 1])
    return CyclePeaks(t_max=t_max, y_max=y_max, t_min=t_min, y_min=y_min, time=t_min[j],
                      amplitude=0.5 * (top - y_min[j]), period=t_max[k + 1] - t_max[k],
                      mean=0.5 * (top + y_min[j]), hysteresis=delta)


# --------------------------------------------------------------------------- steady state

DECAYED, DAMPED, LCO, TRANSIENT = "decayed", "damped", "lco", "transient"


@dataclass(frozen=True)
class SteadyState:
    """Verdict on the end of a record, and the numbers behind it (unit of y, s)."""

    verdict: str                     # "decayed" | "lco" | "transient"
    amplitude: float                 # half the range of y over the last cycle to the end
    change_per_cycle: float | None   # relative amplitude change per cycle, last cycles
    n_cycles: int                    # complete cycles found in the record
    period: float | None             # s, mean period of the last cycles
    mean: float                      # centre line over the last cycle(s)
    reason: str


def steady_state(t, y, *, decay_floor: float, lco_change: float,
                 min_cycles: int = 3) -> SteadyState:
    """Classify the end of a record t (n,) s, y (n,) as decayed, limit cycle or transient.

    - ``decayed``: half the range of y from the start of the last complete cycle to the
      end (the last half of the record when no cycle is complete) is below
      ``decay_floor`` (absolute, unit of y);
    - ``lco``: over the last ``min_cycles`` cycles (>= 2) the amplitude changes by less
      than ``lco_change`` (a fraction, e.g. 0.01) per cycle, from a least-squares line
      through log amplitude against cycle number;
    - ``transient``: otherwise (growing, decaying above the floor, or too few cycles).

    A slow decay that changes less than ``lco_change`` per cycle counts as a limit cycle:
    choose ``lco_change`` below the smallest decay per cycle that should count as decay.
    (The ramp's fourth verdict, ``damped``, is :func:`damped_response`.)
    """
    t, y = _signal(t, y)
    floor = _positive("decay_floor", decay_floor)
    change_tol = _positive("lco_change", lco_change)
    m = int(_positive("min_cycles", min_cycles, integer=True))
    if m < 2:
        raise PostprocessError(f"min_cycles must be >= 2: got {min_cycles!r}")
    peaks = cycle_peaks(t, y)
    n = peaks.n_cycles
    if n >= 1:
        start = peaks.t_max[-2] if peaks.t_max.size >= 2 else t[0]
        tail = y[t >= start]
    else:
        tail = y[t >= t[0] + 0.5 * (t[-1] - t[0])]
    amplitude = 0.5 * float(np.ptp(tail))
    period = float(np.mean(peaks.period[-m:])) if n else None
    mean = float(np.mean(peaks.mean[-m:])) if n else float(np.mean(tail))
    if amplitude < floor:
        return SteadyState(DECAYED, amplitude, None, n, period, mean,
                           f"amplitude {amplitude:.3g} below the floor {floor:.3g}")
    if n < m:
        return SteadyState(TRANSIENT, amplitude, None, n, period, mean,
                           f"{n} complete cycles, {m} needed to judge a limit cycle")
    a = peaks.amplitude[-m:]
    change = amplitude_change_per_cycle(a)
    if abs(change) < change_tol:
        return SteadyState(LCO, amplitude, change, n, period, mean,
                           f"amplitude changes {change:+.2%} per cycle over the last {m} "
                           f"cycles (limit {change_tol:.2%})")
    word = "grows" if change > 0 else "decays"
    return SteadyState(TRANSIENT, amplitude, change, n, period, mean,
                       f"amplitude {word} {abs(change):.2%} per cycle over the last {m} "
                       f"cycles (limit {change_tol:.2%})")


def amplitude_change_per_cycle(a: np.ndarray) -> float:
    """Relative change per cycle of the amplitudes a (k >= 2,) from a least-squares line
    through log a against cycle number."""
    slope = np.polyfit(np.arange(a.size, dtype=float), np.log(np.maximum(a, 1e-300)), 1)[0]
    return float(np.expm1(slope))


# --------------------------------------------------------------------------- LCO amplitude

@dataclass(frozen=True)
class LcoAmplitude:
    """The last steady cycles of a record (unit of y, s, Hz)."""

    amplitude: float      # mean half peak-to-peak over the cycles used
    mean: float           # mean centre line over the cycles used
    period: float         # s
    frequency_hz: float   # 1/period
    n_cycles: int         # cycles used
    spread: float         # (max - min)/mean of the per-cycle amplitudes used


def lco_amplitude(t, y, *, n_cycles: int = 3) -> LcoAmplitude:
    """Amplitude, mean and period of the last ``n_cycles`` complete cycles of y.

    t (n,) s, y (n,): call it once with the tip velocity (amplitude in m/s, the paper's
    Figs. 5–9) and once with the tip deflection (amplitude and mean tip deflection in m).
    Raises PostprocessError when the record has fewer complete cycles.
    """
    m = int(_positive("n_cycles", n_cycles, integer=True))
    peaks = cycle_peaks(t, y)
    if peaks.n_cycles < m:
        raise PostprocessError(f"the record holds {peaks.n_cycles} complete cycles: "
                               f"n_cycles = {m} requested")
    a = peaks.amplitude[-m:]
    period = float(np.mean(peaks.period[-m:]))
    amp = float(np.mean(a))
    return LcoAmplitude(amplitude=amp, mean=float(np.mean(peaks.mean[-m:])), period=period,
                        frequency_hz=1.0 / period, n_cycles=m,
                        spread=float(np.ptp(a) / amp) if amp > 0 else 0.0)


def growth_window(t, y, *, max_fraction: float = 0.5) -> slice:
    """Samples of a growing record before its amplitude reaches max_fraction of its maximum.

    t (n,) s, y (n,). For a record that grows toward a limit cycle, the damping fitted on
    this window is the small-amplitude (linear) one; the saturation beyond it is not an
    exponential. A record whose per-cycle amplitude does not grow returns slice(0, n).
    """
    t, y = _signal(t, y)
    frac = _positive("max_fraction", max_fraction)
    if frac > 1.0:
        raise PostprocessError(f"max_fraction must be in (0, 1]: got {max_fraction!r}")
    peaks = cycle_peaks(t, y)
    a = peaks.amplitude
    if a.size < 2 or a[-1] <= a[0]:
        return slice(0, t.size)
    above = np.flatnonzero(a >= frac * a.max())
    return slice(0, int(np.searchsorted(t, peaks.time[above[0]], side="right")))
