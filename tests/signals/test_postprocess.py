"""master.signals.postprocess on synthetic signals with known answers.

References are analytic: damped sinusoids y = A e^{-ζω_n t} cos(ω_d t + φ) with
ω_d = ω_n √(1 − ζ²); the Stuart–Landau oscillator dz/dt = (σ + iω) z − (l + ic)|z|² z, whose
amplitude r(t) and phase have a closed form (checked here against scipy's solve_ivp), with
limit cycle r = √(σ/l) at the frequency (ω − cσ/l)/2π and small-amplitude damping ratio
−σ/√(σ² + ω²); and A = k√(U − U_f) for a supercritical Hopf bifurcation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from master.signals import postprocess as pp
from master.errors import ConfigError
from master.signals.postprocess import PostprocessError
from synthetic import pulse_response as _pulse_response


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


def test_stuart_landau_closed_form_matches_numerical_integration():
    from scipy.integrate import solve_ivp

    s, l, c, om = SL["sigma"], SL["l"], SL["c"], SL["omega"]

    def rhs(_, u):
        z = u[0] + 1j * u[1]
        dz = (s + 1j * om) * z - (l + 1j * c) * abs(z) ** 2 * z
        return [dz.real, dz.imag]

    t = np.linspace(0.0, 8.0, 401)
    r0 = 1e-3 * SL_R
    sol = solve_ivp(rhs, (0.0, 8.0), [r0, 0.0], t_eval=t, rtol=1e-11, atol=1e-16,
                    method="DOP853")
    assert np.max(np.abs(sol.y[0] - stuart_landau(t, r0))) < 1e-7 * SL_R


# --------------------------------------------------------------------------- cycle_peaks

def test_cycle_peaks_of_a_sinusoid_with_offset():
    f, dt = 11.3, 5e-4
    t = np.arange(0.0, 2.0, dt)
    y = 0.01 * np.cos(2 * np.pi * f * t) + 0.05
    c = pp.cycle_peaks(t, y)
    assert c.n_cycles == 21        # 23 maxima in (0, 2 s); the one at t = 0 is an end
    np.testing.assert_allclose(c.amplitude, 0.01, rtol=1e-10)
    np.testing.assert_allclose(c.period, 1 / f, rtol=1e-10)
    np.testing.assert_allclose(c.mean, 0.05, rtol=1e-10)
    np.testing.assert_allclose(c.t_max, np.arange(1, c.t_max.size + 1) / f, atol=1e-10)


def test_cycle_peaks_of_a_rippled_waveform_count_only_the_fundamental():
    # a large-amplitude LCO's tip velocity: the 16 Hz fundamental with a 9th harmonic of
    # 12 % amplitude, which puts local extrema inside every swing (measured on a study
    # ramp, where those were counted as cycles and the amplitude came out at a fifth)
    f, dt = 16.0, 5e-4
    t = np.arange(0.0, 1.0, dt)
    y = 2.0 * np.sin(2 * np.pi * f * t) + 0.24 * np.sin(2 * np.pi * 9 * f * t + 0.3)
    c = pp.cycle_peaks(t, y)
    late = c.t_max > 1.5 / f         # the rule needs one whole swing to know its size
    assert np.count_nonzero(late) == 14            # every maximum after 1.5 periods
    np.testing.assert_allclose(np.diff(c.t_max[late]), 1 / f, rtol=0.02)
    top = np.max(y[(t > 0.1) & (t < 0.9)])
    np.testing.assert_allclose(c.y_max[late], top, rtol=0.01)
    naive = pp._confirmed_extrema(y, c.hysteresis, 0.0)[0]
    assert len(naive) > 3 * c.t_max.size           # what the first rule counted


def test_cycle_peaks_of_an_lco_with_a_strong_weaker_mode():
    # the reduced-mesh wing at 26 m/s: a 16 Hz LCO carrying 45 % of its amplitude at
    # 48 Hz and 30 % at 94 Hz; each cycle's half range is the amplitude
    f, dt = 16.0, 5e-4
    t = np.arange(0.0, 1.0, dt)
    y = (2.0 * np.sin(2 * np.pi * f * t) + 0.9 * np.sin(2 * np.pi * 48.0 * t + 1.0)
         + 0.6 * np.sin(2 * np.pi * 94.0 * t + 2.0))
    c = pp.cycle_peaks(t, y)
    assert c.n_cycles in (14, 15)
    # the largest local peak of a cycle may sit on either of two ripple crests: single
    # periods vary, their mean does not
    np.testing.assert_allclose(np.mean(c.period), 1 / f, rtol=0.01)
    cycles = [(t >= a) & (t < b) for a, b in zip(c.t_max[:-1], c.t_max[1:])]
    half_range = np.array([np.ptp(y[m]) / 2 for m in cycles])
    np.testing.assert_allclose(c.amplitude, half_range[:c.amplitude.size], rtol=0.03)


def test_cycle_peaks_follow_a_fast_decay_through_the_ripple_rule():
    f, dt, zeta = 16.0, 5e-4, 0.05                 # 27 % amplitude loss per cycle
    t = np.arange(0.0, 0.8, dt)
    w = 2 * np.pi * f
    y = np.exp(-zeta * w * t) * np.cos(w * np.sqrt(1 - zeta ** 2) * t)
    c = pp.cycle_peaks(t, y)
    assert c.n_cycles == 11
    ratio = c.amplitude[1:] / c.amplitude[:-1]
    np.testing.assert_allclose(ratio, np.exp(-zeta * w / (f * np.sqrt(1 - zeta ** 2))),
                               rtol=2e-3)


def test_peak_refinement_next_to_the_record_end_keeps_the_sample():
    # an extremum on the second-to-last sample: its fitting window runs past the end (a
    # study ramp failed on this with a singular fit); that peak keeps its sample value
    dt = 5e-4
    t = np.arange(0.0, 0.2 + 0.5 * dt, dt)
    y = np.cos(2 * np.pi * 10.0 * (t - t[-2]))
    idx = np.array([t.size - 2 - 200, t.size - 2])             # one inside, one at the end
    t_ref, y_ref = pp._refine(t, y, idx, 2)
    assert t_ref[1] == t[-2] and y_ref[1] == y[-2]
    np.testing.assert_allclose([t_ref[0], y_ref[0]], [t[-2] - 0.1, 1.0], atol=1e-9)


@pytest.mark.parametrize("samples_per_period,bound", [(10, 2e-4), (20, 5e-6), (50, 5e-8),
                                                      (177, 1e-10)])
def test_cycle_peaks_accuracy_against_sampling(samples_per_period, bound):
    """A quartic through five samples: amplitude error measured 1.4e-4, 2.9e-6, 1.5e-8 and
    3.6e-12 at 10, 20, 50 and 177 samples per period."""
    f = 11.3
    t = np.arange(0.0, 2.0, 1.0 / (samples_per_period * f))
    c = pp.cycle_peaks(t, np.cos(2 * np.pi * f * t + 0.2))
    assert c.n_cycles == 21
    assert np.max(np.abs(c.amplitude - 1.0)) < bound
    np.testing.assert_allclose(c.period, 1 / f, rtol=10 * bound)


def test_cycle_peaks_ignore_noise_and_track_a_decay():
    rng = np.random.default_rng(0)
    f, dt = 11.3, 5e-4
    t = np.arange(0.0, 2.0, dt)
    clean = damped(t, f, 0.01) + 0.7
    y = clean + 1e-3 * rng.standard_normal(t.size)
    c = pp.cycle_peaks(t, y)
    # no spurious extremum: the noisy record has the clean record's cycles
    assert c.n_cycles == pp.cycle_peaks(t, clean).n_cycles == 21
    envelope = np.exp(-0.01 * 2 * np.pi * f / np.sqrt(1 - 1e-4) * c.time)
    # 1e-3 noise on amplitudes 1 to 0.25: per-cycle amplitudes within 1 % of the envelope
    # (the envelope itself is sampled 1/2 cycle either side: bias ~ (ζωT)²/16 = 2e-4)
    np.testing.assert_allclose(c.amplitude, envelope, rtol=1e-2)
    np.testing.assert_allclose(c.mean, 0.7, atol=2e-3)


def test_cycle_peaks_of_a_flat_signal_are_empty():
    c = pp.cycle_peaks(np.arange(10.0), np.full(10, 3.0))
    assert c.n_cycles == 0 and c.t_max.size == 0


# --------------------------------------------------------------------------- steady_state

def test_steady_state_verdicts_on_a_decay():
    f, dt, zeta = 12.0, 5e-4, 0.02
    t = np.arange(0.0, 6.0, dt)
    y = 1e-2 * damped(t, f, zeta) - 3e-3
    early = t < 1.0
    s = pp.steady_state(t[early], y[early], decay_floor=1e-5, lco_change=0.01)
    assert s.verdict == "transient"
    # decay per cycle exp(-2πζ/√(1-ζ²)) - 1
    assert s.change_per_cycle == pytest.approx(np.expm1(-2 * np.pi * zeta / np.sqrt(1 - zeta ** 2)),
                                               rel=1e-3)
    assert "decays" in s.reason
    s = pp.steady_state(t, y, decay_floor=1e-5, lco_change=0.01)
    assert s.verdict == "decayed" and s.amplitude < 1e-5
    assert s.mean == pytest.approx(-3e-3, abs=1e-6)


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


def test_steady_state_of_growth_to_a_limit_cycle():
    dt = 5e-4
    t = np.arange(0.0, 14.0, dt)
    y = stuart_landau(t, 1e-3 * SL_R, offset=0.3 * SL_R)
    floor = 1e-3 * SL_R
    growing = pp.steady_state(t[t < 5.0], y[t < 5.0], decay_floor=floor, lco_change=2e-3)
    assert growing.verdict == "transient" and growing.change_per_cycle > 0.05
    assert "grows" in growing.reason
    final = pp.steady_state(t, y, decay_floor=floor, lco_change=2e-3)
    assert final.verdict == "lco"
    assert abs(final.change_per_cycle) < 1e-6
    assert final.period == pytest.approx(1 / SL_F, rel=1e-6)
    assert final.mean == pytest.approx(0.3 * SL_R, rel=1e-6)


def test_steady_state_with_too_few_cycles_or_no_motion():
    t = np.linspace(0.0, 0.25, 501)
    y = np.sin(2 * np.pi * 10.0 * t)            # maxima at 0.025, 0.125, 0.225 s: 2 cycles
    s = pp.steady_state(t, y, decay_floor=1e-6, lco_change=0.01, min_cycles=3)
    assert s.verdict == "transient" and "2 complete cycles, 3 needed" in s.reason
    still = pp.steady_state(t, 2.0 + 1e-9 * t, decay_floor=1e-6, lco_change=0.01)
    assert still.verdict == "decayed" and still.n_cycles == 0


# --------------------------------------------------------------------------- frequency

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


# --------------------------------------------------------------------------- LCO amplitude

def test_lco_amplitude_of_the_stuart_landau_limit_cycle():
    dt = 5e-4
    t = np.arange(0.0, 14.0, dt)
    y = stuart_landau(t, 1e-3 * SL_R, offset=0.3 * SL_R)
    a = pp.lco_amplitude(t, y, n_cycles=4)
    assert a.amplitude == pytest.approx(SL_R, rel=1e-7)
    assert a.mean == pytest.approx(0.3 * SL_R, rel=1e-6)
    assert a.frequency_hz == pytest.approx(SL_F, rel=1e-6)
    assert a.n_cycles == 4 and a.spread < 1e-6
    # velocity by central differences: on the limit cycle r·sin(ω dt)/dt exactly
    v = np.gradient(y, dt, edge_order=2)
    omega = 2 * np.pi * SL_F
    assert pp.lco_amplitude(t, v).amplitude == pytest.approx(SL_R * np.sin(omega * dt) / dt,
                                                             rel=1e-7)


def test_lco_amplitude_needs_the_cycles():
    t = np.linspace(0.0, 0.25, 501)
    with pytest.raises(PostprocessError, match="2 complete cycles: n_cycles = 3"):
        pp.lco_amplitude(t, np.sin(2 * np.pi * 10.0 * t))


# --------------------------------------------------------------------------- damping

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


def test_speed_point_of_a_growing_hold_takes_the_zero_amplitude_damping():
    """A dwell growing from 0.3 of its LCO amplitude (transient at its end): the point's
    damping is the Landau intercept (damping_from "landau"); a decay keeps the pencil's."""
    dt, h = 5e-4, 1.6e-3
    t = np.arange(0.0, 1.0, dt)
    uz = 0.004 + stuart_landau(t, 0.3 * SL_R)
    vz = np.gradient(uz, dt, edge_order=2)
    p = pp.speed_point(t, uz, vz, 0.0 * t, 0.0 * t, h, vz_floor=1e-4, lco_change=1e-3)
    assert p["verdict"] == "transient" and p["damping_from"] == "landau"
    assert p["damping_ratio"] == pytest.approx(SL_ZETA, rel=5e-3)
    assert p["landau_saturation"] == pytest.approx(SL["l"], rel=5e-3)
    assert p["damping_amplitude"] is None
    uz = 0.004 + 1e-3 * damped(t, 12.0, 0.03)
    p = pp.speed_point(t, uz, np.gradient(uz, dt, edge_order=2), 0.0 * t, 0.0 * t, h,
                       vz_floor=1e-4, lco_change=1e-3)
    assert p["damping_from"] == "pencil" and p["landau_saturation"] is None
    assert 0.1e-3 < p["damping_amplitude"] < 1e-3       # the decaying cycles' mean


