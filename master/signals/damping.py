"""Damping of a transient: the modes of a record by the matrix pencil
(:func:`fit_damping`), the pole among them that decides stability (:func:`critical_pole`),
the zero-amplitude growth of a record growing toward a limit cycle (:func:`landau_fit`),
whether a growth is linear (:func:`linear_growth`), and whether a transient is damped
(:func:`damped_response`, the ramp's ``damped`` verdict).

Conventions:

- the damping ratio of a pole s = -ζω_n + iω_d is ζ = -Re(s)/|s|: positive for a decaying
  oscillation, negative for a growing one (toward a limit cycle above flutter);
- frequencies are in Hz; a fitted mode's ``frequency_hz`` is its damped frequency ω_d/2π,
  the one the signal shows.

The damping fit is the matrix pencil method of Hua & Sarkar (IEEE Trans. ASSP 38, 1990),
in its SVD form (Sarkar & Pereira, IEEE Antennas Propag. Mag. 37, 1995).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from master.signals.cycles import amplitude_change_per_cycle, cycle_peaks
from master.signals.prepare import (PostprocessError, _or_none, _positive, _signal,
                                    _uniform_step)
from master.signals.spectrum import dominant_frequency

log = logging.getLogger(__name__)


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

    Accuracy (tests/signals/test_damping.py): ζ and f to ~1e-13 relative on noise-free
    sums of damped sinusoids; with white noise of 1 % of the initial amplitude on 2 s at
    12.5 Hz, |Δζ| up to 3e-4 (ζ = 0.05), 8e-5 (ζ = 0.02), 4e-6 (ζ = -0.02). Raises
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


# --------------------------------------------------------------------------- damped response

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
