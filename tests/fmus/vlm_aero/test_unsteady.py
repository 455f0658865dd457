"""Unsteady step: purity, checkpoints, serialisation, linearity, Wagner and Theodorsen."""

import copy
import math

import numpy as np
import pytest
from scipy.special import hankel2

from fmus.vlm_aero import (StepInputs, VlmInputError, VlmStateError, VortexLattice,
                           state_from_arrays, state_to_arrays)

DT, U, RHO = 5e-4, 25.0, 1.225


@pytest.fixture(scope="module")
def small():
    return VortexLattice.delta_wing(n_chord=8, n_span=8)


def run(vl, state, inputs, n, dt=DT):
    for _ in range(n):
        state, out = vl.step(state, inputs, dt)
    return state, out


def test_zero_motion_at_zero_alpha_gives_zero_load(small):
    state, out = run(small, small.initial_state(U, DT), StepInputs(U_inf=U, rho=RHO), 20)
    assert np.all(out.dp == 0.0) and out.lift == 0.0 and np.all(state.gamma == 0.0)


def test_linear_in_alpha_and_motion(small):
    rng = np.random.default_rng(0)
    slope, vz = rng.normal(size=(2, small.n_panels)) * 0.01
    s0 = small.initial_state(U, DT)
    _, a = run(small, s0, StepInputs(U, RHO, alpha=0.02), 15)
    _, m = run(small, s0, StepInputs(U, RHO, slope=slope, vz=vz), 15)
    _, both = run(small, s0, StepInputs(U, RHO, alpha=-0.04, slope=3 * slope, vz=3 * vz), 15)
    np.testing.assert_allclose(both.dp, -2 * a.dp + 3 * m.dp, rtol=1e-9,
                               atol=1e-12 * np.abs(both.dp).max())


def test_step_is_pure_and_checkpoints_are_exact(small):
    inputs = StepInputs(U, RHO, alpha=0.03, slope=np.full(small.n_panels, 0.01),
                        vz=np.linspace(-0.1, 0.1, small.n_panels))
    saved_inputs = copy.deepcopy(inputs)
    state, _ = run(small, small.initial_state(U, DT), inputs, 7)
    checkpoint = copy.deepcopy(state)
    before = state_to_arrays(state)
    s1, o1 = small.step(state, inputs, DT)
    for key, value in state_to_arrays(state).items():      # the state was not touched
        assert np.array_equal(value, before[key])
    assert np.array_equal(inputs.slope, saved_inputs.slope)
    assert np.array_equal(inputs.vz, saved_inputs.vz)
    s2, o2 = small.step(checkpoint, inputs, DT)              # roll back and repeat
    assert np.array_equal(o1.dp, o2.dp) and o1.lift == o2.lift
    for key, value in state_to_arrays(s1).items():
        assert np.array_equal(value, state_to_arrays(s2)[key])
    assert not np.shares_memory(s1.gamma_prev, state.gamma)


def test_state_arrays_round_trip_and_validation(small, tmp_path):
    state, _ = run(small, small.initial_state(U, DT), StepInputs(U, RHO, alpha=0.02), 5)
    np.savez(tmp_path / "s.npz", **small.state_to_arrays(state))
    with np.load(tmp_path / "s.npz", allow_pickle=False) as data:
        back = small.state_from_arrays(data)
    _, o1 = small.step(state, StepInputs(U, RHO, alpha=0.02), DT)
    _, o2 = small.step(back, StepInputs(U, RHO, alpha=0.02), DT)
    assert np.array_equal(o1.dp, o2.dp)
    arrays = state_to_arrays(state)
    for mutate, message in [
        (lambda d: d.pop("wake_edges"), "lack"),
        (lambda d: d.__setitem__("gamma", d["gamma"][:-1]), "gamma"),
        (lambda d: d.__setitem__("wake_edges", d["wake_edges"][::-1].copy()), "increase"),
        (lambda d: d.__setitem__("wake_gamma", np.full_like(d["wake_gamma"], np.nan)), "NaN"),
        (lambda d: d.__setitem__("format_version", np.array(99)), "format_version"),
    ]:
        d = dict(arrays)
        mutate(d)
        with pytest.raises(VlmStateError, match=message):
            small.state_from_arrays(d)
    with pytest.raises(VlmStateError, match="strips"):
        state_from_arrays(arrays, n_span=9)


