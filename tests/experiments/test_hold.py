"""One verdict per hold (master/experiments/hold.py) on synthetic holds with known
answers: decayed, damped, LCO, growing; and the stopping rule and the point summary
saying the same of each."""

from __future__ import annotations

import numpy as np
import pytest

from master.experiments import hold
from master.experiments.ramp import Ramp, RampOptions
from synthetic import pulse_response

DT, H = 5e-4, 1.6e-3


def tips_of(t, uz, vz):
    return {"tip_uz": 0.01 + uz, "tip_vz": vz, "tip_ux": 0.0 * t, "tip_uy": 0.1 * uz}


def modal_hold(modes, duration=0.6, t=None):
    t = np.arange(DT, duration + DT / 2, DT) if t is None else t
    return (t, *pulse_response(t, modes))


def cycle_hold(amplitude_vz, f=16.0, duration=1.5):
    t = np.arange(DT, duration + DT / 2, DT)
    w = 2 * np.pi * f
    return t, amplitude_vz / w * np.sin(w * t), amplitude_vz * np.cos(w * t)


HOLDS = {
    "decayed": (modal_hold([(16.0, 0.05, 1e-4)]), "decayed"),
    "damped": (modal_hold([(16.0, 0.011, 1e-3), (45.0, 0.05, 4e-4)]), "damped"),
    "lco": (cycle_hold(0.5), "lco"),
    "small cycle": (cycle_hold(0.02), "transient"),
    "growing": (modal_hold([(16.0, -0.01, 1e-3)]), "transient"),
    "growing below the floor": (modal_hold([(16.0, -0.01, 1e-6)]), "transient"),
    "near neutral": (modal_hold([(14.0, 0.06, 1e-3), (16.0, 0.0005, 2e-4)]), "transient"),
}


def judge(t, uz, vz, options=RampOptions(), from_lco=False, **kw):
    record = hold.judged_record(t, tips_of(t, uz, vz), 0.0, options.disturbance_s)
    ta, c = record
    return hold.verdict(ta, c["tip_uz"], c["tip_vz"], options, from_lco, **kw)


def summary_and_stop(t, uz, vz, options=RampOptions(), from_lco=False):
    """(the point summary's state, the stopping rule's verdict) at the end of the hold."""
    tips = tips_of(t, uz, vz)
    point = hold.summarize_point(t, tips, 20.0, "up", H, 0.0, options,
                                 np.full(t.size, 2), np.zeros(t.size), from_lco=from_lco)
    ramp = Ramp.__new__(Ramp)
    ramp.options = options
    stop = ramp._verdict(t, tips["tip_vz"], tips["tip_uz"], 0.0, from_lco)
    return point, stop


@pytest.mark.parametrize("name", HOLDS)
def test_the_verdict_on_a_synthetic_hold(name):
    (t, uz, vz), expected = HOLDS[name]
    found = judge(t, uz, vz)
    assert found.state == expected, found.reason
    assert found.steady == (expected in hold.STEADY)


@pytest.mark.parametrize("name", HOLDS)
def test_the_point_summary_and_the_stopping_rule_agree(name):
    (t, uz, vz), expected = HOLDS[name]
    point, stop = summary_and_stop(t, uz, vz)
    assert point["state"] == stop == expected, point["steady_reason"]
    if name == "small cycle":
        assert point["tip_vz_amplitude"] is None
        assert "below the LCO floor 0.05 m/s" in point["steady_reason"]
    if name == "lco":
        np.testing.assert_allclose(point["tip_vz_amplitude"], 0.5, rtol=1e-6)


def test_they_agree_on_a_hold_with_rejected_steps():
    """Halved steps in places (rejections): both judge the record resampled onto the base
    step (the stopping rule used to judge it as recorded)."""
    t = np.arange(DT, 0.6 + DT / 2, DT)
    halves = (t > 0.2) & (t < 0.26)
    t = np.sort(np.concatenate([t, t[halves] - DT / 2]))
    for modes, expected in (([(16.0, 0.011, 1e-3), (45.0, 0.05, 4e-4)], "damped"),
                            ([(16.0, -0.01, 1e-3)], "transient")):
        point, stop = summary_and_stop(*modal_hold(modes, t=t))
        assert point["state"] == stop == expected


def test_a_decay_below_the_floor_that_grows_is_not_decayed():
    """Either sign of growth keeps a small response from counting as decayed: the tip
    velocity's last cycles rising (the stopping rule's old test) or a negative fitted
    damping (the point summary's)."""
    t, uz, vz = HOLDS["growing below the floor"][0]
    grows = judge(t, uz, vz)
    assert grows.state == "transient" and "tip velocity grows" in grows.reason
    t, uz, vz = HOLDS["decayed"][0]
    assert judge(t, uz, vz).state == "decayed"
    negative = judge(t, uz, vz, damping_ratio=-0.002)
    assert negative.state == "transient" and "fitted mode grows" in negative.reason
    assert judge(t, uz, vz, damping_ratio=0.002).state == "decayed"


def test_a_hold_that_starts_in_an_lco_is_not_damped():
    (t, uz, vz), _ = HOLDS["damped"]
    point, stop = summary_and_stop(t, uz, vz, from_lco=True)
    assert point["state"] == stop == "transient"
    point, stop = summary_and_stop(t, uz, vz, options=RampOptions(damped_zeta=None))
    assert point["state"] == stop == "transient"
    assert hold.starts_in_lco([{"state": "lco"}]) and not hold.starts_in_lco([])


def test_a_record_too_short_is_transient():
    t = np.arange(DT, 0.02 + DT / 2, DT)                  # 40 samples, 20 after the pulse
    uz, vz = pulse_response(t, [(16.0, 0.05, 1e-4)])
    assert hold.judged_record(t, tips_of(t, uz, vz), 0.0, 0.01) is None
    point, stop = summary_and_stop(t, uz, vz)
    assert point["state"] == stop == "transient" and point["steady_reason"] == "too short"
