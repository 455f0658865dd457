"""Flutter onset from the points of a ramp: the speed where the fitted damping ratio falls
through zero (:func:`flutter_onset_from_damping`), or where the limit-cycle amplitude
extrapolates to zero with A² linear in U, as at a supercritical Hopf bifurcation
(:func:`flutter_onset_from_amplitude`).

Speeds U in m/s, frequencies in Hz; None or NaN marks a point without a value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from master.signals.prepare import PostprocessError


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
