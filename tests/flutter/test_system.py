"""The coupled linear system (master/flutter/system.py): the z-domain elimination against the
system's own full state matrix and step, and a typical section against Theodorsen."""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import brentq
from scipy.special import hankel2

from fmus.vlm_aero import VortexLattice
from master.config import config_from_dict
from master.flutter.structure import ModalStructure
from master.flutter.sweep import FlutterAnalysis
from master.flutter.system import AeroelasticSystem, LatticeOperators
from master.flutter.tracking import continuous, initial_branches

COARSE = {"structure": {"n_chord_elements": 8}, "aero": {"n_chord": 8, "n_span": 8}}


@pytest.fixture(scope="module")
def coarse():
    return config_from_dict(COARSE)


# -- the z-domain elimination against the full discrete system ----------------------------
@pytest.mark.parametrize("alpha_deg", [0.0, 3.0])
def test_branches_are_the_dominant_eigenvalues_of_the_full_state_matrix(coarse, alpha_deg):
    """The tracked eigenvalues solve the eigenproblem of the full transition matrix
    (3 n_m + n_p + N n_s states, assembled column by column from the step), and no
    eigenvalue of that matrix outside them comes closer to the unit circle."""
    analysis = FlutterAnalysis(coarse, alpha_deg, n_modes=8)
    system, _ = analysis.system(18.0)
    z, _, _, res = initial_branches(system)
    assert res < 1e-10
    full = np.linalg.eigvals(system.dense_matrix())
    gap = np.abs(full[:, None] - z[None, :]).min(axis=0)
    assert np.all(gap < 1e-8 * np.abs(z))
    others = full[np.abs(full[:, None] - np.concatenate([z, z.conj()])[None, :]).min(axis=1)
                  > 1e-8]
    assert np.abs(others).max() < np.abs(z).min()


def test_eigen_motion_is_reproduced_by_the_full_step(coarse):
    analysis = FlutterAnalysis(coarse, 2.0, n_modes=6)
    system, _ = analysis.system(15.0)
    z, x, _, _ = initial_branches(system)
    X = system.eigen_state(z[1], x[1])
    np.testing.assert_allclose(system.step(X.real) + 1j * system.step(X.imag), z[1] * X,
                               atol=1e-10 * np.abs(X).max())


# -- a typical section against Theodorsen ---------------------------------------------------
def theodorsen(k):
    h1, h0 = hankel2(1, k), hankel2(0, k)
    return h1 / (h1 + 1j * h0)


def theodorsen_flutter(mu, r2, x_a, a, sigma):
    """(U_F / (b w_a), w_F / w_a) of the pitch-plunge section, k method (Im X = 0)
    with Theodorsen's 2-D loads; h down, alpha nose up, a and x_a in semichords."""
    def eig(k):
        C = theodorsen(k)
        l_h, l_a = -1 + 2j * C / k, 1j / k + a + 2 * C / k * (1 / k + 1j * (0.5 - a))
        m_h = -a + 2j * C / k * (a + 0.5)
        m_a = (-1j * (0.5 - a) / k + 1 / 8 + a * a
               + 2 * C / k * (a + 0.5) * (1 / k + 1j * (0.5 - a)))
        A0 = np.array([[-mu + l_h, -mu * x_a + l_a], [-mu * x_a - m_h, -mu * r2 - m_a]])
        return np.sort_complex(scipy.linalg.eigvals(A0, -np.diag([mu * sigma ** 2, mu * r2])))

    ks = np.linspace(0.05, 2.0, 200)
    found = []
    for j in range(2):
        im = np.array([eig(k)[j].imag for k in ks])
        for i in np.flatnonzero(np.sign(im[:-1]) != np.sign(im[1:])):
            k = brentq(lambda k: eig(k)[j].imag, ks[i], ks[i + 1], xtol=1e-14)
            X = eig(k)[j].real
            if X > 0:
                found.append((1 / math.sqrt(X) / k, 1 / math.sqrt(X)))
    return min(found)


def typical_section_flutter(n_chord, mu=20.0, r2=0.25, x_a=0.1, a=-0.2, sigma=0.4):
    """(U_F / (b w_a), w_F / w_a) of the same section in the machinery of master/flutter:
    a rigid chord on a 100-chord-span lattice (one strip, mirrored: nearly 2-D), wake 20
    chords, time step one panel chord of travel."""
    c, rho, w_a = 1.0, 1.225, 2 * math.pi * 5.0
    b, span = c / 2, 100.0 * c
    vl = VortexLattice.tapered_wing(c, c, span, 0.0, n_chord=n_chord, n_span=1,
                                    wake_chords=20.0)
    lat = vl.lattice
    x_ea = b * (1 + a)
    m = mu * math.pi * rho * b * b * span
    M = np.array([[m, -m * x_a * b], [-m * x_a * b, m * r2 * b * b]])   # h up, pitch up
    K = np.diag([m * (sigma * w_a) ** 2, m * r2 * b * b * w_a ** 2])
    xf, xc = lat.force_points[:, 0], lat.collocation[:, 0]
    section = ModalStructure(
        M=M, C=np.zeros((2, 2)), K=K, force=np.vstack([lat.area, -lat.area * (xf - x_ea)]),
        slope=np.column_stack([np.zeros(lat.n_panels), -np.ones(lat.n_panels)]),
        upwash=np.column_stack([np.ones(lat.n_panels), -(xc - x_ea)]))
    ops = LatticeOperators(vl)

    def least_stable(U):
        dt = c / n_chord / U
        z = initial_branches(AeroelasticSystem(section, ops, U, rho, dt))[0]
        g, _, f = continuous(z, dt)
        return g.max(), f[np.argmax(g)]

    U = brentq(lambda U: least_stable(U)[0], 0.8 * 2.2 * b * w_a, 1.2 * 2.2 * b * w_a,
               xtol=1e-6)
    return U / (b * w_a), 2 * math.pi * least_stable(U)[1] / w_a


def test_theodorsen_reference_values():
    np.testing.assert_allclose(theodorsen(0.1), 0.8319 - 0.1723j, atol=1e-4)
    np.testing.assert_allclose(theodorsen(0.5), 0.5979 - 0.1507j, atol=1e-4)


def test_typical_section_converges_to_theodorsen_flutter():
    """mu = 20, r^2 = 0.25, x_a = 0.1, a = -0.2, w_h/w_a = 0.4: the discrete lattice's
    flutter speed and frequency approach Theodorsen's at first order in the panel size
    (= the time step), and their Richardson extrapolation agrees to 0.2 %."""
    U_ref, w_ref = theodorsen_flutter(20.0, 0.25, 0.1, -0.2, 0.4)
    coarse_u, coarse_w = typical_section_flutter(16)
    fine_u, fine_w = typical_section_flutter(32)
    assert abs(coarse_u / U_ref - 1) < 0.006 and abs(fine_u / U_ref - 1) < 0.0025
    assert abs(coarse_w / w_ref - 1) < 0.021 and abs(fine_w / w_ref - 1) < 0.011
    assert abs((2 * fine_u - coarse_u) / U_ref - 1) < 0.002
    assert abs((2 * fine_w - coarse_w) / w_ref - 1) < 0.002