def test_steady_initial_state_is_a_fixed_point_and_matches_steady(small):
    state = small.initial_state(U, DT, steady_alpha=0.02)
    s1, out = run(small, state, StepInputs(U, RHO, alpha=0.02), 3)
    np.testing.assert_allclose(s1.gamma, state.gamma, rtol=1e-12)
    steady = small.steady(0.02, U, RHO, wake_length=state.wake_edges[-1])
    np.testing.assert_allclose(out.dp, steady.dp, rtol=1e-9)


def test_impulsive_start_converges_to_steady(small):
    _, out = run(small, small.initial_state(U, DT), StepInputs(U, RHO, alpha=0.02), 400)
    # the unsteady wake is 122·U·dt long, the steady one wake_chords root chords: 1e-5 apart
    assert out.CL == pytest.approx(small.steady(0.02, U, RHO).CL, rel=2e-5)


def test_wake_matrix_is_built_once_at_constant_speed_and_on_speed_change(small):
    # the exact wake model's cache (the default table model never assembles A_w: see
    # tests/test_vlm_wake.py); the shedding geometry checked here is the same for both
    vl = VortexLattice.delta_wing(n_chord=6, n_span=6, wake_model="exact")
    state = vl.initial_state(U, DT)
    state, _ = run(vl, state, StepInputs(U, RHO, alpha=0.01), 10)
    assert vl.wake_builds == 1
    old = state.wake_edges.copy()
    state, _ = vl.step(state, StepInputs(30.0, RHO, alpha=0.01), DT)
    assert vl.wake_builds == 2
    # the shed wake keeps its geometry: old rows moved 30·dt downstream, lengths unchanged
    kept = len(state.wake_edges) - 1
    np.testing.assert_allclose(np.diff(state.wake_edges)[1:], np.diff(old)[:kept - 1])
    np.testing.assert_allclose(state.wake_edges[1:], (old + 30.0 * DT)[:kept])
    assert state.wake_edges[1] == pytest.approx(30.0 * DT)
    # until the last 25 m/s row has left, the pattern changes every step; then it is fixed
    n_rows = state.n_wake_rows
    state, _ = run(vl, state, StepInputs(30.0, RHO, alpha=0.01), n_rows + 3)
    builds = vl.wake_builds
    state, _ = run(vl, state, StepInputs(30.0, RHO, alpha=0.01), 5)
    assert vl.wake_builds == builds
    np.testing.assert_allclose(np.diff(state.wake_edges), 30.0 * DT, rtol=1e-9)


def test_growing_wake_from_rest_equals_prefilled_wake(small):
    inputs = StepInputs(U, RHO, alpha=0.02)
    _, a = run(small, small.initial_state(), inputs, 30)
    _, b = run(small, small.initial_state(U, DT), inputs, 30)
    np.testing.assert_allclose(a.dp, b.dp, rtol=1e-10, atol=1e-12 * np.abs(a.dp).max())


@pytest.mark.parametrize("inputs, dt, message", [
    (StepInputs(np.nan, RHO), DT, "U_inf"), (StepInputs(0.0, RHO), DT, "U_inf"),
    (StepInputs(-1.0, RHO), DT, "U_inf"), (StepInputs(U, 0.0), DT, "rho"),
    (StepInputs(U, RHO, alpha=np.inf), DT, "alpha"), (StepInputs(U, RHO), 0.0, "dt"),
    (StepInputs(U, RHO), np.nan, "dt"),
    (StepInputs(U, RHO, slope=np.zeros(3)), DT, "shape"),
    (StepInputs(U, RHO, vz=np.full(64, np.nan)), DT, "NaN"),
])
def test_bad_step_inputs(small, inputs, dt, message):
    with pytest.raises(VlmInputError, match=message):
        small.step(small.initial_state(U, DT), inputs, dt)


def test_foreign_state_rejected(small):
    other = VortexLattice.delta_wing(n_chord=4, n_span=4)
    with pytest.raises(VlmInputError, match="does not belong"):
        small.step(other.initial_state(U, DT), StepInputs(U, RHO), DT)


# -- 2-D references on a strip of semi-span 2000 chords (aspect ratio 4000) ---------------
def strip(n_chord, wake_chords):
    return VortexLattice.tapered_wing(1.0, 1.0, 2000.0, 0.0, n_chord=n_chord, n_span=1,
                                      wake_chords=wake_chords)


