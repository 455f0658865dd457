"""Synthetic tip signals with known answers, shared by the signal and the ramp tests.

References are analytic: damped sinusoids y = A e^{-ζω_n t} cos(ω_d t + φ) with
ω_d = ω_n √(1 − ζ²) (:func:`damped`, and their sums with exact derivatives,
:func:`pulse_response`); the Stuart–Landau oscillator dz/dt = (σ + iω) z − (l + ic)|z|² z
(:func:`stuart_landau`), whose amplitude r(t) and phase have a closed form (checked against
scipy's solve_ivp in tests/signals/test_synthetic.py), with limit cycle r = √(σ/l)
(``SL_R``) at the frequency (ω − cσ/l)/2π (``SL_F``) and small-amplitude damping ratio
−σ/√(σ² + ω²) (``SL_ZETA``).
"""

import numpy as np


def pulse_response(t, modes):
    """Sum of damped sinusoids (f Hz, ζ, amplitude) and its exact time derivative."""
    y, v = np.zeros_like(t), np.zeros_like(t)
    for f, zeta, amplitude in modes:
        wn = 2.0 * np.pi * f / np.sqrt(1.0 - zeta ** 2)
        s = complex(-zeta * wn, 2.0 * np.pi * f)
        z = amplitude * np.exp(s * t)
        y, v = y + z.real, v + (s * z).real
    return y, v


def damped(t, f_damped, zeta, amplitude=1.0, phase=0.3):
    """Damped (ζ > 0) or growing (ζ < 0) sinusoid with damped frequency f_damped (Hz)."""
    omega_n = 2.0 * np.pi * f_damped / np.sqrt(1.0 - zeta ** 2)
    return amplitude * np.exp(-zeta * omega_n * t) * np.cos(2.0 * np.pi * f_damped * t + phase)


# Stuart–Landau: growth rate σ (1/s), ω (rad/s), cubic saturation l, c (1/(m² s))
SL = dict(sigma=1.5, omega=2.0 * np.pi * 9.0, l=4.0e3, c=2.0e4)
SL_R = np.sqrt(SL["sigma"] / SL["l"])                                    # m
SL_F = (SL["omega"] - SL["c"] * SL["sigma"] / SL["l"]) / (2.0 * np.pi)   # Hz
SL_ZETA = -SL["sigma"] / np.hypot(SL["sigma"], SL["omega"])


def stuart_landau(t, r0, offset=0.0):
    """Re z(t) + offset of the Stuart–Landau oscillator started at z(0) = r0 (closed form)."""
    s, l, c, om = SL["sigma"], SL["l"], SL["c"], SL["omega"]
    k = s / (l * r0 ** 2) - 1.0
    decay = np.exp(-2.0 * s * t)
    r2 = (s / l) / (1.0 + k * decay)
    r2_integral = (s / l) * (t + np.log((1.0 + k * decay) / (1.0 + k)) / (2.0 * s))
    return np.sqrt(r2) * np.cos(om * t - c * r2_integral) + offset