def test_speed_point_of_a_linear_growth_behind_a_pulse_keeps_the_pencil():
    """A hold of the paper's wing just above its flutter speed (the poles the pencil fits
    to the 22 m/s dwell of the default ramp): the critical mode grows linearly at
    zeta = -0.0049 beside the heavily damped 8 Hz mode, a 22 Hz one and a lightly damped
    one near three times the frequency, all excited by the pulse. Its cycle peaks do not
    grow as one exponential, and the Landau fit misreads that as an amplitude dependence
    (here zeta -0.0026); the fits over both halves agree, so the point keeps the pencil's
    zeta, exact."""
    dt, h = 5e-4, 1e-3
    t = np.arange(0.0, 1.5, dt)
    modes = [(15.05, -0.0049, 1.0e-4, 0.0), (8.13, 0.346, 3.7e-4, 1.0),
             (22.44, 0.0743, 6.8e-5, 2.0), (44.17, 0.0044, 1.7e-5, 3.0)]
    y = sum(damped(t, f, zeta, a, phase) for f, zeta, a, phase in modes)
    assert abs(pp.landau_fit(t, y).damping_ratio / -0.0049 - 1.0) > 0.2
    assert pp.linear_growth(t, y)
    uz = 0.004 + y
    p = pp.speed_point(t, uz, np.gradient(uz, dt, edge_order=2), 0.0 * t, 0.0 * t, h,
                       vz_floor=1e-4, lco_change=1e-3)
    assert p["verdict"] == "transient" and p["damping_from"] == "pencil"
    assert p["damping_ratio"] == pytest.approx(-0.0049, rel=1e-9)
    assert p["landau_saturation"] is None


