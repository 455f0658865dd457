"""master.signals.spectrum on synthetic signals with known answers: the dominant frequency
of sinusoids on a trend, damped and two-line signals, in-plane motion at once or twice the
out-of-plane frequency, and exact harmonic amplitudes of periodic signals."""

from __future__ import annotations

import numpy as np
import pytest

from master import signals as pp
from master.signals.prepare import PostprocessError
from synthetic import damped


@pytest.mark.parametrize("cycles", [3.0, 5.0, 10.0, 30.0])
def test_dominant_frequency_of_a_sinusoid_on_a_trend(cycles):
    f, dt = 17.37, 5e-4
    t = np.arange(0.0, cycles / f, dt)
    y = 0.2 * np.cos(2 * np.pi * f * t + 1.1) + 3.0 + 0.5 * t
    assert pp.dominant_frequency(t, y) == pytest.approx(f, rel=2e-8)


def test_dominant_frequency_of_a_damped_and_of_a_two_line_signal():
    f, dt = 11.3, 5e-4
    t = np.arange(0.0, 2.0, dt)
    assert pp.dominant_frequency(t, damped(t, f, 0.02)) == pytest.approx(f, rel=1e-6)
    two = np.cos(2 * np.pi * f * t) + 0.3 * np.cos(2 * np.pi * 2.7 * f * t)
    assert pp.dominant_frequency(t, two) == pytest.approx(f, rel=1e-7)
    assert pp.dominant_frequency(t, two, f_min=2 * f) == pytest.approx(2.7 * f, rel=1e-7)


def test_inplane_frequency_once_or_twice_the_outofplane_one():
    """Corotational: in-plane tip motion at the bending frequency; von Kármán: in-plane
    shortening ∝ u_z², at twice it."""
    f, dt = 11.3, 5e-4
    t = np.arange(0.0, 2.0, dt)
    uz = 0.02 * np.sin(2 * np.pi * f * t)
    ux_corotational = 1e-3 * np.sin(2 * np.pi * f * t + 0.4) - 2e-4
    ux_von_karman = -2.0 * uz ** 2
    f_out = pp.dominant_frequency(t, uz)
    assert pp.dominant_frequency(t, ux_corotational) / f_out == pytest.approx(1.0, rel=1e-7)
    assert pp.dominant_frequency(t, ux_von_karman) / f_out == pytest.approx(2.0, rel=1e-7)
    h = pp.harmonic_amplitudes(t, ux_von_karman, f_out)
    np.testing.assert_allclose(h, [0.0, 4e-4, 0.0], atol=1e-12)
    h = pp.harmonic_amplitudes(t, ux_corotational, f_out)
    np.testing.assert_allclose(h, [1e-3, 0.0, 0.0], atol=1e-12)


def test_harmonic_amplitudes_of_a_periodic_signal_are_exact():
    f, dt = 16.2, 5e-4
    t = np.arange(0.0, 1.0, dt)
    y = 0.3 + 1.9 * np.cos(2 * np.pi * f * t + 0.4) + 0.02 * np.sin(4 * np.pi * f * t) \
        + 1.0 * np.cos(6 * np.pi * f * t - 1.1)
    a = pp.harmonic_amplitudes(t, y, f, n_cycles=3)
    np.testing.assert_allclose(a, [1.9, 0.02, 1.0], rtol=1e-9, atol=1e-12)
    # the peak amplitude of the same record counts all of them
    assert pp.lco_amplitude(t, y).amplitude == pytest.approx(2.4527, abs=1e-3)
    with pytest.raises(PostprocessError, match="shorter than n_cycles = 3 periods"):
        pp.harmonic_amplitudes(t[:60], y[:60], f)
