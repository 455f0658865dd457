"""Biot–Savart kernels against closed forms (Katz & Plotkin 2001, §2.11, §10.4.5)."""

import numpy as np
import pytest

from fmus.vlm_aero.biot_savart import planar_upwash, ring_grid_upwash, segment_velocity


def analytic_segment(p, a, b):
    """Γ = 1: |q| = (cos θ1 − cos θ2)/(4π d), direction t × (p − a)."""
    t = (b - a) / np.linalg.norm(b - a)
    rel = p - a
    perp = rel - (rel @ t) * t
    d = np.linalg.norm(perp)
    cos1 = (p - a) @ t / np.linalg.norm(p - a)
    cos2 = (p - b) @ t / np.linalg.norm(p - b)
    return (cos1 - cos2) / (4 * np.pi * d) * np.cross(t, perp / d)


@pytest.mark.parametrize("p", [(0.5, 1.0, 0.0), (2.0, -0.3, 0.7), (-1.5, 0.2, -0.4),
                               (0.1, 0.0, 1e-3)])
def test_finite_segment_matches_closed_form(p):
    a, b, p = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array(p)
    q = segment_velocity(p[None], a[None], b[None], core_radius=1e-9)[0, 0]
    np.testing.assert_allclose(q, analytic_segment(p, a, b), rtol=1e-10, atol=1e-14)


def test_square_ring_centre():
    """Centre of a square ring of side s: |w| = 2√2 Γ/(π s), normal to the ring."""
    s = 0.3
    c = np.array([[0, 0], [0, s], [s, s], [s, 0], [0, 0]], float)
    a3 = np.column_stack([c[:-1], np.zeros(4)])
    b3 = np.column_stack([c[1:], np.zeros(4)])
    centre = np.array([[s / 2, s / 2, 0.0]])
    q = segment_velocity(centre, a3, b3, 1e-9).sum(axis=1)[0]
    np.testing.assert_allclose(q, [0, 0, -2 * np.sqrt(2) / (np.pi * s)], rtol=1e-12, atol=1e-14)
    grid = np.array([[[0, 0], [0, s]], [[s, 0], [s, s]]], float)   # one ring, leading side +y
    w = ring_grid_upwash(centre[:, :2], grid, 1e-9)
    assert w.shape == (1, 1, 1)
    np.testing.assert_allclose(w[0, 0, 0], -2 * np.sqrt(2) / (np.pi * s), rtol=1e-12)


def test_planar_kernel_is_the_z_component():
    rng = np.random.default_rng(1)
    p, a, b = rng.normal(size=(7, 2)), rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    z = lambda x: np.column_stack([x, np.zeros(len(x))])   # noqa: E731
    full = segment_velocity(z(p), z(a), z(b), 1e-3)
    np.testing.assert_allclose(planar_upwash(p, a, b, 1e-3), full[..., 2], rtol=1e-12,
                               atol=1e-14)
    np.testing.assert_allclose(full[..., :2], 0.0, atol=1e-15)
    # chunking does not change anything, bit for bit
    assert np.array_equal(planar_upwash(p, a, b, 1e-3, chunk=1), planar_upwash(p, a, b, 1e-3))


def test_mirror_is_the_image_segment():
    rng = np.random.default_rng(2)
    p, a, b = rng.normal(size=(6, 2)), rng.normal(size=(4, 2)) + 3, rng.normal(size=(4, 2)) + 3
    flip = np.array([1.0, -1.0])
    direct = planar_upwash(p, a, b, 1e-6)
    image = planar_upwash(p, b * flip, a * flip, 1e-6)      # mirrored, traversed reversed
    np.testing.assert_allclose(planar_upwash(p, a, b, 1e-6, mirror_y=True), direct + image,
                               rtol=1e-12, atol=1e-14)


def test_core_cut_off_finite_on_the_segment_and_its_line():
    a, b = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])
    pts = np.array([[0.5, 0.0], [0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.5, 1e-12]])
    w = planar_upwash(pts, a, b, core_radius=1e-3)
    assert np.all(np.isfinite(w))
    np.testing.assert_array_equal(w[:4, 0], 0.0)
    assert abs(w[4, 0]) < 1e-12 * 1e6      # regularised: d/(d²+δ²) · O(1), not 1/d
    # far from the core the cut-off is invisible: relative O(δ²/d²)
    d = 0.05
    exact = planar_upwash(np.array([[0.5, d]]), a, b, 1e-12)[0, 0]
    cored = planar_upwash(np.array([[0.5, d]]), a, b, 1e-4)[0, 0]
    assert abs(cored / exact - 1) < 2 * (1e-4 / d) ** 2


def test_zero_length_segments_give_zero():
    p = np.array([[0.3, 0.4]])
    a = np.array([[1.0, 1.0]])
    assert planar_upwash(p, a, a, 1e-6)[0, 0] == 0.0
    assert np.all(segment_velocity(np.array([[0.3, 0.4, 0.1]]), np.array([[1.0, 1, 0]]),
                                   np.array([[1.0, 1, 0]]), 1e-6) == 0.0)


@pytest.mark.parametrize("mirror", [False, True])
def test_compiled_kernels_give_the_numpy_bits(mirror, monkeypatch):
    """With numba the segment and ring loops are compiled; they repeat the numpy blocks'
    arithmetic operation for operation, so both paths give the same bits, here with a
    point on an end point, one on a segment's line and a zero-length segment."""
    from fmus.vlm_aero import biot_savart as bs

    if bs._compiled_planar is None:
        pytest.skip("numba is not installed: only the numpy path exists")
    rng = np.random.default_rng(7)
    corners = np.stack(np.meshgrid(np.linspace(0.0, 1.0, 6), np.linspace(0.05, 0.6, 5),
                                   indexing="ij"), axis=-1)
    corners += 0.01 * rng.standard_normal(corners.shape)
    corners[2, 3] = corners[2, 2]                       # a collapsed side
    points = np.vstack([rng.uniform(-0.5, 1.5, (40, 2)), corners[1, 1], corners[3, 0]
                        + [0.0, -0.2]])
    seg_a, seg_b = corners[:, :-1].reshape(-1, 2), corners[:, 1:].reshape(-1, 2)
    compiled = (planar_upwash(points, seg_a, seg_b, 1e-4, mirror_y=mirror),
                ring_grid_upwash(points, corners, 1e-4, mirror_y=mirror))
    monkeypatch.setattr(bs, "_compiled_planar", None)
    monkeypatch.setattr(bs, "_compiled_rings", None)
    plain = (planar_upwash(points, seg_a, seg_b, 1e-4, mirror_y=mirror),
             ring_grid_upwash(points, corners, 1e-4, mirror_y=mirror))
    for c, p in zip(compiled, plain):
        assert np.all(np.isfinite(c))
        np.testing.assert_array_equal(c, p)
