"""The guard on the whole structural state (fmus/shell_structure/guard.py): a constructed
runaway is refused with the node, the dof, the value and the bound; a large free vibration
and a long forced motion of the corotational wing never are; through the FMU a refused
step is fmi2Discard with the state rolled back."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fmu_fixtures import shell_fmu  # noqa: F401
from fmus.shell_structure import delta_wing_model
from fmus.shell_structure.guard import RunawayError, StateGuard
from fmus.shell_structure.rotations import rotation_matrix, rotation_vector
from master.config import ConfigError, StructureConfig, config_from_dict
from master.fmi.fmu_handle import FmuHandle


#: the configuration's bounds (the FMU's defaults)
BOUNDS = {"rotation_step": StructureConfig().guard_rotation_step,
          "inplane_ratio": StructureConfig().guard_inplane_ratio}


@pytest.fixture(scope="module")
def wing():
    mesh, model = delta_wing_model(n_chord_elements=8)
    return mesh, model, StateGuard(np.asarray(mesh.nodes, float), True, **BOUNDS)


def _moved(state, **arrays):
    return dataclasses.replace(state, t=state.t + 5e-4, **arrays)


def test_a_node_turned_beyond_the_bound_is_named_with_its_dof(wing):
    mesh, model, guard = wing
    before = model.initial_state()
    u = before.u.copy()
    u[:, 3:] = 0.01 * np.array([1.0, 0.5, 0.0])            # every node a little
    start = _moved(before, u=u)
    k = 17
    u2 = u.copy()
    # node k turned a further 0.3 rad about z, composed with its rotation
    u2[k, 3:] = rotation_vector(rotation_matrix(np.array([0.0, 0.0, 0.3]))
                                @ rotation_matrix(u[k, 3:]))
    with pytest.raises(RunawayError) as err:
        guard.check(start, _moved(start, u=u2), 5e-4)
    message = str(err.value)
    x, y = mesh.nodes[k][:2]
    assert f"node {k} at (x, y) = ({x:.4g}, {y:.4g}) m" in message
    assert "turned 0.3 rad" in message and "about rz, +0.3 rad" in message
    assert "guard_rotation_step = 0.1 rad" in message and "t = 0.001 s" in message
    # the same rotation seen from the start rotation is the increment, not the total
    margins = guard.check(start, _moved(start, u=u), 5e-4)
    assert margins[0] == pytest.approx(0.0, abs=1e-12)


def test_an_in_plane_runaway_is_named_against_the_out_of_plane_speed(wing):
    mesh, model, guard = wing
    before = model.initial_state()
    v = np.zeros_like(before.v)
    v[:, 2] = 3.0                                  # the plate moves out of plane at 3 m/s
    v[5, 1] = -470.0                               # the reported runaway's in-plane speed
    with pytest.raises(RunawayError, match=r"node 5 .* moves in plane at 470 m/s \(dof uy: "
                                           r"v = -470 m/s\), beyond guard_inplane_ratio = 10 "
                                           r"times .* 3 m/s"):
        guard.check(before, _moved(before, v=v), 5e-4)
    v[5, 1] = -29.0                                # within 10 x 3 m/s
    assert guard.check(before, _moved(before, v=v), 5e-4)[1] == pytest.approx(29 / 30)
    # near rest the bound does not shrink below 10 x 0.1 m/s
    v[:, 2], v[5, 1] = 0.0, 0.9
    assert guard.check(before, _moved(before, v=v), 5e-4)[1] == pytest.approx(0.9)


def test_a_non_finite_state_is_a_runaway(wing):
    _, model, guard = wing
    before = model.initial_state()
    u = before.u.copy()
    u[3, 4] = np.nan
    with pytest.raises(RunawayError):
        guard.check(before, _moved(before, u=u), 5e-4)


def test_linear_theories_use_the_small_rotation_increment():
    mesh, model = delta_wing_model(n_chord_elements=8, theory="von_karman")
    guard = StateGuard(np.asarray(mesh.nodes, float), False, rotation_step=0.05,
                       inplane_ratio=BOUNDS["inplane_ratio"])
    before = model.initial_state()
    u = before.u.copy()
    u[9, 3] = 0.06
    with pytest.raises(RunawayError, match=r"node 9 .* turned 0.06 rad \(mostly about rx"):
        guard.check(before, _moved(before, u=u), 5e-4)


def test_a_large_free_vibration_never_comes_near_the_bounds(wing):
    """The corotational wing swinging at a tip amplitude of 10 h (the size of the paper's
    largest LCOs), 600 steps of 1e-3 s: the largest margins stay far below 1."""
    mesh, model, guard = wing
    tip = mesh.node_sets["tip"][0]
    f_hz, shapes = model.modes(1)
    shape = shapes[0] / shapes[0][tip, 2]
    state = model.initial_state(v0=1.6e-2 * 2 * np.pi * f_hz[0] * shape)
    p = np.zeros(model.n_nodes)
    largest = np.zeros(2)
    peak = 0.0
    for _ in range(600):
        new, _ = model.step(state, p, 1e-3, tol=1e-8)
        largest = np.maximum(largest, guard.check(state, new, 1e-3))
        peak = max(peak, abs(new.u[tip, 2]))
        state = new
    assert peak > 0.8 * 1.6e-2                     # it did swing at about 10 h
    assert largest[0] < 0.3 and largest[1] < 0.3, largest


def test_bad_bounds_are_refused_with_the_field_and_the_range():
    for name, bad, rng in (("guard_rotation_step", 0.0, r"\(0, 3.14159\] rad"),
                           ("guard_rotation_step", 4.0, r"\(0, 3.14159\] rad"),
                           ("guard_inplane_ratio", -1.0, r"\(0, inf\)")):
        with pytest.raises(ConfigError, match=rf"\[structure\] {name} = .*must lie in {rng}"):
            config_from_dict({"structure": {name: bad}})


def test_the_fmu_discards_a_runaway_step_and_keeps_its_state(shell_fmu):
    """A bound the motion exceeds (a 1e-9 rad rotation per step) makes the step
    fmi2Discard, its message the guard's, the state and outputs as before the step; the
    margins are outputs."""
    with FmuHandle(shell_fmu, "guard") as fmu, FmuHandle(shell_fmu, "loose") as loose:
        loose.initialize()
        loose.set_array("p", np.full(loose.array_size("p"), 50.0))
        assert loose.do_step(0.0, 1e-3)
        margins = (loose.get_real("guard_rotation_margin"),
                   loose.get_real("guard_inplane_margin"))
        assert 0.0 < margins[0] < 0.1 and 0.0 <= margins[1] < 1.0
        fmu.initialize(parameters={"guard_rotation_step": 1e-9})
        fmu.set_array("p", np.full(fmu.array_size("p"), 50.0))
        before = fmu.get_array("uz").copy()
        assert not fmu.do_step(0.0, 1e-3)
        message = fmu.messages[-1][1]
        assert "discarded" in message and "RunawayError: runaway at t = " in message
        assert "guard_rotation_step = 1e-09 rad" in message
        np.testing.assert_array_equal(fmu.get_array("uz"), before)
