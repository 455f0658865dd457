"""Synthetic tip signals with known answers, shared by the signal and the ramp tests."""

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
