"""Spectrum of a uniformly sampled record: its dominant frequency
(:func:`dominant_frequency`) and the amplitudes of the harmonics of a given frequency
(:func:`harmonic_amplitudes`).

t (n,) s, uniformly sampled (checked), y (n,) in any unit; frequencies in Hz, amplitudes in
the unit of y.
"""

from __future__ import annotations

import numpy as np

from master.signals.prepare import PostprocessError, _positive, _signal, _uniform_step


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
    in the record (measured in tests/signals/test_spectrum.py); a damped or growing
    sinusoid or a second line within a few bins 1/T biases it by a small part of a bin.
    Raises PostprocessError when the band holds no line.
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
