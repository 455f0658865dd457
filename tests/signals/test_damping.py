"""master.signals.damping on synthetic signals with known answers: matrix-pencil fits of
damped and growing sinusoids (clean, noisy, two modes), the linear damping −σ/√(σ² + ω²) of
a Stuart–Landau oscillator's growth by the pencil and by the Landau fit, the linear-growth
test, the critical pole, and the damped-response verdict on pulse responses."""

from __future__ import annotations

import numpy as np
import pytest

from master import signals as pp
from master.signals.prepare import PostprocessError
from synthetic import SL, SL_R, SL_ZETA, damped, stuart_landau
from synthetic import pulse_response as _pulse_response


def test_damped_response_of_two_decaying_modes():
    t = np.arange(0.0, 0.5, 5e-4)
    y, v = _pulse_response(t, [(16.0, 0.011, 1e-3), (45.0, 0.05, 4e-4)])
    r = pp.damped_response(t, y, v, zeta_min=0.005)
    assert r.damped and r.zeta_min == pytest.approx(0.011, rel=1e-6)
    assert r.change_per_cycle < -np.pi * 0.005
    # the rule's threshold is a damping ratio, not a decay of the sum
    assert not pp.damped_response(t, y, v, zeta_min=0.02).damped


def test_damped_response_sees_a_neutral_mode_under_a_decaying_one():
    # a strongly damped response that hides a small near-neutral flutter mode: the sum
    # decays for the first cycles, but the fit finds the mode at ζ = 0.0005
    t = np.arange(0.0, 0.5, 5e-4)
    y, v = _pulse_response(t, [(14.0, 0.06, 1e-3), (16.0, 0.0005, 2e-4)])
    a = pp.cycle_peaks(t, v).amplitude[-8:]
    assert pp.amplitude_change_per_cycle(a) < -0.02
    r = pp.damped_response(t, y, v, zeta_min=0.005)
    assert not r.damped and r.zeta_min == pytest.approx(0.0005, abs=1e-5)
    assert "0.0005" in r.reason


def test_damped_response_of_a_limit_cycle_settling_after_a_speed_step():
    # an LCO stepping to a new amplitude: the envelope relaxes as a damped mode would,
    # but the velocity amplitude stays
    t = np.arange(0.0, 0.5, 5e-4)
    envelope = 1e-3 * (1.0 + 0.05 * np.exp(-t / 0.2))
    y = envelope * np.sin(2 * np.pi * 16.0 * t)
    v = np.gradient(y, t)
    r = pp.damped_response(t, y, v, zeta_min=0.005)
    assert not r.damped and "not a decay" in r.reason


def test_damped_response_needs_cycles_and_a_valid_threshold():
    t = np.arange(0.0, 0.1, 5e-4)
    y, v = _pulse_response(t, [(16.0, 0.02, 1e-3)])
    r = pp.damped_response(t, y, v, zeta_min=0.005)
    assert not r.damped and "3 needed" in r.reason
    with pytest.raises(pp.PostprocessError, match="zeta_min"):
        pp.damped_response(t, y, v, zeta_min=0.0)


@pytest.mark.parametrize("zeta", [0.05, 0.01, -0.01, -0.03])
def test_fit_damping_exact_on_clean_damped_sinusoids(zeta):
    dt, f = 1e-3, 12.5
    t = np.arange(0.0, 2.0, dt)
    fit = pp.fit_damping(t, damped(t, f, zeta) + 0.4)
    assert fit.damping_ratio == pytest.approx(zeta, rel=1e-9)
    assert fit.frequency_hz == pytest.approx(f, rel=1e-12)
    assert fit.amplitude == pytest.approx(1.0, rel=1e-9)
    assert fit.decimation > 1 and fit.n_samples <= 600      # 2000 samples decimated
    assert fit.residual < 1e-10
    assert np.sign(fit.decay_rate) == np.sign(zeta)


@pytest.mark.parametrize("zeta,bound", [(0.05, 6e-4), (0.02, 2e-4), (-0.02, 1e-5)])
def test_fit_damping_with_one_percent_noise(zeta, bound):
    """White noise of 1 % of the initial amplitude. Measured over 30 seeds: |Δζ| at most
    3.2e-4, 8.2e-5 and 3.5e-6 for ζ = 0.05, 0.02, -0.02 (a fast decay leaves the least
    signal above the noise); |Δf|/f at most 2.9e-4, 8.1e-5, 3.7e-6."""
    dt, f = 1e-3, 12.5
    t = np.arange(0.0, 2.0, dt)
    for seed in range(5):
        rng = np.random.default_rng(seed)
        y = damped(t, f, zeta) + 0.4 + 0.01 * rng.standard_normal(t.size)
        fit = pp.fit_damping(t, y)
        assert abs(fit.damping_ratio - zeta) < bound
        assert fit.frequency_hz == pytest.approx(f, rel=bound)


def test_fit_damping_two_modes():
    dt = 1e-3
    t = np.arange(0.0, 2.0, dt)
    y = damped(t, 10.0, 0.02) + 0.3 * damped(t, 37.0, 0.05, phase=1.0)
    fit = pp.fit_damping(t, y)
    assert fit.frequency_hz == pytest.approx(10.0, rel=1e-12)
    assert fit.damping_ratio == pytest.approx(0.02, rel=1e-9)
    second = [p for p in fit.poles if abs(p.frequency_hz - 37.0) < 0.1]
    assert len(second) == 1
    assert second[0].damping_ratio == pytest.approx(0.05, rel=1e-9)
    assert second[0].amplitude == pytest.approx(0.3, rel=1e-9)
    assert fit.poles[0].frequency_hz == fit.frequency_hz       # strongest first
    assert sum(p.energy_fraction for p in fit.poles) == pytest.approx(1.0)


