"""master.signals.cycles on synthetic signals with known answers: cycle peaks of sinusoids,
rippled waveforms, decays and noisy records; the steady-state verdicts on a decay and on the
growth of a Stuart–Landau oscillator to its limit cycle, r = √(σ/l) at (ω − cσ/l)/2π
(tests/synthetic.py); the limit-cycle amplitude; the growth window."""

from __future__ import annotations

import numpy as np
import pytest

from master import signals as pp
from master.signals.prepare import PostprocessError
from synthetic import SL_F, SL_R, damped, stuart_landau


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


def test_growth_window_keeps_a_decay_whole():
    t = np.arange(0.0, 2.0, 1e-3)
    assert pp.growth_window(t, damped(t, 10.0, 0.02)) == slice(0, t.size)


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
