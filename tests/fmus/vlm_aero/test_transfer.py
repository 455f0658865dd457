"""Structure ↔ aero transfer: thin-plate spline motion, pressure back, force balance."""

import logging

import numpy as np
import pytest
from scipy.interpolate import RBFInterpolator

from fmus.shell_structure.mesh import delta_wing_mesh
from fmus.vlm_aero import (Interface, StepInputs, VlmInputError, VortexLattice,
                           node_areas_from_elements)


@pytest.fixture(scope="module")
def vl():
    return VortexLattice.delta_wing()


@pytest.fixture(scope="module")
def mesh():
    return delta_wing_mesh()


@pytest.fixture(scope="module")
def shell_interface(vl, mesh):
    return Interface.for_lattice(vl, mesh.nodes, elements=mesh.elements)


def test_spline_reproduces_linear_fields_and_slopes(vl, mesh, shell_interface):
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    motion = shell_interface.to_aero(0.003 - 0.02 * x + 0.05 * y, 0.1 + 0.4 * x - 0.7 * y)
    xc, yc = vl.collocation_points.T
    np.testing.assert_allclose(motion.uz, 0.003 - 0.02 * xc + 0.05 * yc, atol=1e-12)
    np.testing.assert_allclose(motion.vz, 0.1 + 0.4 * xc - 0.7 * yc, atol=1e-11)
    np.testing.assert_allclose(motion.slope, -0.02, atol=1e-11)


def test_spline_matches_scipy_and_its_x_derivative(vl, mesh, shell_interface):
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    uz = 0.01 * np.sin(8 * x) * y ** 2 + 0.002 * np.cos(5 * y)
    ref = RBFInterpolator(mesh.nodes[:, :2], uz, kernel="thin_plate_spline", degree=1)
    pts = vl.collocation_points
    np.testing.assert_allclose(shell_interface.E_value @ uz, ref(pts), atol=1e-10)
    h = 1e-6
    fd = (ref(pts + [h, 0]) - ref(pts - [h, 0])) / (2 * h)
    np.testing.assert_allclose(shell_interface.E_slope @ uz, fd, atol=1e-6)


def test_node_areas_of_the_shell_mesh(vl, mesh, shell_interface):
    area = node_areas_from_elements(mesh.nodes, mesh.elements)
    assert area.sum() == pytest.approx(0.381 ** 2 / 2, rel=1e-12)
    np.testing.assert_allclose(shell_interface.node_area, area, rtol=1e-12)
    cloud_only = Interface.for_lattice(vl, mesh.nodes)
    assert cloud_only.node_area.sum() == pytest.approx(0.381 ** 2 / 2, rel=1e-12)


def steady_and_unsteady_loads(vl, interface):
    """A steady α load and an unsteady bending-torsion motion load (impulsive start)."""
    loads = [vl.steady(0.035, 25.0, 1.225).dp]
    x, y = interface.struct_xy.T
    shape = (y / 0.381) ** 2 + 0.5 * (x - 0.6 * 0.381) / 0.381 * (y / 0.381)
    inputs = interface.step_inputs(25.0, 1.225, 0.0, 0.004 * shape, 0.3 * shape)
    state = vl.initial_state(25.0, 5e-4)
    for _ in range(10):
        state, out = vl.step(state, inputs, 5e-4)
    loads.append(out.dp)
    return loads


def test_force_and_moments_preserved_on_default_meshes(vl, shell_interface):
    """Conservative transfer, 900 rings → 595 shell nodes integrated with the shell's own
    nodal areas (quads/4, triangles/3). Measured (steady α): lift 0 (round-off),
    pitching 5.0e-4, rolling 5.9e-4 — the moments move only by the leading-edge force
    cells cut at the edge. Target < 1 %."""
    for dp in steady_and_unsteady_loads(vl, shell_interface):
        bal = shell_interface.load_balance(dp)
        assert bal.lift_error < 1e-12
        assert bal.pitching_error < 1e-3 and bal.rolling_error < 2e-3
        assert np.all(np.isfinite(shell_interface.to_struct(dp)))
    bal = shell_interface.load_balance(vl.steady(0.035, 25.0, 1.225).dp)
    assert bal.pitching_error == pytest.approx(4.96e-4, abs=3e-5)
    assert bal.rolling_error == pytest.approx(5.92e-4, abs=3e-5)


def test_force_preserved_for_a_bare_node_cloud(vl, mesh):
    """A cloud without elements: Delaunay shape functions; the structure integrating with
    their ∫N_k sees the lift to round-off."""
    cloud = Interface.for_lattice(vl, mesh.nodes)
    bal = cloud.load_balance(vl.steady(0.035, 25.0, 1.225).dp)
    assert bal.lift_error < 1e-12 and bal.pitching_error < 1e-3 and bal.rolling_error < 2e-3


