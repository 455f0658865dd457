"""Warm start of a repeated Newmark step (ShellModel.step's ``guess``).

The co-simulation master repeats each coupled step from the same start state with a
pressure that converges to a fixed point; each attempt may start from the previous one.
Checked here: purity (bitwise repeat, the cold step untouched), agreement with the cold step
to the Newton tolerance, the saving in Newton iterations, and refusal of a guess that cannot
be an attempt of this step.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest

from fmus.shell_structure import ShellInputError, ShellState, delta_wing_model

DT = 5e-4


def _pressure_field(mesh) -> np.ndarray:
    """(n_nodes,) Pa: about 15 Pa, highest at the leading edge, as a steady lift."""
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    return 15.0 * (1.5 - (x - y) / 0.381)


def _pressure_shape(mesh) -> np.ndarray:
    """(n_nodes,) smooth field in [-1, 1]: the shape of the subiteration changes."""
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    return np.cos(3 * x / 0.381) * np.sin(2 + 4 * y / 0.381)


def _subiteration_pressures(p, shape, n: int = 4) -> list[np.ndarray]:
    """p_k -> p with changes shrinking tenfold, from 1 % of p, as a coupling converges."""
    return [p * (1.0 + 1e-2 * 10.0 ** -k * shape) for k in range(n)]


def _large_amplitude_case(theory: str, n_chord: int):
    """(model, start state, p, shape): the wing deflected by p (static solution), set
    vibrating in its first mode, after a few steps (so that the start state carries an
    iteration matrix of its own)."""
    mesh, model = delta_wing_model(n_chord_elements=n_chord, theory=theory)
    tip = mesh.node_sets["tip"][0]
    p = _pressure_field(mesh)
    u0 = model.static(pressure=p, steps=4)
    f_hz, shapes = model.modes(1)
    mode = shapes[0] / shapes[0][tip, 2]
    state = model.initial_state(u0=u0, v0=4.0 * model.thickness * 2 * np.pi * f_hz[0] * mode)
    for _ in range(4):
        state, _ = model.step(state, p, DT)
    return model, state, p, _pressure_shape(mesh)


@pytest.fixture(scope="module")
def wing():
    return _large_amplitude_case("corotational", n_chord=12)


def _assert_states_identical(a: ShellState, b: ShellState) -> None:
    assert a.t == b.t and a.tangent_dt == b.tangent_dt
    for name in ("u", "v", "a", "tangent_u", "tangent_v", "tangent_p"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def _increment_difference(model, a: ShellState, b: ShellState, start: ShellState) -> float:
    """max |u_a - u_b| / max |u_b - u_start|, rotations times the mean element size
    (the measure of the step's displacement criterion)."""
    w = np.r_[np.ones(3), np.full(3, model._element_size)]
    return float(np.abs((a.u - b.u) * w).max() / np.abs((b.u - start.u) * w).max())


def test_repeated_warm_step_is_bitwise_identical(wing):
    model, state, p, shape = wing
    p1, p2 = _subiteration_pressures(p, shape, 2)
    first, _ = model.step(state, p1, DT)
    a, info_a = model.step(state, p2, DT, guess=first)
    model._factor_cache.clear()                    # a restored process: matrices rebuilt
    b, info_b = model.step(state, p2, DT, guess=copy.deepcopy(first))
    _assert_states_identical(a, b)
    assert info_a == info_b


def test_cold_step_is_unchanged_by_warm_steps_and_inputs_untouched(wing):
    model, state, p, shape = wing
    pressures = _subiteration_pressures(p, shape)
    cold_before, info_before = model.step(state, pressures[-1], DT)
    saved_state = copy.deepcopy(state)
    guess = None
    for pk in pressures:                  # fills the LU cache with the attempts' matrices
        new, _ = model.step(state, pk, DT, guess=guess)
        saved_guess = copy.deepcopy(guess)
        if guess is not None:
            _assert_states_identical(guess, saved_guess)
        guess = new
    _assert_states_identical(state, saved_state)
    cold_after, info_after = model.step(state, pressures[-1], DT, guess=None)
    _assert_states_identical(cold_before, cold_after)
    assert info_before == info_after


@pytest.mark.parametrize("tol", [1e-6, 1e-8])
def test_warm_and_cold_steps_agree_to_the_newton_tolerance(wing, tol):
    model, state, p, shape = wing
    pressures = _subiteration_pressures(p, shape)
    guess, colds = None, []
    for pk in pressures:
        warm, _ = model.step(state, pk, DT, tol=tol, guess=guess)
        cold, _ = model.step(state, pk, DT, tol=tol)
        assert _increment_difference(model, warm, cold, state) <= tol
        guess = warm
        colds.append(cold)
    # the test can fail: a warm step that returned its guess unchanged would miss the
    # first change of pressure by more than the bound
    assert _increment_difference(model, colds[0], colds[1], state) > 30 * tol


@pytest.mark.parametrize("theory", ["linear", "von_karman"])
def test_warm_start_of_the_other_theories_agrees_with_cold(theory):
    model, state, p, shape = _large_amplitude_case(theory, n_chord=6)
    p1, p2 = _subiteration_pressures(p, shape, 2)
    first, _ = model.step(state, p1, DT)
    warm, info = model.step(state, p2, DT, guess=first)
    cold, _ = model.step(state, p2, DT)
    assert _increment_difference(model, warm, cold, state) <= 1e-6
    assert info.refactorizations == 0


def test_warm_start_needs_fewer_iterations_and_no_refactorization(wing):
    model, state, p, shape = wing
    pressures = _subiteration_pressures(p, shape)
    cold = [model.step(state, pk, DT)[1] for pk in pressures[1:]]
    warm, guess = [], model.step(state, pressures[0], DT)[0]
    for pk in pressures[1:]:
        guess, info = model.step(state, pk, DT, guess=guess)
        warm.append(info)
    cold_iterations = sum(i.newton_iterations for i in cold)
    warm_iterations = sum(i.newton_iterations for i in warm)
    assert warm_iterations <= 0.6 * cold_iterations
    assert sum(i.refactorizations for i in warm) == 0
    # the same pressure again: the guess already solves it (one correction at most)
    again, info = model.step(state, pressures[-1], DT, guess=guess)
    assert info.newton_iterations <= 1
    assert _increment_difference(model, again, guess, state) <= 1e-6


def test_bad_guess_is_refused(wing):
    model, state, p, _ = wing
    result, _ = model.step(state, p, DT)
    with pytest.raises(ShellInputError, match="guess is a tuple"):
        model.step(state, p, DT, guess=model.step(state, p, DT))     # (state, info)
    later, _ = model.step(result, p, DT)
    with pytest.raises(ShellInputError, match=r"guess.t = .* state.t \+ dt"):
        model.step(state, p, DT, guess=later)                        # another step
    with pytest.raises(ShellInputError, match="guess.t"):
        model.step(state, p, DT / 2, guess=result)                   # another dt
    other_mesh, other = delta_wing_model(n_chord_elements=6)
    foreign, _ = other.step(other.initial_state(t0=state.t), np.zeros(other.n_nodes), DT)
    with pytest.raises(ShellInputError, match=r"guess.u has shape \(\d+, 6\): expected"):
        model.step(state, p, DT, guess=foreign)                      # another mesh
    with pytest.raises(ShellInputError, match="guess.tangent_dt"):
        model.step(state, p, DT, guess=replace(result, tangent_dt=0.0))
    broken = ShellState(result.t, np.full_like(result.u, np.nan), result.v, result.a,
                        result.tangent_u, result.tangent_v, result.tangent_p,
                        result.tangent_dt)
    with pytest.raises(ShellInputError, match="NaN"):
        model.step(state, p, DT, guess=broken)


def test_case_is_at_large_amplitude(wing):
    model, state, _, _ = wing
    assert np.abs(state.u[:, 2]).max() > 10 * model.thickness


def test_a_guess_newton_cannot_start_from_falls_back_to_the_cold_step(wing):
    model, state, p, _ = wing
    cold, cold_info = model.step(state, p, DT)
    rng = np.random.default_rng(0)
    noisy = cold.u.copy()               # rough at the mesh scale: Newton diverges from it
    noisy[:, 2] += 1e-2 * rng.standard_normal(model.n_nodes)
    noisy[:, 3:] += 0.3 * rng.standard_normal((model.n_nodes, 3))
    noisy.reshape(-1)[model.fixed] = 0.0
    result, info = model.step(state, p, DT, guess=replace(cold, u=noisy))
    _assert_states_identical(result, cold)
    assert info.newton_iterations > cold_info.newton_iterations
    assert info.refactorizations == cold_info.refactorizations