def test_wagner_indicial_lift():
    """Step in α at t = 0, U·dt = panel chord (16 panels): lift / steady lift against
    R.T. Jones's Φ(s). Measured: |Δ| ≤ 0.0100 for s ≥ 2, ≤ 0.0051 for s ≥ 4 (part of it is
    Jones's own ~0.5 % error; the first chord of travel carries the discrete start)."""
    n, c, u = 16, 1.0, 1.0
    dt = c / (n * u)
    vl = strip(n, wake_chords=12)
    steady = vl.steady(0.01, u, 1.0, wake_length=math.inf).lift
    state, s, ratio = vl.initial_state(u, dt), [], []
    for _ in range(int(20 / (2 * u * dt / c))):
        state, out = vl.step(state, StepInputs(u, 1.0, alpha=0.01), dt)
        s.append(2 * u * state.time / c)
        ratio.append(out.lift / steady)
    s, ratio = np.array(s), np.array(ratio)
    jones = 1 - 0.165 * np.exp(-0.0455 * s) - 0.335 * np.exp(-0.3 * s)
    assert np.abs(ratio - jones)[s >= 2].max() < 0.011
    assert np.abs(ratio - jones)[s >= 4].max() < 0.006
    assert ratio[np.argmin(abs(s - 1.0))] == pytest.approx(0.6143, abs=1e-3)


def theodorsen_C(k):
    return hankel2(1, k) / (hankel2(1, k) + 1j * hankel2(0, k))


def plunge_lift(k, n_chord, periods=6, fit_periods=2):
    """Complex lift per span of plunge h = h0 sin ωt over the last periods, and theory
    L = 2πρU²h0 [k²/2 − ik C(k)] (non-circulatory plus circulatory, Theodorsen)."""
    u, c, h0 = 1.0, 1.0, 0.01
    b, dt = c / 2, c / (n_chord * u)
    w = k * u / b
    vl = strip(n_chord, wake_chords=200)
    state = vl.initial_state(u, dt)
    period = 2 * np.pi / w
    t, lift = [], []
    for i in range(int(round(periods * period / dt))):
        ti = (i + 1) * dt
        vz = np.full(vl.n_panels, h0 * w * np.cos(w * ti))
        state, out = vl.step(state, StepInputs(u, 1.0, vz=vz), dt)
        t.append(ti)
        lift.append(out.lift / 2000.0)
    t, lift = np.array(t), np.array(lift)
    m = t > t[-1] - fit_periods * period
    basis = np.column_stack([np.sin(w * t[m]), np.cos(w * t[m]), np.ones(m.sum()), t[m]])
    coef = np.linalg.lstsq(basis, lift[m], rcond=None)[0]
    theory = 2 * np.pi * u ** 2 * h0 * (k ** 2 / 2 - 1j * k * theodorsen_C(k))
    return complex(coef[0], coef[1]), theory


def test_theodorsen_function_reference_values():
    assert theodorsen_C(0.1) == pytest.approx(0.8319 - 0.1723j, abs=1e-4)
    assert theodorsen_C(0.5) == pytest.approx(0.5979 - 0.1507j, abs=1e-4)


@pytest.mark.parametrize("k, n_coarse, amp_tol, phase_tol_deg", [(0.1, 16, 0.003, 0.4),
                                                                 (0.5, 16, 0.04, 0.5)])
def test_theodorsen_plunge(k, n_coarse, amp_tol, phase_tol_deg):
    """Harmonic plunge, U·dt = panel chord. Measured (amplitude ratio − 1, phase error):
    k = 0.1: 16 panels +0.19 %, +0.34°; 32 panels +0.09 %, +0.17°.
    k = 0.5: 16 panels +3.7 %, +0.44°; 32 panels +1.8 %, +0.23°.
    The error is first order in dt (backward-difference ∂Γ/∂t, wake shed once per step):
    halving the step halves it, and the Richardson extrapolation 2·fine − coarse is within
    0.1 % and 0.05° of Theodorsen at both frequencies."""
    coarse, theory = plunge_lift(k, n_coarse)
    fine, _ = plunge_lift(k, 2 * n_coarse)
    for value, tol in ((coarse, 1.0), (fine, 0.5)):
        assert abs(abs(value) / abs(theory) - 1) < amp_tol * tol
        assert abs(np.degrees(np.angle(value / theory))) < phase_tol_deg * tol
    richardson = 2 * fine - coarse
    assert abs(abs(richardson) / abs(theory) - 1) < 1e-3
    assert abs(np.degrees(np.angle(richardson / theory))) < 0.05
