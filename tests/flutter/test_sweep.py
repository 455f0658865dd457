"""The analysis over the speeds (master/flutter/sweep.py): invariance at alpha = 0, modal
truncation, no crossing, the speeds refused, a retried speed step, and the refined onset."""

import json

import numpy as np
import pytest

from master.config import config_from_dict
from master.errors import ConfigError
from master.flutter import sweep
from master.flutter.sweep import FlutterAnalysis, flutter

COARSE = {"structure": {"n_chord_elements": 8}, "aero": {"n_chord": 8, "n_span": 8}}


@pytest.fixture(scope="module")
def coarse():
    return config_from_dict(COARSE)


# -- the wing ---------------------------------------------------------------------------------
def test_alpha_zero_is_the_same_for_every_theory_and_root_condition(coarse):
    """The linearisation about the flat plate does not depend on the theory, nor on the
    root's in-plane condition (the bending modes do not see ux, uy, rz)."""
    speeds = [14.0, 22.0]
    reference = None
    for theory in ("corotational", "von_karman", "linear"):
        for bc in ("fixed", "springs"):
            r = flutter(coarse, 0.0, bc, theory, speeds, n_modes=6, refine=False)
            z = np.array([p.z for p in r.points])
            if reference is None:
                reference = z
            else:
                np.testing.assert_allclose(z, reference, rtol=1e-9, atol=1e-12)


def test_more_modes_do_not_move_the_flutter_speed(coarse):
    """Coarse wing, alpha = 0: the bending-torsion flutter speed and frequency with 8,
    12 and 16 deformed-state modes agree to 0.1 % (the coarse mesh's weak single-mode
    instability near 55 Hz starts below these speeds and is not a crossing here), and so
    do the two lowest branches' eigenvalues."""
    results = [flutter(coarse, 0.0, speeds=[19.0, 21.5], n_modes=n, refine=False)
               for n in (8, 12, 16)]
    speeds = np.array([r.flutter_speed for r in results])
    freqs = np.array([r.flutter_frequency_hz for r in results])
    assert np.all(np.abs(speeds / speeds[-1] - 1) < 1e-3)
    assert np.all(np.abs(freqs / freqs[-1] - 1) < 1e-3)
    assert all(r.coalescing_modes[0]["mode"] in (1, 2) for r in results)
    for r in results[:-1]:
        for p, ref in zip(r.points, results[-1].points):
            np.testing.assert_allclose(np.log(p.z[:2]), np.log(ref.z[:2]), rtol=2e-3)


def test_no_crossing_gives_null(coarse):
    r = flutter(coarse, 0.0, speeds=[5.0, 6.0], n_modes=4)
    assert r.flutter_speed is None and r.crossings == []
    data = json.loads(json.dumps(r.summary()))
    assert data["flutter_speed"] is None and data["flutter_frequency_hz"] is None


def test_speeds_that_do_not_increase_are_refused_before_the_cores_are_built(coarse,
                                                                             monkeypatch):
    monkeypatch.setattr(sweep, "CorePieces", None)         # building them would fail
    with pytest.raises(ConfigError, match="increase"):
        flutter(coarse, 0.0, speeds=[20.0, 10.0])


def test_a_retried_speed_follows_the_basis_of_the_point_it_starts_from(coarse, monkeypatch):
    """After a speed step too large for the branches, the step is halved and the far speed
    retried from the point halfway. Its deformed-state basis must follow that point's
    basis, not the basis of the failed attempt at the same speed (which would make the
    retry repeat the failure: the soft-spring wing at 14.66 m/s did)."""
    analysis = FlutterAnalysis(coarse, 3.0, n_modes=6)
    start = analysis.point(10.0, None)
    failed_attempt, _ = analysis.system(14.0)            # solved, then given up on
    halfway = analysis.point(12.0, start)
    references = []
    real = sweep.wing_structure

    def spy(cores, static, n_modes, reference=None, **kwargs):
        references.append(reference)
        return real(cores, static, n_modes, reference=reference, **kwargs)

    monkeypatch.setattr(sweep, "wing_structure", spy)
    retry = analysis.point(14.0, halfway)
    assert references[0] is halfway.structure.shapes
    assert references[0] is not failed_attempt.s.shapes
    # the retry's static equilibrium equals the cold one to its tolerance
    np.testing.assert_allclose(retry.static.u, analysis.system(14.0)[1].u, rtol=0,
                               atol=1e-6 * np.abs(retry.static.u).max())


def test_a_retried_speed_reuses_its_equilibrium_and_modes(coarse, monkeypatch):
    """The equilibrium and the deformed-state modes at a speed do not depend on the path
    that reached it: a retried speed takes them from the failed attempt instead of
    solving again, and only its basis follows the new starting point."""
    analysis = FlutterAnalysis(coarse, 3.0, n_modes=6)
    start = analysis.point(10.0, None)
    failed_attempt, static = analysis.system(14.0)
    halfway = analysis.point(12.0, start)
    solved = []
    real = sweep.static_aeroelastic
    monkeypatch.setattr(sweep, "static_aeroelastic",
                        lambda *a, **k: solved.append(a[2]) or real(*a, **k))
    retry = analysis.point(14.0, halfway)
    assert solved == []
    assert retry.static is static
    assert failed_attempt.s.shapes is not retry.structure.shapes
    # the same point solved cold, by an analysis that never saw 14 m/s
    fresh = FlutterAnalysis(coarse, 3.0, n_modes=6)
    monkeypatch.setattr(sweep, "static_aeroelastic", real)
    cold = fresh.point(14.0, halfway)
    np.testing.assert_allclose(retry.structure.frequencies_hz, cold.structure.frequencies_hz,
                               rtol=1e-9)
    np.testing.assert_allclose(retry.z, cold.z, rtol=0, atol=1e-9)


def test_refined_onset_is_a_root_of_the_growth_rate(coarse):
    """The refinement stops once the next regula-falsi estimate moves the speed by less
    than a tenth of its tolerance: the reported onset's growth rate is then that small
    against the rates of the bracketing grid points."""
    result = flutter(coarse, 2.0, speeds=[18.0, 20.0, 22.0, 24.0], n_modes=6)
    k = result.flutter_branch
    a = [p for p in result.points if p.U <= result.flutter_speed][-1]
    b = next(p for p in result.points if p.U > result.flutter_speed)
    analysis = FlutterAnalysis(coarse, 2.0, n_modes=6)
    near = analysis.point(a.U, None)
    at = analysis._advance(near, result.flutter_speed)
    slope = (b.growth[k] - a.growth[k]) / (b.U - a.U)
    assert abs(at.growth[k] / slope) < 1e-4            # m/s from the root
