"""The optional compiled corotational residual and tangent (numba) against the numpy path
they replace."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.shell_structure import corotational as cr
from fmus.shell_structure import delta_wing_model, rectangle_mesh, ShellModel, theories
from fmus.shell_structure.rotations import rotation_matrix

pytest.importorskip("numba")

PLEXIGLAS = dict(thickness=1.6e-3, E=3.3e9, nu=0.35, rho=1299.0)


def _element_inputs(model, u):
    R = rotation_matrix(u[:, 3:])
    x = model._x_rel + u[model.elements, :3]
    return x, cr.gather_rotations(R, model._rotation_index)


def _both_paths(model, u):
    x, Rn = _element_inputs(model, u)
    v = np.zeros((len(model.elements), 24))
    compiled = theories.corotational_forces(model.ed, x, Rn, v, 0.0, False)[0]
    reference = theories.corotational_forces(model.ed, x, Rn, v, 0.0, False, compiled=False)[0]
    return compiled, reference


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_residual_equals_numpy_on_large_deformations(seed):
    """Quads and the wing's triangles, finite nodal rotations (0.3 rad) and translations
    of a tenth of an element: the same forces to round-off."""
    assert cr.compiled_residual_available()
    _, model = delta_wing_model(n_chord_elements=12)
    assert (model.elements[:, 3] == model.elements[:, 2]).any()        # has triangles
    rng = np.random.default_rng(seed)
    u = np.zeros((model.n_nodes, 6))
    u[:, :3] = 2e-3 * rng.standard_normal((model.n_nodes, 3))
    u[:, 2] += 0.05 * (model.nodes[:, 1] / 0.381) ** 2                 # a large bending
    u[:, 3:] = 0.3 * rng.standard_normal((model.n_nodes, 3))
    compiled, reference = _both_paths(model, u)
    assert np.abs(reference).max() > 1.0                               # not a trivial state
    np.testing.assert_allclose(compiled, reference, rtol=0, atol=1e-11 * np.abs(reference).max())


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_tangent_equals_numpy_on_large_deformations(seed):
    """The same states: force, material tangent J^T K_loc J and geometric stiffness of the
    compiled tangent equal the numpy path's to round-off, entry by entry (the model's
    tangent, compiled where numba is installed, is checked against finite differences in
    test_shell_model.py)."""
    from fmus.shell_structure.compiled_tangent import compiled_tangent_available
    assert compiled_tangent_available()
    _, model = delta_wing_model(n_chord_elements=12)
    rng = np.random.default_rng(seed)
    u = np.zeros((model.n_nodes, 6))
    u[:, :3] = 2e-3 * rng.standard_normal((model.n_nodes, 3))
    u[:, 2] += 0.05 * (model.nodes[:, 1] / 0.381) ** 2
    u[:, 3:] = 0.3 * rng.standard_normal((model.n_nodes, 3))
    x, Rn = _element_inputs(model, u)
    v = np.zeros((len(model.elements), 24))
    compiled = theories.corotational_forces(model.ed, x, Rn, v, 0.0, True)
    reference = theories.corotational_forces(model.ed, x, Rn, v, 0.0, True, compiled=False)
    for name, a, b in zip(("force", "material tangent", "geometric stiffness"), compiled,
                          reference):
        assert np.abs(b).max() > 1.0, name                             # not a trivial state
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max(), err_msg=name)


def test_compiled_residual_vanishes_under_a_rigid_motion():
    """A finite rigid rotation (1 rad) plus a translation leaves no deformation: zero force
    relative to the force of a small strain of the same plate."""
    mesh = rectangle_mesh(0.3, 0.2, 6, 4)
    model = ShellModel(mesh.nodes, mesh.elements, **PLEXIGLAS)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    Q = rotation_matrix(1.0 * axis)
    u = np.zeros((model.n_nodes, 6))
    u[:, :3] = model.nodes @ Q.T - model.nodes + [0.1, -0.2, 0.05]
    u[:, 3:] = 1.0 * axis
    rigid, _ = _both_paths(model, u)
    stretched = np.zeros((model.n_nodes, 6))
    stretched[:, 0] = 1e-6 * model.nodes[:, 0]                         # strain 1e-6
    strained, _ = _both_paths(model, stretched)
    assert np.abs(rigid).max() < 1e-6 * np.abs(strained).max()


def test_numpy_path_is_used_with_damping():
    """The compiled loop has no damping rate: with beta the numpy path runs, and its
    forces differ from the undamped ones by the rate term."""
    _, model = delta_wing_model(n_chord_elements=8)
    u = np.zeros((model.n_nodes, 6))
    u[:, 2] = 0.02 * (model.nodes[:, 1] / 0.381) ** 2
    x, Rn = _element_inputs(model, u)
    v = np.zeros((len(model.elements), 24))
    v[:, 2::6] = np.random.default_rng(3).standard_normal((len(model.elements), 4))  # m/s
    damped = theories.corotational_forces(model.ed, x, Rn, v, 1e-3, False)[0]
    undamped = theories.corotational_forces(model.ed, x, Rn, v, 0.0, False)[0]
    rate = theories.corotational_forces(model.ed, x, Rn, v, 1e-3, False, compiled=False)[0]
    np.testing.assert_array_equal(damped, rate)
    assert np.abs(damped - undamped).max() > 1e-6 * np.abs(undamped).max()


def test_compiled_pressure_forces_equal_numpy_and_sum_to_p_times_area():
    """On a warped, stretched wing under a varying pressure: the compiled quadrature equals
    the numpy one to round-off; a uniform pressure on the flat wing gives p times its area
    along +z."""
    from fmus.shell_structure import loads
    mesh, model = delta_wing_model(n_chord_elements=10)
    rng = np.random.default_rng(4)
    u = np.zeros((model.n_nodes, 6))
    u[:, :3] = 1e-3 * rng.standard_normal((model.n_nodes, 3))
    u[:, 2] += 0.05 * (model.nodes[:, 1] / 0.381) ** 2
    x = model._x_rel + u[model.elements, :3]
    p = (100.0 + 50.0 * rng.standard_normal(model.n_nodes))[model.elements]
    compiled = loads.pressure_forces(x, p)[0]
    reference = loads._numpy_pressure_forces(x, p, False)[0]
    np.testing.assert_allclose(compiled, reference, rtol=0, atol=1e-14 * np.abs(reference).max())
    flat = loads.pressure_forces(model._x_rel, np.full(p.shape, 10.0))[0]
    area = 0.5 * 0.381 * 0.381                                         # the delta wing
    np.testing.assert_allclose(flat.sum(axis=(0, 1)), [0.0, 0.0, 10.0 * area],
                               atol=1e-12 * 10.0 * area)


def test_compiled_rotation_maps_agree_with_numpy(monkeypatch):
    """rotation_matrix and rotation_vector as compiled loops against their numpy forms on
    every branch: the small-angle series, zero, moderate angles (the scalar quaternion
    component largest) and angles near pi (another component largest)."""
    from fmus.shell_structure import rotations as rot

    rng = np.random.default_rng(11)
    axes = rng.standard_normal((60, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    angles = np.concatenate([rng.uniform(0, 1e-5, 15), [0.0] * 5, rng.uniform(0.1, 2.0, 20),
                             rng.uniform(2.2, np.pi - 1e-3, 20)])
    theta = axes * angles[:, None]
    compiled_R = rot.rotation_matrix(theta.reshape(6, 10, 3))
    compiled_v = rot.rotation_vector(compiled_R)
    monkeypatch.setattr(rot, "_compiled_matrix", None)
    monkeypatch.setattr(rot, "_compiled_vector", None)
    numpy_R = rot.rotation_matrix(theta.reshape(6, 10, 3))
    np.testing.assert_allclose(compiled_R, numpy_R, rtol=0, atol=4e-16)
    np.testing.assert_allclose(compiled_v, rot.rotation_vector(numpy_R), rtol=0, atol=2e-15)
    np.testing.assert_allclose(compiled_v.reshape(-1, 3), theta, rtol=0, atol=1e-12)
    assert compiled_R.shape == (6, 10, 3, 3) and compiled_v.shape == (6, 10, 3)


def test_compiled_rotation_updates_agree_with_numpy(monkeypatch):
    """rotate (exp(spin(theta)) R) and relative_rotation_vector (the vector of R R_ref^T),
    the Newton loop's two compiled products, against numpy's matmul to round-off; and
    the relative vector of rotate(theta, R) against R is theta again."""
    from fmus.shell_structure import rotations as rot

    rng = np.random.default_rng(12)
    theta = rng.standard_normal((40, 3)) * 0.4
    R = rot.rotation_matrix(rng.standard_normal((40, 3)))
    compiled = rot.rotate(theta, R)
    relative = rot.relative_rotation_vector(compiled, R)
    monkeypatch.setattr(rot, "_compiled_product", None)
    np.testing.assert_allclose(compiled, rot.rotate(theta, R), rtol=0, atol=1e-15)
    np.testing.assert_allclose(compiled, rot.rotation_matrix(theta) @ R, rtol=0, atol=1e-15)
    np.testing.assert_allclose(relative, rot.relative_rotation_vector(compiled, R), rtol=0,
                               atol=1e-15)
    np.testing.assert_allclose(relative, theta, rtol=0, atol=1e-14)
