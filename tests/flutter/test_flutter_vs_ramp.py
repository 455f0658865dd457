"""The linearised flutter analysis against the time-domain onset of ``aefmu ramp``, on the
coarse wing (8 shell elements along the root, an 8 x 8 lattice) at zero incidence."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fmu_fixtures import TEST_CONFIG, aero_fmu, shell_fmu  # noqa: F401

from master import signals as pp
from master.experiments.case import Case
from master.coupling.engine import CouplingSettings
from master.flutter.sweep import flutter
from master.experiments.ramp import Ramp, RampOptions


def test_ramp_onset_agrees_with_the_linearised_analysis(shell_fmu, aero_fmu, tmp_path):  # noqa: F811
    linear = flutter(TEST_CONFIG, 0.0, speeds=[15.0, 17.5, 20.0, 22.5, 25.0], n_modes=8)
    # the coarse wing's bending-torsion flutter (a weak 38 Hz branch follows at 21 m/s)
    assert 5.0 < linear.flutter_frequency_hz < 30.0
    speeds = (19.0, 21.0, 23.0)
    ramp = Ramp(TEST_CONFIG, Case(alpha_deg=0.0), RampOptions(speeds=speeds, dwell=0.5,
                                                              min_dwell=0.5),
                CouplingSettings(tol=1e-6), tmp_path / "ramp",
                fmus={"shell_structure": shell_fmu, "vlm_aero": aero_fmu}).run()
    zeta = np.array([p["damping_ratio"] for p in ramp["points"]])
    freq = np.array([p["frequency_hz"] for p in ramp["points"]])
    print("linear", linear.flutter_speed, linear.flutter_frequency_hz, "ramp",
          ramp["flutter_speed"], ramp["flutter_frequency_hz"], zeta, freq)
    # below the onset the fitted mode decays, above it grows, at the analysis' frequency
    assert zeta[0] > 0 > zeta[-1]
    # within the resolution of a ramp of 2 m/s steps: interpolating zeta linearly between
    # bracketing speeds, and fitting a few cycles per speed
    assert ramp["flutter_speed"] == pytest.approx(linear.flutter_speed, abs=0.3)
    assert ramp["flutter_frequency_hz"] == pytest.approx(linear.flutter_frequency_hz,
                                                         rel=0.03)
    # re-analysing the recorded history with the same post-processing changes nothing
    from master.experiments.ramp import reanalyse
    again = reanalyse(tmp_path / "ramp")
    assert again == ramp
    points = json.loads((tmp_path / "ramp" / "points.json").read_text())
    assert all(p["reanalysed"] for p in points)


def test_a_weak_near_neutral_mode_keeps_a_decaying_hold_on(shell_fmu, aero_fmu,  # noqa: F811
                                                           tmp_path):
    # 12 m/s on the coarse wing: the dominant 5 Hz and 16 Hz responses decay fast, but a
    # weak 38.6 Hz mode (about 2 % of the deflection's energy, but it keeps the tip velocity
    # from decaying) has ζ ~ 0.001: the hold is not cut short
    Ramp(TEST_CONFIG, Case(alpha_deg=0.0), RampOptions(speeds=(12.0,), dwell=0.5),
         CouplingSettings(tol=1e-6), tmp_path / "ramp",
         fmus={"shell_structure": shell_fmu, "vlm_aero": aero_fmu}).run()
    (point,) = json.loads((tmp_path / "ramp" / "points.json").read_text())
    assert point["state"] == "transient" and point["damping_ratio"] > 0.005
    assert point["t_end"] - point["t_start"] == pytest.approx(0.5, abs=1e-9)
    history = np.load(tmp_path / "ramp" / "history.npz")
    after = history["t"] > 0.01
    verdict = pp.damped_response(history["t"][after], history["tip_uz"][after],
                                 history["tip_vz"][after], zeta_min=0.005)
    assert not verdict.damped