def test_a_saturating_growth_is_not_linear():
    t = np.arange(0.0, 1.0, 5e-4)
    assert not pp.linear_growth(t, stuart_landau(t, 0.3 * SL_R))
    assert pp.linear_growth(t, 1e-3 * damped(t, 12.0, -0.02))


def test_growth_window_keeps_a_decay_whole():
    t = np.arange(0.0, 2.0, 1e-3)
    assert pp.growth_window(t, damped(t, 10.0, 0.02)) == slice(0, t.size)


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


# --------------------------------------------------------------------------- onset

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


# --------------------------------------------------------------------------- bad input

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


# --------------------------------------------------------------------------- speed_point

def test_speed_point_of_a_limit_cycle_with_twice_the_frequency_in_plane():
    dt, h = 5e-4, 1.6e-3
    t = np.arange(0.0, 14.0, dt)
    uz = stuart_landau(t, 1e-3 * SL_R, offset=0.3 * SL_R)
    vz = np.gradient(uz, dt, edge_order=2)
    ux = -40.0 * (uz - 0.3 * SL_R) ** 2            # von Kármán-like: at 2f
    uy = 1e-3 * ux
    p = pp.speed_point(t, uz, vz, ux, uy, h, vz_floor=1e-4, lco_change=2e-3)
    omega = 2 * np.pi * SL_F
    assert p["verdict"] == "lco"
    assert p["tip_vz_amplitude"] == pytest.approx(SL_R * np.sin(omega * dt) / dt, rel=1e-7)
    assert p["tip_uz_amplitude_over_h"] == pytest.approx(SL_R / h, rel=1e-7)
    assert p["mean_tip_uz"] == pytest.approx(0.3 * SL_R, rel=1e-6)
    assert p["frequency_hz"] == pytest.approx(SL_F, rel=1e-7)
    assert p["inplane_component"] == "ux"
    assert p["inplane_frequency_hz"] == pytest.approx(2 * SL_F, rel=1e-7)
    assert p["damping_ratio"] == pytest.approx(SL_ZETA, rel=2e-3)   # measured 3.2e-4


