"""Steady lattice: geometry, contract API, CLα against 2π and the Warren-12 wing."""

import math

import numpy as np
import pytest

from fmus.vlm_aero import VlmInputError, VortexLattice, build_lattice, delta_wing_corners

INF = math.inf


@pytest.fixture(scope="module")
def delta():
    return VortexLattice.delta_wing()


def test_delta_wing_geometry(delta):
    assert delta.n_panels == 900
    assert delta.area == pytest.approx(0.381 * 0.381 / 2, rel=1e-12)
    lat = delta.lattice
    # ring leading sides at panel quarter chords, collocation at three quarters
    c = lat.corners
    np.testing.assert_allclose(lat.ring_corners[:-1], c[:-1] + 0.25 * (c[1:] - c[:-1]))
    front, back = 0.5 * (c[:-1, :-1] + c[:-1, 1:]), 0.5 * (c[1:, :-1] + c[1:, 1:])
    np.testing.assert_allclose(lat.collocation, (front + 0.75 * (back - front)).reshape(-1, 2))
    outline = lat.outline
    assert len(outline) == 30 + 30 + 30        # root, trailing edge, leading edge points


def test_contract_steady_api(delta):
    s = delta.steady(alpha=0.035, U=25.0, rho=1.225)
    assert s.dp.shape == (900,)
    q = 0.5 * 1.225 * 25.0 ** 2
    assert s.lift == pytest.approx(s.CL * q * 0.381 * 0.381 / 2, rel=1e-12)
    assert s.CL > 0 and np.all(s.dp > 0)
    # measured: CLα = 3.3382 /rad with the 4-chord wake, 3.3510 with semi-infinite legs
    assert s.CL / 0.035 == pytest.approx(3.3382, abs=2e-4)
    assert delta.steady(0.035, 25.0, 1.225, wake_length=INF).CL / 0.035 == pytest.approx(
        3.3510, abs=2e-4)


def test_linear_in_alpha_and_dynamic_pressure(delta):
    a = delta.steady(0.01, 20.0, 1.2)
    b = delta.steady(-0.03, 20.0, 1.2)
    np.testing.assert_allclose(b.dp, -3 * a.dp, rtol=1e-12)
    c = delta.steady(0.01, 40.0, 0.6)
    np.testing.assert_allclose(c.dp, 2 * a.dp, rtol=1e-12)
    assert c.CL == pytest.approx(a.CL, rel=1e-12)
    zero = delta.steady(0.0, 20.0, 1.2)
    assert np.all(zero.dp == 0.0) and zero.lift == 0.0


def test_two_dimensional_limit_is_two_pi():
    """A single strip of semi-span 2000 chords (mirrored): the 1/4–3/4 rule gives 2π for any
    chordwise count; what remains is the 1/AR tip effect (2/AR = 5e-4 by lifting line)."""
    for n_chord in (1, 4, 12):
        vl = VortexLattice.tapered_wing(1.0, 1.0, 2000.0, 0.0, n_chord=n_chord, n_span=1)
        cla = vl.steady(0.01, 1.0, 1.0, wake_length=INF).CL / 0.01
        assert cla / (2 * np.pi) == pytest.approx(0.99967, abs=2e-5)


def test_rectangular_wings_approach_two_pi_with_aspect_ratio():
    ratios = []
    for ar in (2, 4, 8, 16, 32):
        vl = VortexLattice.tapered_wing(1.0, 1.0, ar / 2, 0.0, n_chord=6, n_span=min(4 * ar, 64))
        ratios.append(vl.steady(0.01, 1.0, 1.0, wake_length=INF).CL / 0.01 / (2 * np.pi))
    ratios = np.array(ratios)
    assert np.all(np.diff(ratios) > 0) and ratios[-1] < 1
    # the deficit shrinks about like 1/AR (lifting line: 2(1+τ)/AR)
    deficit_times_ar = (1 - ratios) * np.array([2, 4, 8, 16, 32])
    assert np.all((deficit_times_ar > 1.0) & (deficit_times_ar < 3.5))
    # measured AR = 4: 3.69 /rad (Helmbold's estimate 3.88 is ~5 % above lifting surface)
    assert ratios[1] * 2 * np.pi == pytest.approx(3.690, abs=0.01)


def warren12(n):
    return VortexLattice.tapered_wing(1.5, 0.5, math.sqrt(2), math.radians(53.54),
                                      n_chord=n, n_span=n)


