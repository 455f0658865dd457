"""Post-processing of oscillating time histories: cycles, steady state, frequency, damping,
limit-cycle amplitude and flutter onset.

Pure functions of numpy arrays; no FMI, no files. Signals are 1-D: ``t`` (n,) in s, strictly
increasing, and ``y`` (n,) in any unit (m for a tip deflection, m/s for a tip velocity);
amplitudes come back in the unit of ``y``. Functions that need uniform sampling
(:func:`dominant_frequency`, :func:`fit_damping`) say so and check it; a record on a
non-uniform grid (after step rejection, say) goes through :func:`resample_uniform` first.

Conventions:

- the amplitude of a cycle is half its peak-to-peak excursion;
- the damping ratio of a pole s = -ζω_n + iω_d is ζ = -Re(s)/|s|: positive for a decaying
  oscillation, negative for a growing one (toward a limit cycle above flutter);
- frequencies are in Hz; a fitted mode's ``frequency_hz`` is its damped frequency ω_d/2π,
  the one the signal shows.

Entry points: :func:`cycle_peaks`, :func:`steady_state` (the ramp's "hold until steady"),
:func:`dominant_frequency` and :func:`harmonic_amplitudes`, :func:`lco_amplitude`,
:func:`growth_window` and :func:`fit_damping`, :func:`landau_fit`,
:func:`flutter_onset_from_damping` and
:func:`flutter_onset_from_amplitude`, and :func:`speed_point`, which gathers the numbers of
one ramp speed under the keys of ``aefmu ramp --json``.

The damping fit is the matrix pencil method of Hua & Sarkar (IEEE Trans. ASSP 38, 1990),
in its SVD form (Sarkar & Pereira, IEEE Antennas Propag. Mag. 37, 1995).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from master.errors import AefmuError

log = logging.getLogger(__name__)

#: relative deviation of a step from the mean step below which a grid counts as uniform
UNIFORM_RTOL = 1e-6


class PostprocessError(AefmuError, ValueError):
    """A signal handed to post-processing is malformed or too short for what was asked."""


# --------------------------------------------------------------------------- validation

def _signal(t, y, *, min_samples: int = 3,
            name: str = "y") -> tuple[np.ndarray, np.ndarray]:
    """(t, y) as float arrays (n,), checked: 1-D, same length, finite, t increasing."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.ndim != 1:
        raise PostprocessError(f"t and {name} must be 1-D arrays: got shapes {t.shape} and "
                               f"{y.shape}")
    if t.shape != y.shape:
        raise PostprocessError(f"t and {name} must have the same length: got {t.size} and "
                               f"{y.size}")
    if t.size < min_samples:
        raise PostprocessError(f"{name} has {t.size} samples: at least {min_samples} needed")
    for label, a in (("t", t), (name, y)):
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.argmax(bad))
            raise PostprocessError(f"{label} must be finite: {label}[{i}] = {a[i]}")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        i = int(np.argmax(steps <= 0.0))
        raise PostprocessError(f"t must increase strictly: t[{i}] = {t[i]!r}, t[{i + 1}] = "
                               f"{t[i + 1]!r}")
    return t, y


def _uniform_step(t: np.ndarray) -> float:
    """The step (s) of a uniform grid t (n,); PostprocessError if it is not uniform."""
    dt = (t[-1] - t[0]) / (t.size - 1)
    worst = float(np.max(np.abs(np.diff(t) - dt)))
    if worst > UNIFORM_RTOL * dt:
        raise PostprocessError(
            f"t must be uniformly sampled: a step differs from the mean step {dt:.6g} s by "
            f"{worst:.3g} s (allowed {UNIFORM_RTOL:g} relative); use resample_uniform(t, y)")
    return float(dt)


