"""master.signals.onset on ramps with known answers: a linear damping crossing, and
A = k√(U − U_f) for a supercritical Hopf bifurcation."""

from __future__ import annotations

import numpy as np
import pytest

from master import signals as pp


def test_flutter_onset_from_a_linear_damping_crossing():
    U = np.array([22.0, 20.0, 24.0, 26.0, 28.0])            # any order
    zeta = 0.02 - 0.004 * (U - 20.0)                        # zero at 25 m/s
    freq = 30.0 + 0.5 * (U - 20.0)
    onset = pp.flutter_onset_from_damping(U, zeta, freq)
    assert onset.speed == pytest.approx(25.0, rel=1e-12)
    assert onset.frequency_hz == pytest.approx(32.5, rel=1e-12)
    assert onset.bracket == (24.0, 26.0) and onset.method == "damping"


def test_flutter_onset_from_damping_skips_missing_fits_and_reports_no_crossing():
    onset = pp.flutter_onset_from_damping([20, 22, 24, 26], [0.02, None, np.nan, -0.01],
                                          [30.0, 31.0, 32.0, 33.0])
    assert onset.speed == pytest.approx(20.0 + 6.0 * 2 / 3) and onset.n_points == 2
    assert onset.frequency_hz == pytest.approx(30.0 + 3.0 * 2 / 3)
    none = pp.flutter_onset_from_damping([20, 22, 24], [0.03, 0.02, 0.01], [1, 1, 1])
    assert none.speed is None and "all positive" in none.reason
    exact = pp.flutter_onset_from_damping([20, 22, 24], [0.01, 0.0, -0.01], [1, 2, 3])
    assert exact.speed == 22.0 and exact.frequency_hz == 2.0


def test_flutter_onset_from_hopf_amplitude_growth():
    U_f, k = 23.3, 0.04
    U = np.arange(20.0, 30.5, 1.0)
    A = np.where(U > U_f, k * np.sqrt(np.clip(U - U_f, 0.0, None)), 0.0)
    freq = 31.0 + 0.2 * (U - U_f)
    onset = pp.flutter_onset_from_amplitude(U, A, freq=freq)
    assert onset.speed == pytest.approx(U_f, rel=1e-12)
    assert onset.slope == pytest.approx(k ** 2, rel=1e-12)
    assert onset.residual < 1e-12
    assert onset.frequency_hz == pytest.approx(31.0, rel=1e-12)
    assert onset.bracket == (23.0, 24.0) and onset.n_points == 7


def test_flutter_onset_from_amplitude_needs_two_limit_cycles():
    onset = pp.flutter_onset_from_amplitude([20, 22, 24], [None, 0.0, 0.01])
    assert onset.speed is None and onset.reason == "1 limit-cycle point: 2 needed"
    masked = pp.flutter_onset_from_amplitude([20, 22, 24], [1e-6, 2e-3, 3e-3],
                                             is_lco=[False, True, True])
    assert masked.n_points == 2 and masked.speed == pytest.approx(22.0 - 4e-6 / 5e-6 * 2.0)
