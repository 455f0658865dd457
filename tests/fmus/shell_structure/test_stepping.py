"""A communication step of the shell core (stepping.py): substeps and the warm start.

Checked directly, without FMI: the number and length of the substeps; that a step is the
substeps of ShellModel.step bit for bit; that a retry from a bitwise equal start state
(a restored state) repeats the last attempt bitwise for identical inputs and otherwise
starts Newton from it, agreeing with the cold step to the Newton tolerance in fewer
iterations; that any other start state, a failed step or forget() gives the cold step.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest

from fmus.shell_structure import (ConvergenceError, ShellError, delta_wing_model,
                                  state_from_arrays, state_to_arrays)
from fmus.shell_structure.stepping import Stepper, substeps

H = 1e-3            # communication step, s
MAX_SUBSTEP = 5e-4  # s: two substeps


class Recording:
    """The model, its step calls recorded as (dt, warm-started?); raises
    ConvergenceError while ``fail`` is set."""

    def __init__(self, model):
        self.model, self.calls, self.fail = model, [], False

    def step(self, state, pressure, dt, tol=1e-6, guess=None):
        self.calls.append((dt, guess is not None))
        if self.fail:
            raise ConvergenceError("asked to fail", iterations=3)
        return self.model.step(state, pressure, dt, tol=tol, guess=guess)


@pytest.fixture(scope="module")
def wing():
    """(model, a vibrating start state with an iteration matrix of its own, p)."""
    mesh, model = delta_wing_model(n_chord_elements=8)
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    p = 15.0 * (1.5 - (x - y) / 0.381)                      # Pa, a lift-like field
    tip = mesh.node_sets["tip"][0]
    f_hz, shapes = model.modes(1)
    mode = shapes[0] / shapes[0][tip, 2]
    state = model.initial_state(v0=4.0 * model.thickness * 2 * np.pi * f_hz[0] * mode)
    for _ in range(3):
        state, _ = model.step(state, p, MAX_SUBSTEP)
    return model, state, p


def _assert_states_equal(a, b):
    for name, value in state_to_arrays(a).items():
        np.testing.assert_array_equal(value, state_to_arrays(b)[name], err_msg=name)


@pytest.mark.parametrize("step_size, max_substep, n", [
    (1e-3, 1e-3, 1), (2.5e-3, 1e-3, 3), (3e-4, 1e-3, 1), (7e-3, 1e-3, 7),
    (1e-3 * (1 + 1e-10), 1e-3, 1),       # within 1e-9 of max_substep: not one more
    (1e-3 * (1 + 1e-6), 1e-3, 2),
])
def test_substeps_are_equal_and_none_longer_than_max_substep(step_size, max_substep, n):
    n_sub, dt = substeps(step_size, max_substep)
    assert n_sub == n
    assert dt == step_size / n
    assert dt <= max_substep * (1 + 1e-9)


def test_a_communication_step_is_its_substeps_bit_for_bit(wing):
    model, state, p = wing
    recording = Recording(model)
    new, iterations = Stepper(recording, state_to_arrays).advance(state, p, 3 * H / 2,
                                                                  MAX_SUBSTEP, 1e-6)
    assert recording.calls == [(H / 2, False)] * 3
    expected, total = state, 0
    for _ in range(3):
        expected, info = model.step(expected, p, H / 2, tol=1e-6)
        total += info.newton_iterations
    _assert_states_equal(new, expected)
    assert iterations == total and new.t == state.t + 3 * (H / 2)


def test_inputs_are_not_modified(wing):
    model, state, p = wing
    frozen, p_before = state_to_arrays(state), p.copy()
    Stepper(model, state_to_arrays).advance(state, p, H, MAX_SUBSTEP, 1e-6)
    _assert_states_equal(state, state_from_arrays(frozen))
    np.testing.assert_array_equal(p, p_before)


def test_a_retry_from_the_restored_state_with_the_same_inputs_repeats_bitwise(wing):
    model, state, p = wing
    recording = Recording(model)
    stepper = Stepper(recording, state_to_arrays)
    first, first_its = stepper.advance(state, p, H, MAX_SUBSTEP, 1e-6)
    stepper.advance(first, p, H, MAX_SUBSTEP, 1e-6)               # the run goes on ...
    restored = state_from_arrays(state_to_arrays(state))          # ... and is set back
    again, its = stepper.advance(restored, p, H, MAX_SUBSTEP, 1e-6)
    # the attempt from `first` is the last one, so this is a cold step: bitwise the first
    _assert_states_equal(again, first)
    stepper.advance(copy.deepcopy(first), p, H, MAX_SUBSTEP, 1e-6)
    calls = len(recording.calls)
    repeat, repeat_its = stepper.advance(state_from_arrays(state_to_arrays(first)), p, H,
                                         MAX_SUBSTEP, 1e-6)
    assert len(recording.calls) == calls                          # no Newton at all
    assert repeat is stepper.last.results[-1]
    second, _ = Stepper(model, state_to_arrays).advance(first, p, H, MAX_SUBSTEP, 1e-6)
    _assert_states_equal(repeat, second)
    assert its == first_its


@pytest.mark.parametrize("tol", [1e-6, 1e-8])
def test_a_retry_with_another_pressure_is_warm_and_agrees_with_the_cold_step(wing, tol):
    model, state, p = wing
    x = np.linspace(-1.0, 1.0, len(p))
    recording = Recording(model)
    stepper = Stepper(recording, state_to_arrays)
    stepper.advance(state, p, H, MAX_SUBSTEP, tol)
    retried = p * (1.0 + 1e-3 * x)
    warm, warm_its = stepper.advance(state_from_arrays(state_to_arrays(state)), retried, H,
                                     MAX_SUBSTEP, tol)
    assert recording.calls[-2:] == [(H / 2, True)] * 2             # each substep warm
    cold, cold_its = Stepper(model, state_to_arrays).advance(state, retried, H,
                                                             MAX_SUBSTEP, tol)
    # the step's displacement criterion: rotations count times the mean element size;
    # each of the two substeps may err by tol of its increment
    w = np.r_[np.ones(3), np.full(3, model._element_size)]
    difference = np.abs((warm.u - cold.u) * w).max() / np.abs((cold.u - state.u) * w).max()
    assert difference <= 2 * tol
    assert warm_its < cold_its


def test_another_tolerance_is_warm_not_a_repeat(wing):
    model, state, p = wing
    recording = Recording(model)
    stepper = Stepper(recording, state_to_arrays)
    stepper.advance(state, p, H, MAX_SUBSTEP, 1e-6)
    stepper.advance(state, p, H, MAX_SUBSTEP, 1e-8)
    assert recording.calls[-2:] == [(H / 2, True)] * 2


@pytest.mark.parametrize("change", ["other state", "other substeps", "forget", "failed"])
def test_without_a_matching_last_attempt_the_step_is_cold_bit_for_bit(wing, change):
    model, state, p = wing
    recording = Recording(model)
    stepper = Stepper(recording, state_to_arrays)
    stepper.advance(state, p, H, MAX_SUBSTEP, 1e-6)
    start, max_substep = state, MAX_SUBSTEP
    if change == "other state":              # a state restored that is not the last start
        start = replace(state, u=state.u * (1.0 + 1e-12))
    elif change == "other substeps":
        max_substep = H / 3
    elif change == "forget":
        stepper.forget()
    else:
        recording.fail = True
        with pytest.raises(ConvergenceError):
            stepper.advance(state, 1.01 * p, H, MAX_SUBSTEP, 1e-6)
        assert stepper.last is None
        recording.fail = False
    calls = len(recording.calls)
    new, _ = stepper.advance(start, 1.001 * p, H, max_substep, 1e-6)
    assert not any(warm for _, warm in recording.calls[calls:])
    cold, _ = Stepper(model, state_to_arrays).advance(start, 1.001 * p, H, max_substep, 1e-6)
    _assert_states_equal(new, cold)


def test_a_non_finite_result_is_an_error(wing):
    model, state, p = wing

    class Broken:
        def step(self, state, pressure, dt, tol=1e-6, guess=None):
            new, info = model.step(state, pressure, dt, tol=tol, guess=guess)
            return replace(new, v=np.full_like(new.v, np.nan)), info

    stepper = Stepper(Broken(), state_to_arrays)
    with pytest.raises(ShellError, match="NaN or inf displacements"):
        stepper.advance(state, p, H, H, 1e-6)                      # one substep
    assert stepper.last is not None          # a repeat would fail the same way