def _positive(name: str, value, *, integer: bool = False,
              allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PostprocessError(f"{name} must be a number: got {value!r}") from None
    if not np.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise PostprocessError(f"{name} must be finite and {bound}: got {value!r}")
    if integer and v != int(v):
        raise PostprocessError(f"{name} must be an integer: got {value!r}")
    return int(v) if integer else v


def resample_uniform(t, y, dt: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Resample a record onto the uniform grid t0 + k·dt by cubic spline interpolation.

    t (n,) s, y (n,); dt in s, default the median step of t. Returns (t_u, y_u), both (m,),
    with t_u[-1] <= t[-1]. Accuracy is that of a not-a-knot cubic spline (error ~ h⁴·y'''').
    """
    from scipy.interpolate import CubicSpline

    t, y = _signal(t, y, min_samples=4)
    step = float(np.median(np.diff(t))) if dt is None else _positive("dt", dt)
    m = int(np.floor((t[-1] - t[0]) / step * (1.0 + 1e-12))) + 1
    t_u = t[0] + step * np.arange(m)
    return t_u, CubicSpline(t, y)(t_u)


def noise_level(y) -> float:
    """Robust estimate of the standard deviation of white noise on a smooth signal y (n,).

    From the third differences (a smooth signal sampled finely has small ones; white noise
    of deviation σ gives deviation σ·√20) through the median absolute deviation. A signal
    with few samples per cycle reads as noisy: the estimate is an upper bound.
    """
    y = np.asarray(y, dtype=float)
    if y.size < 8:
        return 0.0
    d3 = np.diff(y, 3)
    return float(1.4826 * np.median(np.abs(d3 - np.median(d3))) / np.sqrt(20.0))


def _noise_dominated(y: np.ndarray) -> bool:
    """Whether white noise, not the signal, makes the third differences of y (n,).

    For white noise MAD(Δ⁴y)/MAD(Δ³y) = √(70/20) ≈ 1.87; for a sinusoid sampled N times
    per period it is 2 sin(π/N) < 1.2 for N > 5.
    """
    if y.size < 16:
        return False
    d3 = np.diff(y, 3)
    d4 = np.diff(d3)
    m3 = np.median(np.abs(d3 - np.median(d3)))
    m4 = np.median(np.abs(d4 - np.median(d4)))
    return bool(m3 > 0.0 and m4 > 1.2 * m3)


# --------------------------------------------------------------------------- cycles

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
    (measured in tests/test_postprocess.py).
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


# --------------------------------------------------------------------------- frequency

def _spectrum_band(n: int, dt: float, f_min, f_max) -> tuple[float, float]:
    duration = n * dt
    lo = 2.0 / duration if f_min is None else _positive("f_min", f_min, allow_zero=True)
    hi = 0.5 / dt if f_max is None else _positive("f_max", f_max)
    if hi <= lo:
        raise PostprocessError(f"frequency band is empty: f_min = {lo:.6g} Hz, f_max = "
                               f"{hi:.6g} Hz")
    return lo, hi


def dominant_frequency(t, y, *, f_min: float | None = None,
                       f_max: float | None = None) -> float:
    """Frequency (Hz) of the strongest spectral line of y, to a small fraction of a bin.

    t (n,) s, uniformly sampled; y (n,). The mean and a linear trend are removed, a Hann
    window applied, the peak located on a 4× zero-padded FFT and then refined by maximising
    the windowed discrete-time Fourier transform |Y(f)| (bounded scalar search). Searched
    band: [f_min, f_max], default [2/T, Nyquist] with T the record length (the lowest
    bins hold the window's leakage of the trend). The peak is refined by a Hann-weighted
    least-squares fit of a line plus one sinusoid, maximised over the frequency. On a
    sinusoid plus a linear trend the result is exact to ~1e-8 relative with 3 or more cycles
    in the record (measured in tests/test_postprocess.py); a damped or growing sinusoid or
    a second line within a few bins 1/T biases it by a small part of a bin. Raises
    PostprocessError when the band holds no line.
    """
    from scipy.optimize import minimize_scalar

    t, y = _signal(t, y, min_samples=8)
    dt = _uniform_step(t)
    n = t.size
    lo, hi = _spectrum_band(n, dt, f_min, f_max)
    tau = t - t[0]
    trend = np.polyfit(tau, y, 1)
    yw = (y - np.polyval(trend, tau)) * np.hanning(n)
    if not np.any(yw):
        raise PostprocessError("y has no oscillation (constant or linear): no frequency")
    n_fft = 1 << int(np.ceil(np.log2(4 * n)))
    mag = np.abs(np.fft.rfft(yw, n_fft))
    f = np.fft.rfftfreq(n_fft, dt)
    band = np.flatnonzero((f >= lo) & (f <= hi))
    if band.size == 0:
        raise PostprocessError(f"no FFT bin between f_min = {lo:.6g} Hz and f_max = "
                               f"{hi:.6g} Hz (record {n * dt:.6g} s, step {dt:.6g} s)")
    k = band[np.argmax(mag[band])]
    if (k == band[0] and k > 0 and mag[k - 1] > mag[k]) or (
            k == band[-1] and k + 1 < f.size and mag[k + 1] > mag[k]):
        raise PostprocessError(
            f"the strongest line lies outside [{lo:.6g}, {hi:.6g}] Hz (record "
            f"{n * dt:.6g} s): too short a record for its frequency, or the band is wrong")
    df = f[1] - f[0]
    # refine: weighted least squares of a line plus one sinusoid, weights the Hann window;
    # maximise the energy the fit explains (variable projection over f). The line is
    # fitted jointly, so a trend does not leak into the sinusoid; the window keeps other
    # lines out.
    w = np.hanning(n + 2)[1:-1]                        # weights, > 0 everywhere
    yc = y - np.mean(y)
    line = np.stack([np.ones(n), tau / tau[-1]])       # (2, n) fixed columns
    wline = line * w
    g_line = wline @ line.T                            # (2, 2) normal-equation blocks
    b_line = wline @ yc

    def neg_explained(freq: float) -> float:
        ph = 2.0 * np.pi * freq * tau
        trig = np.stack([np.cos(ph), np.sin(ph)])      # (2, n)
        wtrig = trig * w
        gram = np.block([[g_line, wline @ trig.T], [wtrig @ line.T, wtrig @ trig.T]])
        rhs = np.concatenate([b_line, wtrig @ yc])
        coef = np.linalg.solve(gram, rhs)
        return -float(coef @ rhs)                      # weighted energy of the fit

    res = minimize_scalar(neg_explained, bounds=(max(f[k] - 2.0 * df, 0.5 * f[k]),
                                                 f[k] + 2.0 * df),
                          method="bounded", options={"xatol": 1e-10 * max(f[k], df)})
    return float(res.x)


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


def harmonic_amplitudes(t, y, frequency_hz: float, *, n_cycles: int = 3,
                        n_harmonics: int = 3) -> np.ndarray:
    """Amplitudes (n_harmonics,) of the harmonics k f, k = 1..n_harmonics, of y over the
    last ``n_cycles`` periods 1/f of the record, by least squares on a mean plus the
    harmonics (unit of y). t (n,) s; y (n,); f in Hz, the limit cycle's frequency.

    An LCO's peak amplitude (:func:`lco_amplitude`) counts every harmonic; the first one
    is the 16 Hz cycle itself. Of a periodic y with the given f and no harmonic above
    n_harmonics the fit is exact; other content (a second frequency) shows in it by its
    leakage into the harmonics over a window of n_cycles periods."""
    t, y = _signal(t, y)
    f = _positive("frequency_hz", frequency_hz)
    m = int(_positive("n_cycles", n_cycles, integer=True))
    k = np.arange(1, int(_positive("n_harmonics", n_harmonics, integer=True)) + 1)
    window = t >= t[-1] - m / f
    if t[-1] - t[0] < m / f * (1.0 - 1e-9) or window.sum() < 4 * k.size + 2:
        raise PostprocessError(f"the record ({t[-1] - t[0]:.4g} s) is shorter than "
                               f"n_cycles = {m} periods of {f:.4g} Hz")
    tw = t[window] - t[window][0]
    phase = 2.0 * np.pi * f * tw[:, None] * k[None, :]
    basis = np.hstack([np.ones((tw.size, 1)), np.cos(phase), np.sin(phase)])
    c = np.linalg.lstsq(basis, y[window], rcond=None)[0]
    return np.hypot(c[1:k.size + 1], c[k.size + 1:])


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


# --------------------------------------------------------------------------- damping

@dataclass(frozen=True)
class Pole:
    """One exponential of a matrix-pencil model (a conjugate pair counts once)."""

    frequency_hz: float      # damped frequency Im(s)/2π, 0 for a real pole
    damping_ratio: float     # -Re(s)/|s|
    decay_rate: float        # -Re(s), 1/s (negative when growing)
    amplitude: float         # at the first sample, unit of y (2|R| for a pair)
    energy_fraction: float   # share of the model's energy over the record


@dataclass(frozen=True)
class DampingFit:
    """Dominant mode of a transient fitted by the matrix pencil method."""

    damping_ratio: float     # ζ, > 0 decaying, < 0 growing
    frequency_hz: float      # damped frequency, Hz
    decay_rate: float        # ζ·ω_n, 1/s
    amplitude: float         # at the first sample, unit of y
    poles: tuple[Pole, ...]  # every pole of the model, strongest first (dominant included)
    order: int               # model order (complex poles, pairs counting twice)
    singular_values: np.ndarray  # (k,) normalised singular values of the data matrix
    n_samples: int           # samples the pencil used (after decimation)
    decimation: int          # every decimation-th sample, after a linear-phase low-pass
    residual: float          # rms(y - model)/rms(y) on the full record


def _decimation_factor(n: int, dt: float, f_dominant: float | None, max_samples: int,
                       samples_per_period: float) -> int:
    q_size = int(np.ceil(n / max_samples))
    if f_dominant is None or f_dominant <= 0.0:
        return 1
    q_period = int(np.floor(1.0 / (f_dominant * dt * samples_per_period)))
    return max(1, min(q_size, q_period))


def _lowpass_decimate(y: np.ndarray, q: int) -> tuple[np.ndarray, int]:
    """Every q-th sample of y after a linear-phase FIR low-pass, 'valid' part only.

    An FIR filter maps a sum of damped exponentials to a sum of the same exponentials with
    new amplitudes, so the poles, hence damping and frequency, are unchanged. Returns the
    decimated samples and the index of the original sample the first one belongs to.
    """
    if q == 1:
        return y, 0
    from scipy.signal import firwin

    taps = firwin(8 * q + 1, 0.8 / q)
    filtered = np.convolve(y, taps, mode="valid")      # sample i ↔ original i + 4q
    return filtered[::q], 4 * q


def _pencil_poles(x: np.ndarray, max_order: int, sv_tol: float,
                  order: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Discrete poles z (M,) of x (N,) by the SVD matrix pencil; and the normalised
    singular values of the Hankel data matrix."""
    n = x.size
    pencil = n // 3
    hankel = np.lib.stride_tricks.sliding_window_view(x, pencil + 1)   # (N-L, L+1)
    _, s, vh = np.linalg.svd(hankel, full_matrices=False)
    s_norm = s / s[0]
    if order is None:
        # white noise spreads its singular values evenly: the median is a noise level, and
        # the largest noise value stays within ~2× of it (Marchenko–Pastur, here)
        floor = max(sv_tol, 2.5 * float(np.median(s_norm)))
        m = min(int(np.count_nonzero(s_norm > floor)), max_order, pencil)
        if m == 0:
            raise PostprocessError("no singular value stands above the noise: the record "
                                   "holds no mode to fit")
    else:
        m = int(order)
        if not 1 <= m <= pencil:
            raise PostprocessError(f"order must be in [1, {pencil}] for {n} samples: "
                                   f"got {order!r}")
    v = vh[:m].conj().T                                                # (L+1, M)
    z = np.linalg.eigvals(np.linalg.pinv(v[:-1]) @ v[1:])
    return z, s_norm


def fit_damping(t, y, *, max_order: int = 16, sv_tol: float = 1e-3,
                order: int | None = None, max_samples: int = 600,
                samples_per_period: float = 16.0, f_min: float | None = None,
                remove_mean: bool = True) -> DampingFit:
    """Damping ratio and frequency of the dominant mode of a transient (matrix pencil).

    t (n,) s, uniformly sampled; y (n,). Steps:

    1. the mean is removed (``remove_mean``); what stays of an offset is fitted by a real
       pole near z = 1 and never chosen as dominant;
    2. a long record is low-passed and decimated by an integer factor so that at most
       ``max_samples`` samples remain, but no fewer than ``samples_per_period`` per period
       of the dominant frequency (:func:`dominant_frequency`); the filter changes no pole;
    3. the SVD matrix pencil with pencil parameter N/3: the model order is the number of
       normalised singular values above both ``sv_tol`` and 2.5× their median (the noise
       level of a white-noise record), at most ``max_order``; or ``order`` when given;
    4. amplitudes by least squares on the full record; the dominant mode is the
       oscillatory pole (frequency above ``f_min``, default one cycle per record) with the
       largest energy over the record.

    Accuracy (tests/test_postprocess.py): ζ and f to ~1e-13 relative on noise-free sums of
    damped sinusoids; with white noise of 1 % of the initial amplitude on 2 s at 12.5 Hz,
    |Δζ| up to 3e-4 (ζ = 0.05), 8e-5 (ζ = 0.02), 4e-6 (ζ = -0.02). Raises
    PostprocessError when no oscillatory pole is found.
    """
    t, y = _signal(t, y, min_samples=12)
    dt = _uniform_step(t)
    m_max = int(_positive("max_order", max_order, integer=True))
    tol = _positive("sv_tol", sv_tol)
    n_cap = int(_positive("max_samples", max_samples, integer=True))
    spp = _positive("samples_per_period", samples_per_period)
    if n_cap < 12:
        raise PostprocessError(f"max_samples must be >= 12: got {max_samples!r}")
    if spp < 3.0:
        raise PostprocessError(f"samples_per_period must be >= 3: got {samples_per_period!r}")
    duration = t[-1] - t[0]
    lowest = 1.0 / duration if f_min is None else _positive("f_min", f_min, allow_zero=True)
    x = y - np.mean(y) if remove_mean else y.copy()
    scale = float(np.sqrt(np.mean(x * x)))
    if scale == 0.0:
        raise PostprocessError("y has no variation: no mode to fit")
    try:
        f_dom = dominant_frequency(t, x, f_min=lowest) if t.size > n_cap else None
    except PostprocessError:
        f_dom = None
    q = _decimation_factor(t.size, dt, f_dom, n_cap, spp)
    xd, _ = _lowpass_decimate(x / scale, q)
    if xd.size < 12:
        raise PostprocessError(f"{xd.size} samples after decimation by {q}: too few")
    dt_d = dt * q
    z, s_norm = _pencil_poles(xd, m_max, tol, order)
    s_cont = np.log(z.astype(complex)) / dt_d                          # (M,) 1/s
    # amplitudes on the full record, with the poles at the original step
    tau = (t - t[0])
    basis = np.exp(np.outer(tau, s_cont))                              # (n, M)
    r, *_ = np.linalg.lstsq(basis, x.astype(complex), rcond=None)
    model = (basis @ r).real
    residual = float(np.sqrt(np.mean((x - model) ** 2)) / scale)
    energy = np.sum(np.abs(basis * r[None, :]) ** 2, axis=0)           # (M,)
    keep = s_cont.imag >= 0.0                 # one of each conjugate pair, and real poles
    pair = s_cont.imag > 0.0
    energy_kept = np.where(pair, 2.0, 1.0) * energy
    total = float(np.sum(energy_kept[keep])) or 1.0
    poles = []
    for i in np.flatnonzero(keep)[np.argsort(-energy_kept[keep])]:
        s_i = s_cont[i]
        freq = float(s_i.imag / (2.0 * np.pi)) if pair[i] else 0.0
        ratio = float(-s_i.real / abs(s_i)) if abs(s_i) > 0.0 else 0.0
        poles.append((Pole(frequency_hz=freq, damping_ratio=ratio,
                           decay_rate=float(-s_i.real),
                           amplitude=float((2.0 if pair[i] else 1.0) * abs(r[i])),
                           energy_fraction=float(energy_kept[i] / total)), i))
    oscillatory = [(p, i) for p, i in poles if p.frequency_hz > lowest]
    if not oscillatory:
        raise PostprocessError(
            f"no oscillatory pole above {lowest:.6g} Hz among {len(poles)} fitted "
            f"(model order {z.size}); record too short or not oscillating")
    dominant, _ = oscillatory[0]
    log.debug("matrix pencil: order %d, decimation %d, %d samples, residual %.2e",
              z.size, q, xd.size, residual)
    return DampingFit(damping_ratio=dominant.damping_ratio,
                      frequency_hz=dominant.frequency_hz, decay_rate=dominant.decay_rate,
                      amplitude=dominant.amplitude, poles=tuple(p for p, _ in poles),
                      order=int(z.size), singular_values=s_norm[:max(m_max, z.size) + 4],
                      n_samples=int(xd.size), decimation=q, residual=residual)


# --------------------------------------------------------------------------- growth toward a limit cycle

@dataclass(frozen=True)
class LandauFit:
    """Zero-amplitude limit of a record growing toward a limit cycle (unit of y, s, Hz)."""

    damping_ratio: float     # -σ0/√(σ0² + ω0²), the damping of the linearised motion
    frequency_hz: float      # ω0/2π
    growth_rate: float       # σ0, 1/s: d ln A/dt extrapolated to A = 0
    saturation: float        # l = -d(d ln A/dt)/d(A²), 1/((unit of y)² s); > 0 saturates
    saturated_fraction: float  # l A²/σ0 at the largest amplitude used: 0 exponential, 1 LCO
    amplitudes: tuple[float, float]  # first and last cycle amplitude used
    n_cycles: int            # cycle-to-cycle growth rates fitted


def landau_fit(t, y, *, skip_cycles: int = 2, min_growth: float = 1.5) -> LandauFit:
    """Linear growth rate and frequency of a record growing toward a limit cycle.

    Near a Hopf bifurcation the amplitude A and phase of the critical mode obey the
    Landau (Stuart–Landau) equations d ln A/dt = σ0 - l A², dφ/dt = ω0 - c A². A hold
    that starts at a finite amplitude, or saturates within the record, does not grow as
    one exponential, and a damping fit over it (:func:`fit_damping`) returns a rate
    between σ0 and the smaller one of its largest amplitudes. Here the cycle-to-cycle
    growth rates ln(A_k+1/A_k)/(t_k+1 - t_k) and angular frequencies of
    :func:`cycle_peaks` are fitted by straight lines in A_k A_k+1; their intercepts are
    the zero-amplitude (linear) σ0 and ω0, exact for the Stuart–Landau oscillator up to
    the cycle-to-cycle differencing.

    t (n,) s; y (n,). The first ``skip_cycles`` cycles are left out (what a disturbance or
    a speed step leaves in other modes); the record must then hold at least five cycles
    and its last cycle amplitude must exceed ``min_growth`` times the first one used, or
    PostprocessError is raised: a record that does not grow has no saturation to remove.
    """
    skip = int(_positive("skip_cycles", skip_cycles, integer=True, allow_zero=True))
    growth = float(_positive("min_growth", min_growth))
    if growth <= 1.0:
        raise PostprocessError(f"min_growth must be > 1: got {min_growth!r}")
    peaks = cycle_peaks(t, y)
    a, tc = peaks.amplitude, peaks.time
    if a.size < skip + 5:
        raise PostprocessError(f"{a.size} complete cycles: {skip + 5} needed "
                               f"(skip_cycles = {skip} plus 5)")
    a, tc, period = a[skip:], tc[skip:], peaks.period[skip:]
    if not a[-1] >= growth * a[0]:
        raise PostprocessError(f"the amplitude goes from {a[0]:.3g} to {a[-1]:.3g}: it "
                               f"does not grow by min_growth = {growth:g}")
    a2 = a[1:] * a[:-1]
    rate = np.log(a[1:] / a[:-1]) / np.diff(tc)
    slope, sigma0 = np.polyfit(a2, rate, 1)
    omega = 2.0 * np.pi / (0.5 * (period[1:] + period[:-1]))
    omega0 = float(np.polyfit(a2, omega, 1)[1])
    return LandauFit(damping_ratio=float(-sigma0 / np.hypot(sigma0, omega0)),
                     frequency_hz=omega0 / (2.0 * np.pi), growth_rate=float(sigma0),
                     saturation=float(-slope),
                     saturated_fraction=float(-slope * a2.max() / sigma0),
                     amplitudes=(float(a[0]), float(a[-1])), n_cycles=int(rate.size))


def linear_growth(t, y, *, zeta_tol: float = 1e-3, zeta_rel: float = 0.1,
                  frequency_rel: float = 0.01) -> bool:
    """Whether a growing record is a linear transient: the critical poles
    (:func:`critical_pole`) of matrix-pencil fits over its first and its second half agree,
    |ζ1 - ζ2| <= zeta_tol + zeta_rel·max(|ζ1|, |ζ2|) and |f1 - f2| <= frequency_rel·f1.

    A saturating record fails this by far: its second half is closer to the limit cycle
    (ζ -0.056 over the first half, -0.004 over the second, at the paper's wing, 24 m/s,
    a 7.7 mm limit cycle on its way). A linear one passes where the Landau fit does not
    apply: a pulse that excites modes beside the critical one (a lightly damped one near
    three times its frequency, a heavily damped one below it) makes the cycle peaks grow
    ever more slowly as those modes die away, which the cycle-to-cycle growth rates read
    as saturation (ζ -0.014 from the Landau fit of a 22 m/s hold growing linearly at
    -0.0049, 0.1 to 0.16 mm). False where a half has no lightly damped mode to fit.
    """
    t, y = _signal(t, y, min_samples=24)
    mid = t.size // 2
    poles = []
    for part in (slice(None, mid), slice(mid, None)):
        fit = _or_none("half-record damping fit", fit_damping, t[part], y[part])
        pole = None if fit is None else critical_pole(fit)
        if pole is None:
            return False
        poles.append(pole)
    (z1, f1), (z2, f2) = ((p.damping_ratio, p.frequency_hz) for p in poles)
    return (abs(z1 - z2) <= zeta_tol + zeta_rel * max(abs(z1), abs(z2))
            and abs(f1 - f2) <= frequency_rel * f1)


# --------------------------------------------------------------------------- flutter onset

@dataclass(frozen=True)
class FlutterOnset:
    """Flutter speed and frequency from a ramp; ``speed`` None (with ``reason``) if none."""

    speed: float | None          # m/s
    frequency_hz: float | None
    method: str                  # "damping" | "amplitude"
    reason: str
    bracket: tuple[float | None, float] | None = None  # m/s, speeds either side
    slope: float | None = None   # amplitude method: d(A²)/dU, (unit of A)²·s/m
    residual: float | None = None  # amplitude method: rms misfit of A² / max A²
    n_points: int = 0            # points the estimate rests on


def _speed_series(U, values: dict[str, object]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """U (n,) and same-length series, as float arrays (None → NaN); U finite, > 0, distinct,
    returned sorted by U."""
    u = np.asarray(U, dtype=float)
    if u.ndim != 1 or u.size == 0:
        raise PostprocessError(f"U must be a non-empty 1-D array: got shape {u.shape}")
    if not np.all(np.isfinite(u)) or np.any(u <= 0.0):
        raise PostprocessError(f"U must be finite and > 0 m/s: got {u.tolist()}")
    if np.unique(u).size != u.size:
        raise PostprocessError(f"U must not repeat a speed (one branch at a time): got "
                               f"{u.tolist()}")
    out = {}
    for name, v in values.items():
        a = np.array([np.nan if x is None else x for x in np.atleast_1d(
            np.asarray(v, dtype=object))], dtype=float)
        if a.shape != u.shape:
            raise PostprocessError(f"{name} must have the length of U ({u.size}): got "
                                   f"{a.size}")
        if np.any(np.isinf(a)):
            raise PostprocessError(f"{name} must be finite or None/NaN: got {a.tolist()}")
        out[name] = a
    order = np.argsort(u)
    return u[order], {k: a[order] for k, a in out.items()}


def flutter_onset_from_damping(U, zeta, freq) -> FlutterOnset:
    """Speed where the fitted damping ratio first falls through zero as U increases.

    U (n,) m/s, distinct (one branch: pass the up branch); zeta (n,) damping ratios and
    freq (n,) Hz of the dominant mode; None or NaN marks a point without a fit and is
    skipped. Linear interpolation between the two bracketing points for the speed, and at
    the same fraction for the frequency. A point with zeta exactly 0 is the onset.
    """
    u, s = _speed_series(U, {"zeta": zeta, "freq": freq})
    ok = np.isfinite(s["zeta"])
    u, z, f = u[ok], s["zeta"][ok], s["freq"][ok]
    if u.size < 2:
        return FlutterOnset(None, None, "damping", f"{u.size} points with a damping fit: "
                            "2 needed", n_points=int(u.size))
    zero = np.flatnonzero(z == 0.0)
    cross = np.flatnonzero((z[:-1] > 0.0) & (z[1:] < 0.0))
    first_zero = zero[0] if zero.size and (cross.size == 0 or zero[0] <= cross[0]) else None
    if first_zero is not None:
        i = int(first_zero)
        return FlutterOnset(float(u[i]), float(f[i]) if np.isfinite(f[i]) else None,
                            "damping", f"damping ratio is zero at U = {u[i]:.6g} m/s",
                            bracket=(float(u[i]), float(u[i])), n_points=int(u.size))
    if cross.size == 0:
        sign = "positive" if np.all(z > 0) else "negative" if np.all(z < 0) else "mixed"
        return FlutterOnset(None, None, "damping",
                            f"damping ratio does not fall through zero between U = "
                            f"{u[0]:.6g} and {u[-1]:.6g} m/s (all {sign})",
                            n_points=int(u.size))
    i = int(cross[0])
    w = z[i] / (z[i] - z[i + 1])
    speed = float(u[i] + w * (u[i + 1] - u[i]))
    fi = f[i] + w * (f[i + 1] - f[i])
    return FlutterOnset(speed, float(fi) if np.isfinite(fi) else None, "damping",
                        f"damping ratio {z[i]:+.3g} at {u[i]:.6g} m/s, {z[i + 1]:+.3g} at "
                        f"{u[i + 1]:.6g} m/s", bracket=(float(u[i]), float(u[i + 1])),
                        n_points=int(u.size))


def flutter_onset_from_amplitude(U, A, *, is_lco=None, freq=None) -> FlutterOnset:
    """Onset speed from limit-cycle amplitude growth: A² = slope·(U − U_f) (supercritical Hopf).

    U (n,) m/s, distinct; A (n,) LCO amplitudes (any unit); ``is_lco`` (n,) bool marks the
    limit-cycle points (default: A finite and > 0; a decayed point has A None, NaN or 0).
    Least squares of A² on U over the LCO points; ``residual`` is the rms misfit over
    max A². ``freq`` (n,) Hz, optional: the frequency at onset is then extrapolated by a
    line through the LCO frequencies. ``bracket`` is (highest non-LCO speed below U_f, or
    None, lowest LCO speed); U_f outside it hints at a subcritical branch or a poor fit.
    """
    series = {"A": A}
    if freq is not None:
        series["freq"] = freq
    if is_lco is not None:
        mask = np.asarray(is_lco)
        if mask.dtype != bool:
            raise PostprocessError(f"is_lco must be booleans: got dtype {mask.dtype}")
        series["is_lco"] = mask.astype(float)
    u, s = _speed_series(U, series)
    a = s["A"]
    lco = (s["is_lco"] > 0.5) if is_lco is not None else (np.isfinite(a) & (a > 0.0))
    lco &= np.isfinite(a)
    n = int(np.count_nonzero(lco))
    if n < 2:
        return FlutterOnset(None, None, "amplitude",
                            f"{n} limit-cycle point{'s' if n != 1 else ''}: 2 needed",
                            n_points=n)
    ul, a2 = u[lco], a[lco] ** 2
    slope, intercept = np.polyfit(ul, a2, 1)
    if slope <= 0.0:
        return FlutterOnset(None, None, "amplitude",
                            f"A² does not grow with U over the limit cycles (slope "
                            f"{slope:.3g})", slope=float(slope), n_points=n)
    speed = float(-intercept / slope)
    residual = float(np.sqrt(np.mean((a2 - (slope * ul + intercept)) ** 2)) / a2.max())
    below = u[~lco & (u < ul.min())]
    bracket = (float(below.max()) if below.size else None, float(ul.min()))
    f_on = None
    if freq is not None:
        fl = s["freq"][lco]
        good = np.isfinite(fl)
        if np.count_nonzero(good) >= 2:
            f_on = float(np.polyval(np.polyfit(ul[good], fl[good], 1), speed))
        elif np.count_nonzero(good) == 1:
            f_on = float(fl[good][0])
    return FlutterOnset(speed, f_on, "amplitude",
                        f"A² linear in U over {n} limit cycles (U = {ul.min():.6g} to "
                        f"{ul.max():.6g} m/s)", bracket=bracket, slope=float(slope),
                        residual=residual, n_points=n)


# --------------------------------------------------------------------------- one ramp point

def _tail(t: np.ndarray, peaks: CyclePeaks, n_cycles: int) -> np.ndarray:
    """Boolean mask (n,) of the last n_cycles cycles (all of t when there are fewer)."""
    if peaks.t_max.size > n_cycles:
        return t >= peaks.t_max[-(n_cycles + 1)]
    return np.ones(t.size, bool)


def _or_none(what: str, func, *args, **kwargs):
    try:
        return func(*args, **kwargs)
    except PostprocessError as exc:
        log.info("%s not available: %s", what, exc)
        return None


def critical_pole(fit: "DampingFit", damping_limit: float = 0.2,
                  min_energy: float = 0.02) -> "Pole | None":
    """The pole that decides stability: of the oscillatory poles with |ζ| < damping_limit
    and at least ``min_energy`` of the model's energy, the most energetic one.

    The heavily damped responses a speed step or a pulse also excites (ζ ~ 0.3 here) can
    hold more energy than the mode that goes unstable; and a fit on displacement weights
    the low-frequency flutter mode over weak high-frequency ones. None if no pole
    qualifies."""
    candidates = _lightly_damped(fit, damping_limit, min_energy)
    if not candidates:
        return None
    return max(candidates, key=lambda q: q.energy_fraction)


def _lightly_damped(fit: "DampingFit", damping_limit: float, min_energy: float) -> list:
    """The oscillatory poles of ``fit`` with |ζ| < damping_limit and at least min_energy
    of the model's energy (the candidates of :func:`critical_pole`)."""
    return [q for q in fit.poles if q.frequency_hz > 0.0
            and abs(q.damping_ratio) < damping_limit and q.energy_fraction >= min_energy]


@dataclass(frozen=True)
class DampedResponse:
    """:func:`damped_response`'s verdict and the numbers behind it."""

    damped: bool
    zeta_min: float | None           # least damping ratio of the two fits (None: no mode)
    change_per_cycle: float | None   # of the velocity's amplitude, last cycles
    reason: str


def _least_damping(t: np.ndarray, y: np.ndarray, damping_limit: float,
                   min_energy: float) -> float | None:
    try:
        fit = fit_damping(t, y)
    except PostprocessError:
        return None
    zetas = [q.damping_ratio for q in _lightly_damped(fit, damping_limit, min_energy)]
    return min(zetas) if zetas else None


def damped_response(t, y, v, *, zeta_min: float, cycles: int = 8,
                    damping_limit: float = 0.2, min_energy: float = 0.02) -> DampedResponse:
    """Whether a transient is damped: safely decaying, so that holding it on tells nothing
    more. t (n,) s uniformly sampled; y (n,) a displacement; v (n,) its velocity.

    Damped when both
    - every oscillatory mode of matrix-pencil fits of y (:func:`fit_damping`) with
      |ζ| < ``damping_limit`` and at least ``min_energy`` of the energy has ζ >=
      ``zeta_min``, fitted over the whole record and over its last half (a mode that
      grows, or one too weak at first to be fitted, shows in the later fit), and
    - the amplitude of v over its last ``cycles`` cycles (3 at least) falls by at least
      π ζ_min per cycle, half the decrement of a mode at ζ_min: a response settling onto
      a limit cycle after a speed step fits as decaying modes, but its amplitude stays.

    A decay that is not damped this way (a mode near neutral, a fit that finds nothing)
    is left to the other verdicts of :func:`steady_state`."""
    t, y = _signal(t, y)
    v = _signal(t, v, name="v")[1]
    zeta_min = _positive("zeta_min", zeta_min)
    try:
        a = cycle_peaks(t, v).amplitude[-int(cycles):]
    except PostprocessError:
        a = np.empty(0)
    if a.size < 3:
        return DampedResponse(False, None, None, f"{a.size} cycles of v, 3 needed")
    change = amplitude_change_per_cycle(a)
    if change > -np.pi * zeta_min:
        return DampedResponse(False, None, change, f"amplitude changes {change:+.2%} per "
                              f"cycle, not a decay of {np.pi * zeta_min:.2%} or more")
    late = t >= t[0] + 0.5 * (t[-1] - t[0])
    zetas = [_least_damping(t, y, damping_limit, min_energy),
             _least_damping(t[late], y[late], damping_limit, min_energy)]
    if any(z is None for z in zetas):
        return DampedResponse(False, None, change, "no lightly damped mode fitted")
    least = min(zetas)
    if least < zeta_min:
        return DampedResponse(False, least, change, f"a mode at damping ratio {least:.4f} "
                              f"(below {zeta_min:g})")
    return DampedResponse(True, least, change,
                          f"damped: every fitted mode at damping ratio >= {least:.4f} "
                          f"(>= {zeta_min:g}), amplitude {change:+.2%} per cycle")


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
