"""master.signals.point: speed_point on synthetic holds with known answers (a Stuart–Landau
limit cycle and its growth, decays, a linear growth behind a pulse, velocity harmonics)."""

from __future__ import annotations

import numpy as np
import pytest

from master import signals as pp
from master.signals.prepare import PostprocessError
from synthetic import SL, SL_F, SL_R, SL_ZETA, damped, stuart_landau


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


def test_speed_point_wants_a_uniform_grid():
    t = np.r_[0:1:0.001, 1.0005]
    y = np.sin(2 * np.pi * 10 * t)
    with pytest.raises(PostprocessError, match="resample_uniform"):
        pp.speed_point(t, y, y, y, y, 1e-3, vz_floor=1e-3, lco_change=0.01)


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
