"""The shell's time-integration state and its arrays (state.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fmus.shell_structure import (ShellInputError, ShellState, pseudo_acceleration,
                                  state_from_arrays, state_to_arrays)

N = 5


def _state(a_hat: bool) -> ShellState:
    rng = np.random.default_rng(1)
    arrays = [rng.standard_normal((N, 6)) for _ in range(5)]
    return ShellState(0.25, *arrays, rng.standard_normal(N), 5e-4,
                      rng.standard_normal((N, 6)) if a_hat else None)


@pytest.mark.parametrize("a_hat", [False, True])
def test_the_arrays_round_trip_exactly(a_hat):
    state = _state(a_hat)
    arrays = state_to_arrays(state)
    assert set(arrays) == {"t", "u", "v", "a", "tangent_u", "tangent_v", "tangent_p",
                           "tangent_dt", "a_hat"}
    back = state_from_arrays(arrays, N)
    for name, value in state_to_arrays(back).items():
        np.testing.assert_array_equal(value, arrays[name])
    np.testing.assert_array_equal(pseudo_acceleration(back), pseudo_acceleration(state))
    assert isinstance(back.t, float) and isinstance(back.tangent_dt, float)


def test_the_arrays_are_copies():
    state = _state(True)
    arrays = state_to_arrays(state)
    arrays["u"][:] = 0.0
    assert np.abs(state.u).max() > 0
    back = state_from_arrays(state_to_arrays(state))
    back.u[:] = 0.0
    assert np.abs(state.u).max() > 0


def test_a_state_saved_without_a_hat_is_newmarks():
    arrays = state_to_arrays(_state(False))
    del arrays["a_hat"]
    back = state_from_arrays(arrays, N)
    assert back.a_hat is None
    np.testing.assert_array_equal(pseudo_acceleration(back), back.a)


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("tangent_v"), "lacks tangent_v"),
    (lambda d: d.update(u=np.zeros((N + 1, 6))), r"field u has shape \(6, 6\), expected \(5, 6\)"),
    (lambda d: d.update(tangent_p=np.zeros(N + 1)), "field tangent_p has shape"),
    (lambda d: d.update(a_hat=np.zeros((N, 3))), "field a_hat has shape"),
    (lambda d: d.update(t=np.zeros(2)), "field t must be a scalar"),
    (lambda d: d["v"].__setitem__((0, 0), np.nan), "field v holds NaN or infinity"),
])
def test_a_bad_array_is_refused_with_its_name(change, message):
    arrays = state_to_arrays(_state(True))
    change(arrays)
    with pytest.raises(ShellInputError, match=message):
        state_from_arrays(arrays, N)


def test_a_state_is_frozen():
    with pytest.raises(AttributeError):
        _state(False).t = 1.0
    assert replace(_state(False), t=1.0).t == 1.0
