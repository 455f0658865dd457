"""Signal preparation: the checks every entry point of :mod:`master.signals` makes of its
arguments, uniform resampling, the noise level of a record, and :class:`PostprocessError`.

Pure functions of numpy arrays; no FMI, no files. Signals are 1-D: ``t`` (n,) in s, strictly
increasing, and ``y`` (n,) in any unit (m for a tip deflection, m/s for a tip velocity)
(:func:`_signal`). Functions that need uniform sampling
(:func:`master.signals.spectrum.dominant_frequency`, :func:`master.signals.damping.fit_damping`)
say so and check it (:func:`_uniform_step`); a record on a non-uniform grid (after step
rejection, say) goes through :func:`resample_uniform` first. A number a caller can do
without is fetched through :func:`_or_none`: None where the signal does not give it, and
the reason logged.
"""

from __future__ import annotations

import logging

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


def _or_none(what: str, func, *args, **kwargs):
    """func(*args, **kwargs), or None where it raises PostprocessError (logged at INFO
    level as ``what`` not available)."""
    try:
        return func(*args, **kwargs)
    except PostprocessError as exc:
        log.info("%s not available: %s", what, exc)
        return None