def test_fit_damping_on_the_growth_toward_a_limit_cycle():
    """On the small-amplitude part of the growth the linear damping −σ/√(σ²+ω²) comes
    back; the cubic term shifts it by ~(r/r_lco)²: measured 5.6e-5 relative here."""
    dt = 5e-4
    t = np.arange(0.0, 14.0, dt)
    y = stuart_landau(t, 1e-3 * SL_R, offset=0.3 * SL_R)
    window = pp.growth_window(t, y, max_fraction=0.1)
    assert 0 < window.stop < t.size
    fit = pp.fit_damping(t[window], y[window])
    assert fit.damping_ratio < 0.0
    assert fit.damping_ratio == pytest.approx(SL_ZETA, rel=1e-3)
    assert fit.frequency_hz == pytest.approx(SL["omega"] / (2 * np.pi), rel=1e-4)


def test_landau_fit_recovers_the_linear_growth_of_a_hold_that_starts_at_a_finite_amplitude():
    """A Stuart–Landau record from 0.3 of its limit-cycle amplitude, saturated to 96 % at
    its end (a ramp hold that starts inside the motion of the speed before): the
    zero-amplitude extrapolation gives the linear damping to 0.4 %, its frequency to
    2e-4 and the saturation constant to 0.3 % (measured: -0.39 %, -1.7e-4, -0.28 %; the
    cycle-to-cycle differencing), where one exponential fitted to the record errs by half."""
    dt = 5e-4
    t = np.arange(0.0, 2.0, dt)
    y = stuart_landau(t, 0.3 * SL_R, offset=0.3 * SL_R)
    fit = pp.landau_fit(t, y)
    assert fit.damping_ratio == pytest.approx(SL_ZETA, rel=5e-3)
    assert fit.frequency_hz == pytest.approx(SL["omega"] / (2 * np.pi), rel=3e-4)
    assert fit.saturation == pytest.approx(SL["l"], rel=5e-3)
    assert 0.9 < fit.saturated_fraction < 1.0
    assert fit.amplitudes[1] > 2.0 * fit.amplitudes[0]
    assert abs(pp.fit_damping(t, y).damping_ratio / SL_ZETA - 1.0) > 0.3


def test_landau_fit_of_an_exponential_growth_is_its_damping_and_refuses_a_decay():
    dt, f, zeta = 5e-4, 12.0, -0.02
    t = np.arange(0.0, 1.5, dt)
    fit = pp.landau_fit(t, 1e-3 * damped(t, f, zeta))
    assert fit.damping_ratio == pytest.approx(zeta, rel=2e-3)
    assert abs(fit.saturated_fraction) < 2e-3
    with pytest.raises(PostprocessError, match="does not grow"):
        pp.landau_fit(t, damped(t, f, 0.02))
    with pytest.raises(PostprocessError, match="complete cycles"):
        pp.landau_fit(t[:400], damped(t[:400], f, zeta))


def test_a_saturating_growth_is_not_linear():
    t = np.arange(0.0, 1.0, 5e-4)
    assert not pp.linear_growth(t, stuart_landau(t, 0.3 * SL_R))
    assert pp.linear_growth(t, 1e-3 * damped(t, 12.0, -0.02))


def test_fit_damping_explicit_order_and_no_oscillation():
    t = np.arange(0.0, 1.0, 1e-3)
    # without mean removal a pure damped sinusoid is exactly one conjugate pair
    fit = pp.fit_damping(t, damped(t, 20.0, 0.03), order=2, remove_mean=False)
    assert fit.order == 2 and fit.damping_ratio == pytest.approx(0.03, rel=1e-9)
    with pytest.raises(PostprocessError, match="no oscillatory pole"):
        pp.fit_damping(t, np.exp(-3.0 * t))
    noise = np.random.default_rng(0).standard_normal(t.size)
    with pytest.raises(PostprocessError, match="no singular value stands above the noise"):
        pp.fit_damping(t, noise)


def test_critical_pole_is_the_lightly_damped_mode_not_the_most_energetic():
    # a speed step excites a heavily damped 7 Hz response that holds most of the energy;
    # the mode that decides stability is the lightly damped 16 Hz one
    t = np.arange(0.0, 0.6, 5e-4)
    heavy = 3.0 * np.exp(-0.3 * 2 * np.pi * 7.0 * t) * np.cos(2 * np.pi * 7.0 * np.sqrt(
        1 - 0.09) * t)
    light = 0.3 * np.exp(-0.01 * 2 * np.pi * 16.0 * t) * np.cos(2 * np.pi * 16.0 * np.sqrt(
        1 - 1e-4) * t + 0.4)
    fit = pp.fit_damping(t, heavy + light)
    assert fit.poles[0].frequency_hz == pytest.approx(7.0 * np.sqrt(0.91), rel=1e-6)
    mode = pp.critical_pole(fit)
    assert mode.damping_ratio == pytest.approx(0.01, rel=1e-6)
    assert mode.frequency_hz == pytest.approx(16.0 * np.sqrt(1 - 1e-4), rel=1e-8)