def test_warren12():
    """Published CLα = 2.743 /rad. Measured here: 2.7927 (16×16, +1.8 %), 2.7719 (32×32,
    +1.05 %), converging from above with refinement; pinned at the 16×16 value."""
    vl = warren12(16)
    assert vl.area == pytest.approx(math.sqrt(2), rel=1e-12)     # half of 2√2
    cla = vl.steady(0.01, 1.0, 1.0, wake_length=INF).CL / 0.01
    assert cla == pytest.approx(2.7927, abs=5e-4)
    assert abs(cla / 2.743 - 1) < 0.02


@pytest.mark.slow
def test_warren12_converges():
    values = [warren12(n).steady(0.01, 1.0, 1.0, wake_length=INF).CL / 0.01
              for n in (8, 16, 32)]
    assert values[0] > values[1] > values[2] > 2.743
    assert values[1] - values[2] < 0.6 * (values[0] - values[1])
    assert abs(values[2] / 2.743 - 1) < 0.011


def test_mirror_equals_explicit_full_span():
    half = VortexLattice.tapered_wing(1.0, 1.0, 2.0, 0.0, n_chord=6, n_span=8)
    corners = half.lattice.corners
    full = np.concatenate([corners[:, :0:-1] * [1, -1], corners], axis=1)
    vl_full = VortexLattice(full)
    assert half.steady(0.01, 1, 1, wake_length=INF).CL == pytest.approx(
        vl_full.steady(0.01, 1, 1, wake_length=INF).CL, rel=1e-11)


@pytest.mark.parametrize("bad, message", [
    (np.full((3, 3, 2), np.nan), "NaN"),
    (np.zeros((3, 3, 2)), "same point"),
    (np.zeros((1, 3, 2)), "shape"),
    (delta_wing_corners(n_chord=3, n_span=3)[:, ::-1], "negative area|clockwise"),
    (delta_wing_corners(n_chord=3, n_span=3)[::-1], "must not decrease"),
])
def test_degenerate_lattice_rejected(bad, message):
    with pytest.raises(VlmInputError, match=message):
        build_lattice(bad)


def test_nonplanar_and_collapsed_lattices_rejected():
    c = np.concatenate([delta_wing_corners(n_chord=2, n_span=2), np.zeros((3, 3, 1))], axis=2)
    build_lattice(c)                                # planar 3-D corners are fine
    c[1, 1, 2] = 0.01
    with pytest.raises(VlmInputError, match="planar"):
        build_lattice(c)
    flat = delta_wing_corners(n_chord=2, n_span=2)
    flat[:, 1] = flat[:, 0]                         # a column of zero width
    with pytest.raises(VlmInputError, match="area"):
        build_lattice(flat)


@pytest.mark.parametrize("kwargs", [dict(alpha=np.nan, U=1, rho=1), dict(alpha=0, U=0, rho=1),
                                    dict(alpha=0, U=-3, rho=1), dict(alpha=0, U=1, rho=0),
                                    dict(alpha=0, U=np.inf, rho=1)])
def test_bad_steady_inputs(kwargs):
    vl = VortexLattice.delta_wing(n_chord=3, n_span=3)
    with pytest.raises(VlmInputError):
        vl.steady(**kwargs)


def test_steady_systems_reuse_the_bound_influence_and_stay_few():
    """Every wake length has its own steady system, built from the lattice's kept A_b
    (bitwise the matrix assembled afresh); only the latest STEADY_CACHE_SIZE stay
    factored, and a length factored again gives the same solution."""
    from fmus.vlm_aero import vortex_lattice as vlm
    from fmus.vlm_aero.influence import steady_influence

    vl = VortexLattice.delta_wing(n_chord=6, n_span=6)
    np.testing.assert_array_equal(
        steady_influence(vl.lattice, 1.3, vl.core_radius, bound=vl._a_b),
        steady_influence(vl.lattice, 1.3, vl.core_radius))
    alpha = math.radians(2.0)
    first = vl.steady(alpha, 20.0, 1.2, wake_length=1.0).gamma
    for length in np.linspace(1.5, 4.0, 2 * vlm.STEADY_CACHE_SIZE):
        vl.steady(alpha, 20.0, 1.2, wake_length=float(length))
    assert len(vl._steady_lu) == vlm.STEADY_CACHE_SIZE
    assert 1.0 not in vl._steady_lu
    np.testing.assert_array_equal(vl.steady(alpha, 20.0, 1.2, wake_length=1.0).gamma, first)
    with pytest.raises(ValueError):
        vl._a_b[0, 0] = 0.0                     # A_b is read-only