def test_speed_point_of_a_decay():
    dt, h, f, zeta = 5e-4, 1.6e-3, 12.0, 0.03
    t = np.arange(0.0, 4.0, dt)        # v_z amplitude 0.075 m/s decays to 9e-6 m/s
    uz = 0.004 + 1e-3 * damped(t, f, zeta)
    vz = np.gradient(uz, dt, edge_order=2)
    p = pp.speed_point(t, uz, vz, 0.0 * t, 0.0 * t, h, vz_floor=1e-4, lco_change=1e-3)
    assert p["verdict"] == "decayed"
    assert p["tip_vz_amplitude"] is None and p["inplane_frequency_hz"] is None
    assert p["damping_ratio"] == pytest.approx(zeta, rel=1e-6)
    assert p["frequency_hz"] == pytest.approx(f, rel=1e-6)
    assert p["mean_tip_uz"] == pytest.approx(0.004, abs=1e-7)


def test_noisy_limit_cycle_is_recognised():
    """White noise of 1 % of the LCO amplitude: over 5 seeds the change per cycle stays
    below 0.15 %, and amplitude and frequency within 0.16 % and 0.09 % (measured)."""
    dt = 5e-4
    t = np.arange(0.0, 14.0, dt)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        y = stuart_landau(t, 1e-3 * SL_R, offset=0.3 * SL_R) \
            + 0.01 * SL_R * rng.standard_normal(t.size)
        assert pp.steady_state(t, y, decay_floor=1e-3 * SL_R, lco_change=0.01).verdict == "lco"
        early = t < 5.0
        assert pp.steady_state(t[early], y[early], decay_floor=1e-3 * SL_R,
                               lco_change=0.01).verdict == "transient"
        a = pp.lco_amplitude(t, y)
        assert a.amplitude == pytest.approx(SL_R, rel=3e-3)
        assert a.frequency_hz == pytest.approx(SL_F, rel=2e-3)


def test_speed_point_wants_a_uniform_grid():
    t = np.r_[0:1:0.001, 1.0005]
    y = np.sin(2 * np.pi * 10 * t)
    with pytest.raises(PostprocessError, match="resample_uniform"):
        pp.speed_point(t, y, y, y, y, 1e-3, vz_floor=1e-3, lco_change=0.01)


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


def test_speed_point_of_a_limit_cycle_has_its_velocity_harmonics():
    f, dt, h = 16.0, 5e-4, 1.6e-3
    t = np.arange(0.0, 2.0, dt)
    w = 2 * np.pi * f
    uz = 0.02 * np.sin(w * t) + 1e-4 * np.sin(3 * w * t)
    vz = 0.02 * w * np.cos(w * t) + 3e-4 * w * np.cos(3 * w * t)
    p = pp.speed_point(t, uz, vz, 0.0 * t, 1e-3 * uz, h, vz_floor=1e-3, lco_change=1e-3)
    assert p["verdict"] == "lco"
    np.testing.assert_allclose(p["tip_vz_harmonics"], [0.02 * w, 0.0, 3e-4 * w],
                               rtol=1e-6, atol=1e-8)
    assert p["tip_vz_amplitude"] > p["tip_vz_harmonics"][0]


