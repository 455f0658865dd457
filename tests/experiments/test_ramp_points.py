"""The ramp's reading of one hold (summarize_point), its speed changes and its onsets
(flutter_onsets), on synthetic signals with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from master.errors import ConfigError
from synthetic import pulse_response as _pulse_response


def _ramp_points(rows):
    return [{"U": U, "branch": "up", "damping_ratio": z, "frequency_hz": f, "state": s,
             "tip_vz_amplitude": a} for U, z, f, s, a in rows]


def test_a_steady_oscillation_below_the_lco_floor_is_not_an_lco():
    from master.experiments.ramp import RampOptions, summarize_point
    f, dt, h = 16.0, 5e-4, 1.6e-3
    t = np.arange(dt, 1.5 + dt / 2, dt)
    w = 2 * np.pi * f

    def point(vz_amplitude):
        a = vz_amplitude / w
        tips = {"tip_uz": a * np.sin(w * t), "tip_vz": vz_amplitude * np.cos(w * t),
                "tip_ux": 0.0 * t, "tip_uy": 1e-3 * a * np.sin(w * t)}
        return summarize_point(t, tips, 24.0, "up", h, 0.0, RampOptions(),
                               np.full(t.size, 3), np.zeros(t.size))

    small, large = point(0.02), point(0.5)
    assert large["state"] == "lco"
    np.testing.assert_allclose(large["tip_vz_amplitude"], 0.5, rtol=1e-6)
    assert small["state"] == "transient" and small["tip_vz_amplitude"] is None
    assert "below the LCO floor 0.05 m/s" in small["steady_reason"]


def test_a_hold_of_well_damped_modes_is_summarised_as_damped():
    from master.experiments.ramp import RampOptions, summarize_point
    h = 1.6e-3
    t = np.arange(5e-4, 0.6 + 2.5e-4, 5e-4)

    def point(modes, **options):
        uz, vz = _pulse_response(t, modes)
        tips = {"tip_uz": 0.01 + uz, "tip_vz": vz, "tip_ux": 0.0 * t, "tip_uy": 0.1 * uz}
        return summarize_point(t, tips, 20.0, "up", h, 0.0, RampOptions(**options),
                               np.full(t.size, 3), np.zeros(t.size))

    damped_hold = point([(16.0, 0.011, 1e-3), (45.0, 0.05, 4e-4)])
    assert damped_hold["state"] == "damped"
    assert "every fitted mode at damping ratio >= 0.0110" in damped_hold["steady_reason"]
    assert damped_hold["damping_ratio"] == pytest.approx(0.011, rel=1e-6)
    # off, or with a near-neutral mode under the decaying one: held on
    assert point([(16.0, 0.011, 1e-3)], damped_zeta=None)["state"] == "transient"
    assert point([(14.0, 0.06, 1e-3), (16.0, 0.0005, 2e-4)])["state"] == "transient"


def test_ramp_options_refuse_a_bad_damped_zeta():
    from master.experiments.ramp import RampOptions
    for bad in (0.0, 0.2, -0.01, "0.01"):
        with pytest.raises(ConfigError, match="damped_zeta"):
            RampOptions(damped_zeta=bad)


def test_ramp_options_refuse_a_bad_transition():
    from master.experiments.ramp import RampOptions
    for bad in (-0.01, 0.3, math.inf, math.nan, "0.01"):
        with pytest.raises(ConfigError, match="transition_s"):
            RampOptions(transition_s=bad)
    assert RampOptions(transition_s=0.0).transition_s == 0.0


def test_a_speed_change_is_smooth_at_both_ends_and_monotone():
    """The cycloidal change: U_from at its start, U_to from its end on, increasing in
    between, with rate and acceleration zero at both ends (so the static load it carries
    has no kink for the plate's high modes to ring at); a step without a duration or a
    speed before."""
    from master.experiments.ramp import _speed_change
    t0, T = 0.4, 0.01
    speed = _speed_change(t0, 20.0, 22.0, T)
    t = np.linspace(t0 - 0.002, t0 + T + 0.002, 1401)
    U = np.array([speed(x) for x in t])
    assert speed(t0) == 20.0 and speed(t0 - 1.0) == 20.0
    assert speed(t0 + T) == 22.0 and speed(t0 + 1.0) == 22.0
    assert speed(t0 + T / 2) == pytest.approx(21.0, abs=1e-12)
    assert np.all(np.diff(U) >= 0.0)
    d = 1e-6
    for edge in (t0, t0 + T):
        rate = (speed(edge + d) - speed(edge - d)) / (2 * d)     # mean rate is 200 m/s^2
        assert abs(rate) < 1e-3
        accel = (speed(edge + d) - 2 * speed(edge) + speed(edge - d)) / d**2
        assert abs(accel) < 1e-3 * 2 * np.pi * 2.0 / T**2         # of its peak
    assert np.max(np.diff(U) / np.diff(t)) == pytest.approx(400.0, rel=1e-4)  # 2x mean
    for step in (_speed_change(t0, None, 22.0, T), _speed_change(t0, 20.0, 22.0, 0.0)):
        assert step(t0) == 22.0 and step(t0 + T / 2) == 22.0


def test_ramp_onset_ignores_the_damping_of_holds_that_start_inside_an_lco():
    """The von Karman `springs` wing at 2 deg on the reduced mesh (its recorded points):
    the holds after the first LCO measure the settling onto the next limit cycle (+0.016
    at 24.24 m/s), which put the crossing at 24.69 m/s against the linearised 22.73 m/s.
    From the holds that start near rest the onset is extrapolated just past the first LCO
    (0.09 m/s at 22.73 m/s)."""
    from master.experiments.ramp import flutter_onsets
    points = _ramp_points([(18.18, 0.01844, 17.03, "decayed", None),
                           (19.70, 0.01694, 16.63, "transient", None),
                           (21.21, 0.01170, 16.15, "transient", None),
                           (22.73, 0.00015, 15.59, "lco", 0.093),
                           (24.24, 0.01624, 15.72, "lco", 0.813),
                           (25.76, -0.03827, 15.92, "lco", 1.428),
                           (27.27, -0.05419, 16.38, "lco", 2.399)])
    onset = flutter_onsets(points)
    w = 0.01170 / (0.01170 - 0.00015)
    assert onset["flutter_speed"] == pytest.approx(21.21 + w * (22.73 - 21.21), abs=1e-9)
    assert onset["flutter_frequency_hz"] == pytest.approx(16.15 + w * (15.59 - 16.15))
    assert onset["flutter_speed"] < 22.76
    # a crossing among the holds from rest is interpolated as before, the later ones unused
    points[3]["damping_ratio"], points[3]["state"] = -0.004, "transient"
    points[4]["damping_ratio"] = 0.3
    onset = flutter_onsets(points)
    w = 0.01170 / (0.01170 + 0.004)
    assert onset["flutter_speed"] == pytest.approx(21.21 + w * (22.73 - 21.21), abs=1e-9)
    # a hold after the LCO whose damping is the zero-amplitude limit of its growth counts
    points[3]["damping_ratio"], points[3]["state"] = 0.00015, "lco"
    points[4]["damping_ratio"], points[4]["damping_from"] = -0.02, "landau"
    onset = flutter_onsets(points)
    w = 0.00015 / (0.00015 + 0.02)
    assert onset["flutter_speed"] == pytest.approx(22.73 + w * (24.24 - 22.73), abs=1e-9)
    # ... and takes the near-neutral hold's pencil damping to zero amplitude by its
    # saturation: zeta - l A^2 / omega
    points[3]["damping_from"], points[3]["damping_amplitude"] = "pencil", 1e-3
    points[4]["landau_saturation"] = 2e4
    zeta3 = 0.00015 - 2e4 * 1e-6 / (2 * np.pi * 15.59)
    assert zeta3 < 0.0
    onset = flutter_onsets(points)
    w = 0.01170 / (0.01170 - zeta3)
    assert onset["flutter_speed"] == pytest.approx(21.21 + w * (22.73 - 21.21), abs=1e-9)
    # an extrapolation beyond the next speed of the ramp is refused
    far = _ramp_points([(18.0, 0.0200, 16.0, "decayed", None),
                        (20.0, 0.0199, 16.0, "lco", 0.06),
                        (22.0, -0.0100, 16.0, "lco", 0.5)])
    assert flutter_onsets(far)["flutter_speed"] is None
