"""master.signals.prepare: the argument checks every entry point makes (bad input gives a
PostprocessError naming what is wrong), PostprocessError itself, and uniform resampling."""

from __future__ import annotations

import numpy as np
import pytest

from master import signals as pp
from master.signals.prepare import PostprocessError


@pytest.mark.parametrize("call,match", [
    (lambda: pp.cycle_peaks([0, 1, 2], [1, 2]), "same length"),
    (lambda: pp.cycle_peaks([0, 1, 2], [1, np.nan, 2]), r"y must be finite: y\[1\] = nan"),
    (lambda: pp.cycle_peaks([0, 2, 1], [1, 2, 3]), "t must increase strictly"),
    (lambda: pp.cycle_peaks(np.zeros((2, 3)), np.zeros((2, 3))), "1-D"),
    (lambda: pp.dominant_frequency(np.r_[0:1:0.01, 1.5], np.zeros(101)),
     "uniformly sampled.*resample_uniform"),
    (lambda: pp.fit_damping(np.arange(5.0), np.arange(5.0)), "at least 12"),
    (lambda: pp.steady_state(np.arange(9.0), np.ones(9), decay_floor=-1, lco_change=0.1),
     "decay_floor must be finite and > 0: got -1"),
    (lambda: pp.steady_state(np.arange(9.0), np.ones(9), decay_floor=1, lco_change=0.1,
                             min_cycles=1), "min_cycles must be >= 2"),
    (lambda: pp.fit_damping(np.arange(50.0), np.sin(np.arange(50.0)), order=40),
     r"order must be in \[1, 16\]"),
    (lambda: pp.flutter_onset_from_damping([20, 20], [1, -1], [1, 1]), "must not repeat"),
    (lambda: pp.flutter_onset_from_damping([20, -2], [1, -1], [1, 1]), "U must be finite and > 0"),
    (lambda: pp.flutter_onset_from_damping([20, 22], [1, -1, 0], [1, 1]),
     "zeta must have the length of U"),
    (lambda: pp.flutter_onset_from_amplitude([20, 22], [1, 2], is_lco=[1, 0]),
     "is_lco must be booleans"),
    (lambda: pp.dominant_frequency(np.arange(100) * 1e-3, np.sin(np.arange(100)),
                                   f_min=300, f_max=200), "frequency band is empty"),
])
def test_bad_input_raises_a_clear_error(call, match):
    with pytest.raises(PostprocessError, match=match):
        call()


def test_postprocess_error_is_a_value_error():
    assert issubclass(PostprocessError, ValueError)


def test_resample_uniform_restores_a_grid_after_step_rejection():
    # a record with a halved step in the middle, as step rejection leaves it
    t = np.concatenate([np.arange(0.0, 0.5, 1e-3), np.arange(0.5, 0.6, 5e-4),
                        np.arange(0.6, 1.0 + 1e-12, 1e-3)])
    y = np.cos(2 * np.pi * 7.0 * t)
    tu, yu = pp.resample_uniform(t, y, dt=1e-3)
    assert tu.size == 1001 and tu[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(yu, np.cos(2 * np.pi * 7.0 * tu), atol=1e-8)
    assert pp.dominant_frequency(tu, yu) == pytest.approx(7.0, rel=1e-7)


def test_noise_level_reads_white_noise_and_not_a_smooth_signal():
    """White noise of deviation σ on a sinusoid sampled 177 times per period: the estimate
    from third differences is σ to 5 % (measured 0.99 to 1.03 over 5 seeds), and the
    sinusoid alone reads as 1e-3 σ (its third differences, (2πf dt)³ of its amplitude)."""
    from master.signals.prepare import _noise_dominated

    t = np.arange(0.0, 2.0, 5e-4)
    clean = 0.01 * np.cos(2 * np.pi * 11.3 * t)
    sigma = 1e-4
    for seed in range(5):
        noisy = clean + sigma * np.random.default_rng(seed).standard_normal(t.size)
        assert pp.noise_level(noisy) == pytest.approx(sigma, rel=0.05)
        assert _noise_dominated(noisy)
    assert pp.noise_level(clean) < 2e-3 * sigma
    assert not _noise_dominated(clean)
    assert pp.noise_level(clean[:7]) == 0.0            # too short to tell