def test_paper_interpolation_reproduces_linear_fields_and_reports_its_error(vl, mesh):
    """The paper's scheme is exact for linear Δp inside the pressure points' hull, but
    samples the leading-edge singularity pointwise: measured +5.5 % lift, +9.8 % pitching,
    +13.6 % rolling moment for the steady delta-wing load on the default meshes."""
    area = node_areas_from_elements(mesh.nodes, mesh.elements)
    itf = Interface.for_lattice(vl, mesh.nodes, area, pressure_transfer="interpolate")
    px, py = vl.pressure_points.T
    p = itf.to_struct(3.0 + 40.0 * px - 25.0 * py)
    inside = ~itf.extrapolated
    sx, sy = mesh.nodes[inside, 0], mesh.nodes[inside, 1]
    np.testing.assert_allclose(p[inside], 3.0 + 40.0 * sx - 25.0 * sy, atol=1e-10)
    assert np.all(itf.to_struct(np.full(vl.n_panels, 7.0)) == pytest.approx(7.0, abs=1e-12))
    bal = itf.load_balance(vl.steady(0.035, 25.0, 1.225).dp)
    assert bal.lift_error == pytest.approx(0.0547, abs=1e-3)
    assert bal.pitching_error == pytest.approx(0.0977, abs=1e-3)
    assert bal.rolling_error == pytest.approx(0.1358, abs=1e-3)


def test_conservative_transfer_of_uniform_pressure(vl, shell_interface):
    p = shell_interface.to_struct(np.full(vl.n_panels, 100.0))
    # lift exact; inside, uniform to the sampling error (8 × 8 points a panel: ±0.4 %);
    # the leading-edge row's force sits in 3/4 of its panel, the trailing-edge strip of a
    # quarter panel carries none
    assert (p * shell_interface.node_area).sum() == pytest.approx(100 * vl.area, rel=1e-12)
    x, y = shell_interface.struct_xy.T
    inside = (x - y > 0.03) & (x < 0.34) & (y > 0.01)
    np.testing.assert_allclose(p[inside], 100.0, rtol=5e-3)
    assert p.min() > 50.0 and p.max() < 135.0


def test_step_inputs_from_nodes(vl, mesh, shell_interface):
    uz = 0.01 * mesh.nodes[:, 0]
    inputs = shell_interface.step_inputs(25.0, 1.225, 0.01, uz, np.zeros(len(uz)))
    assert isinstance(inputs, StepInputs)
    np.testing.assert_allclose(inputs.slope, 0.01, atol=1e-11)


@pytest.mark.parametrize("nodes, message", [
    (np.array([[0.1, 0.05], [0.2, 0.1]]), "at least 3"),
    (np.column_stack([np.linspace(0.05, 0.3, 10), np.linspace(0.01, 0.05, 10)]), "collinear"),
    (np.array([[0.1, 0.05], [0.2, 0.1], [0.3, 0.05], [0.3, 0.05]]), "coincide"),
    (np.array([[0.1, 0.05], [np.nan, 0.1], [0.3, 0.05]]), "NaN"),
    (np.array([[0.1, 0.05], [0.2, 0.1], [0.3, 0.05], [3.0, 0.05]]), "outside the wing"),
])
def test_bad_structural_clouds(vl, nodes, message):
    with pytest.raises(VlmInputError, match=message):
        Interface.for_lattice(vl, nodes)


def test_node_slightly_outside_is_a_logged_warning(vl, mesh, caplog):
    nodes = mesh.nodes.copy()
    tip = mesh.node_sets["tip"][0]
    nodes[tip, 0] += 0.002                       # 2 mm behind the trailing edge
    with caplog.at_level(logging.WARNING, logger="fmus.vlm_aero.transfer"):
        itf = Interface.for_lattice(vl, nodes)
    assert "outside the wing planform" in caplog.text
    assert np.all(np.isfinite(itf.to_struct(vl.steady(0.01, 25.0, 1.225).dp)))


def test_partial_structure_warns_about_spline_extrapolation(vl, mesh, caplog):
    keep = mesh.nodes[:, 1] < 0.2
    with caplog.at_level(logging.WARNING, logger="fmus.vlm_aero.transfer"):
        Interface.for_lattice(vl, mesh.nodes[keep])
    assert "thin-plate spline extrapolates" in caplog.text


def test_bad_transfer_inputs(vl, shell_interface):
    n = shell_interface.n_nodes
    with pytest.raises(VlmInputError, match="shape"):
        shell_interface.to_aero(np.zeros(n - 1), np.zeros(n))
    with pytest.raises(VlmInputError, match="NaN"):
        shell_interface.to_aero(np.full(n, np.nan), np.zeros(n))
    with pytest.raises(VlmInputError, match="dp"):
        shell_interface.to_struct(np.zeros(3))
    with pytest.raises(VlmInputError, match="pressure_transfer"):
        Interface.for_lattice(vl, shell_interface.struct_xy, pressure_transfer="nearest")
