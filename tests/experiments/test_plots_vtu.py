"""master.plots (PNG figures) and master.experiments.vtu (ParaView snapshots), on synthetic data."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from master import plots
from master.experiments import vtu
from master.plots import PlotError
from master.experiments.vtu import VtuError

H = 1.6e-3          # m, plate thickness
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def ramp_history():
    """A synthetic ramp: t (n,) s, tip ux, uy, uz (m), vz (m/s), speed steps."""
    dt, dwell, t0 = 5e-4, 0.3, 0.0
    t, ux, uy, uz, vz, steps = [], [], [], [], [], []
    for k, U in enumerate([21.0, 23.0, 25.0, 27.0, 25.0]):
        tt = np.arange(0.0, dwell, dt)
        a = 2e-4 * np.exp(-3 * tt) if U < 24 else 4e-3 * np.sqrt(U - 24.0)
        w = 2 * np.pi * (30 + 0.3 * U)
        steps.append((t0, U, "down" if k == 4 else "up"))
        t.append(t0 + tt)
        uz.append(0.01 + a * np.sin(w * tt))
        vz.append(a * w * np.cos(w * tt))
        ux.append(-0.3 * a * np.sin(w * tt))
        uy.append(50 * a ** 2 * np.sin(2 * w * tt))
        t0 += dwell
    return tuple(np.concatenate(x) for x in (t, ux, uy, uz, vz)) + (steps,)


def summary(theory, bc, alpha, U_f, k, down=False):
    """A ramp summary in the shape of ``aefmu ramp --json``."""
    points = []
    speeds = np.arange(U_f - 3.0, U_f + 3.5, 1.0)
    for branch, seq in (("up", speeds), ("down", speeds[::-1][1:] if down else [])):
        for U in seq:
            lco = U > U_f
            points.append({"U": float(U), "branch": branch,
                           "tip_vz_amplitude": k * np.sqrt(U - U_f) if lco else None,
                           "frequency_hz": 30.0 + 0.3 * (U - U_f) if lco else None,
                           "damping_ratio": 0.003 * (U_f - U),
                           "mean_tip_uz": 0.01, "tip_uz_amplitude_over_h": None,
                           "inplane_frequency_hz": None, "subiterations_mean": 2.0,
                           "rejected_steps": 0})
    return {"alpha_deg": alpha, "bc": bc, "theory": theory, "tol": 1e-6,
            "method": "iqn-ils", "flutter_speed": U_f, "flutter_frequency_hz": 30.0,
            "flutter_speed_from_amplitude": U_f + 0.1, "points": points}


CASES = [summary("corotational", "fixed", 4.0, 24.5, 0.5, down=True),
         summary("corotational", "springs", 4.0, 24.7, 0.45),
         summary("von_karman", "springs", 4.0, 30.0, 0.3)]


def assert_png(path, min_bytes=10_000):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > min_bytes
    import matplotlib.image

    img = matplotlib.image.imread(path)
    assert img.shape[0] > 300 and img.shape[1] == int(plots.WIDTH_IN * plots.DPI)
    assert img[..., :3].std() > 0.05           # something drawn, not a blank canvas


# --------------------------------------------------------------------------- plots

def test_every_figure_is_written(tmp_path):
    import matplotlib

    backend, rc = matplotlib.get_backend(), dict(matplotlib.rcParams)
    t, ux, uy, uz, vz, steps = ramp_history()
    flutter = {"alpha_deg": 0.0, "bc": "fixed", "theory": "linear", "flutter_speed": 25.0,
               "flutter_frequency_hz": 35.0, "modes": 3,
               "points": [{"U": float(U), "damping_ratios": [0.004 * (25 - U), 0.05, 0.03],
                           "frequencies_hz": [30 + 0.2 * U, 12.0, 60.0]}
                          for U in range(15, 35)]}
    by_alpha = [{"alpha_deg": a, "bc": bc, "theory": th,
                 "flutter_speed": 25 + 2 * a + (8 * a if th == "von_karman" else 0),
                 "flutter_frequency_hz": 30 + a}
                for th in ("corotational", "von_karman") for bc in ("fixed", "springs")
                for a in range(5)]
    written = [
        plots.plot_tip_history(tmp_path / "tip.png", t, uz, vz, H, steps, title="ramp"),
        plots.plot_tip_components(tmp_path / "sub" / "components.png", t, ux, uy, uz, H,
                                  steps),
        plots.plot_lco_vs_speed(tmp_path / "lco.png", CASES),
        plots.plot_normalised_amplitude(tmp_path / "normalised.png", CASES, H),
        plots.plot_damping_vs_speed(tmp_path / "damping.png", CASES),
        plots.plot_damping_vs_speed(tmp_path / "damping_flutter.png", [flutter]),
        plots.plot_flutter_vs_alpha(tmp_path / "alpha.png", by_alpha),
    ]
    for path in written:
        assert path.parent.is_dir()
        assert_png(path)
    # the caller's matplotlib set-up is left alone
    assert matplotlib.get_backend() == backend
    assert dict(matplotlib.rcParams) == rc


def test_speed_figures_skip_points_that_do_not_apply(tmp_path):
    case = summary("corotational", "fixed", 0.0, 24.0, 0.5)
    for p in case["points"]:
        p["damping_ratio"] = None                 # no fit anywhere
    case["flutter_speed"] = None
    assert_png(plots.plot_damping_vs_speed(tmp_path / "d.png", [case]), min_bytes=5_000)
    assert_png(plots.plot_lco_vs_speed(tmp_path / "l.png", [case]))


@pytest.mark.parametrize("call,match", [
    (lambda p: plots.plot_tip_history(p / "a.png", [0, 1, 2], [0, 1], [0, 1, 2], H),
     "tip_uz must have the length of t"),
    (lambda p: plots.plot_tip_history(p / "a.png", [0, 1], [0, np.nan], [0, 1], H),
     r"tip_uz must be finite: tip_uz\[1\] = nan"),
    (lambda p: plots.plot_tip_history(p / "a.png", [0, 1], [0, 1], [0, 1], 0.0),
     "thickness must be finite and > 0 m"),
    (lambda p: plots.plot_tip_history(p / "a.pdf", [0, 1], [0, 1], [0, 1], H),
     "must end in .png"),
    (lambda p: plots.plot_tip_history(p / "a.png", [0, 1], [0, 1], [0, 1], H,
                                      [(0.5, 20), (0.2, 22)]),
     "speed_steps must start at increasing times"),
    (lambda p: plots.plot_lco_vs_speed(p / "a.png", CASES[0]), "non-empty sequence"),
    (lambda p: plots.plot_lco_vs_speed(p / "a.png", [{"alpha_deg": 0}]), "'points' list"),
    (lambda p: plots.plot_lco_vs_speed(p / "a.png", [{"points": [{"branch": "up"}]}]),
     r"cases\[0\].points\[0\] must be a mapping with 'U'"),
    (lambda p: plots.plot_flutter_vs_alpha(p / "a.png", [{"flutter_speed": 3}]),
     "alpha_deg"),
])
def test_plot_bad_input(tmp_path, call, match):
    with pytest.raises(PlotError, match=match):
        call(tmp_path)


# --------------------------------------------------------------------------- VTU

@pytest.fixture
def meshio():
    """meshio, or skip: VTU output is an optional extra (aefmu[vtu])."""
    return pytest.importorskip("meshio")


def small_mesh():
    """Two quads and a triangle: nodes (6, 3) m, elements (3, 4)."""
    nodes = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0.0]])
    elements = np.array([[0, 1, 4, 3], [1, 2, 5, 4], [3, 4, 5, 5]])
    return nodes, elements


def test_structure_vtu_round_trip(tmp_path, meshio):
    nodes, elements = small_mesh()
    u = np.zeros((6, 6))
    u[:, 2] = [0.0, 0.1, 0.3, 0.0, 0.12, 0.33]
    u[:, 0] = -0.01
    u[:, 3] = 0.02
    vz, p = np.linspace(-1, 1, 6), np.arange(6.0) * 10
    path = vtu.write_structure_vtu(tmp_path / "s.vtu", nodes, elements, u, vz=vz, p=p,
                                   point_data={"stress": np.ones((6, 3))})
    m = meshio.read(path)
    np.testing.assert_allclose(m.points, nodes + u[:, :3])
    assert m.cells_dict["quad"].tolist() == [[0, 1, 4, 3], [1, 2, 5, 4]]
    assert m.cells_dict["triangle"].tolist() == [[3, 4, 5]]
    np.testing.assert_allclose(m.point_data["uz"], u[:, 2])
    np.testing.assert_allclose(m.point_data["vz"], vz)
    np.testing.assert_allclose(m.point_data["p"], p)
    np.testing.assert_allclose(m.point_data["displacement"], u[:, :3])
    np.testing.assert_allclose(m.point_data["rotation"], u[:, 3:])
    assert m.point_data["stress"].shape == (6, 3)
    assert m.cell_data_dict["element"]["quad"].tolist() == [0, 1]
    assert m.cell_data_dict["element"]["triangle"].tolist() == [2]
    assert not list(tmp_path.glob(".*.tmp"))          # the temporary file was renamed


def test_structure_vtu_of_the_delta_wing_mesh(tmp_path, meshio):
    from fmus.shell_structure import delta_wing_mesh

    mesh = delta_wing_mesh()
    n, e = mesh.nodes.shape[0], mesh.elements
    n_tri = int(np.count_nonzero(e[:, 3] == e[:, 2]))
    u = np.zeros((n, 3))
    u[:, 2] = 0.02 * mesh.nodes[:, 1] ** 2
    m = meshio.read(vtu.write_structure_vtu(tmp_path / "wing.vtu", mesh.nodes, e, u))
    assert m.points.shape == (n, 3)
    assert len(m.cells_dict["quad"]) == len(e) - n_tri and len(m.cells_dict["triangle"]) == n_tri
    assert n_tri > 0
    np.testing.assert_allclose(m.points[:, 2], u[:, 2])


def planar_grid(rows, cols, dx=0.1, dy=0.05, x0=0.0):
    x, y = np.meshgrid(x0 + dx * np.arange(rows + 1), dy * np.arange(cols + 1), indexing="ij")
    return np.stack([x, y], axis=-1)


def test_aero_vtu_wing_and_wake(tmp_path, meshio):
    n_c, n_s, n_w = 3, 4, 5
    wing = planar_grid(n_c, n_s)
    wake = vtu.wake_grid(wing[-1], 0.2 * np.arange(n_w + 1))
    gamma = np.arange(n_c * n_s, dtype=float)
    dp = 100.0 + gamma
    wake_gamma = -np.arange(n_w * n_s, dtype=float).reshape(n_w, n_s)
    m = meshio.read(vtu.write_aero_vtu(tmp_path / "aero.vtu", wing, gamma, dp,
                                       wake_corners=wake, wake_circulation=wake_gamma))
    assert m.points.shape == ((n_c + 1) * (n_s + 1) + (n_w + 1) * (n_s + 1), 3)
    quads = m.cells_dict["quad"]
    assert quads.shape == (n_c * n_s + n_w * n_s, 4)
    circ, dpc = m.cell_data_dict["circulation"]["quad"], m.cell_data_dict["dp"]["quad"]
    region = m.cell_data_dict["region"]["quad"]
    np.testing.assert_allclose(circ, np.concatenate([gamma, wake_gamma.ravel()]))
    np.testing.assert_allclose(dpc[:n_c * n_s], dp)
    assert np.all(np.isnan(dpc[n_c * n_s:]))
    assert region.tolist() == [0] * (n_c * n_s) + [1] * (n_w * n_s)
    # panel k = i·n_s + j sits on corners [i:i+2, j:j+2]; quads counter-clockwise (+z)
    centre = m.points[quads].mean(axis=1)
    k = 2 * n_s + 3
    np.testing.assert_allclose(centre[k, :2], wing[2:4, 3:5].reshape(-1, 2).mean(axis=0))
    x, y = m.points[quads, 0], m.points[quads, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y, axis=1)
    np.testing.assert_allclose(area[:n_c * n_s], 0.1 * 0.05)
    np.testing.assert_allclose(area[n_c * n_s:], 0.2 * 0.05)
    # the wake starts on the wing's last row of corners
    np.testing.assert_allclose(m.points[(n_c + 1) * (n_s + 1):][: n_s + 1], m.points[
        n_c * (n_s + 1):(n_c + 1) * (n_s + 1)])


def test_aero_vtu_of_the_vortex_lattice(tmp_path, meshio):
    from fmus.vlm_aero import VortexLattice
    from fmus.vlm_aero.state import StepInputs

    vl = VortexLattice.delta_wing(n_chord=8, n_span=8, wake_chords=1.0)
    state = vl.initial_state(U_inf=20.0, dt=5e-3, steady_alpha=0.05)
    state, out = vl.step(state, StepInputs(U_inf=20.0, rho=1.225, alpha=0.06), 5e-3)
    lat = vl.lattice
    wake = vtu.wake_grid(lat.shedding_line, state.wake_edges)
    m = meshio.read(vtu.write_aero_vtu(tmp_path / "vl.vtu", lat.ring_corners, state.gamma,
                                       out.dp, wake_corners=wake,
                                       wake_circulation=state.wake_gamma))
    n_w = state.wake_gamma.shape[0]
    assert len(m.cells_dict["quad"]) == vl.n_panels + n_w * lat.n_span
    np.testing.assert_allclose(m.cell_data_dict["circulation"]["quad"][:vl.n_panels],
                               state.gamma)


def test_pvd_indexes_snapshots_by_time(tmp_path, meshio):
    nodes, elements = small_mesh()
    entries = []
    for k, t in enumerate([0.0, 0.005, 0.01]):
        name = f"s_{k:03d}.vtu"
        vtu.write_structure_vtu(tmp_path / "vtu" / name, nodes, elements,
                                np.full((6, 3), t))
        entries.append((t, f"vtu/{name}"))
    entries.append((0.02, tmp_path / "vtu" / "s_000.vtu", 1))      # absolute, inside
    path = vtu.write_pvd(tmp_path / "structure.pvd", entries)
    root = ET.parse(path).getroot()
    assert root.get("type") == "Collection"
    sets = root.findall("./Collection/DataSet")
    assert [float(s.get("timestep")) for s in sets] == [0.0, 0.005, 0.01, 0.02]
    assert [s.get("file") for s in sets] == ["vtu/s_000.vtu", "vtu/s_001.vtu",
                                            "vtu/s_002.vtu", "vtu/s_000.vtu"]
    assert [s.get("part") for s in sets] == ["0", "0", "0", "1"]
    for s in sets:
        assert meshio.read(tmp_path / s.get("file")).points.shape == (6, 3)


@pytest.mark.parametrize("call,match", [
    (lambda p: vtu.write_structure_vtu(p / "a.vtu", *small_mesh(), np.zeros((5, 3))),
     r"displacement must have shape \(6, 3\) or \(6, 6\)"),
    (lambda p: vtu.write_structure_vtu(p / "a.vtu", small_mesh()[0],
                                       np.array([[0, 1, 1, 3]]), np.zeros((6, 3))),
     r"elements\[0\] = \[0, 1, 1, 3\] repeats a node"),
    (lambda p: vtu.write_structure_vtu(p / "a.vtu", small_mesh()[0],
                                       np.array([[0, 1, 4, 9]]), np.zeros((6, 3))),
     "node ids 0..9: nodes has 6"),
    (lambda p: vtu.write_structure_vtu(p / "a.vtu", *small_mesh(), np.zeros((6, 3)),
                                       vz=np.zeros(5)), r"vz must have shape \(6\)"),
    (lambda p: vtu.write_structure_vtu(p / "a.vtk", *small_mesh(), np.zeros((6, 3))),
     "must end in .vtu"),
    (lambda p: vtu.write_aero_vtu(p / "a.vtu", planar_grid(2, 2), np.zeros(4), np.zeros(3)),
     r"dp must have shape \(4\)"),
    (lambda p: vtu.write_aero_vtu(p / "a.vtu", planar_grid(2, 2), np.zeros(4), np.zeros(4),
                                  wake_corners=planar_grid(1, 2)),
     "give both or neither"),
    (lambda p: vtu.write_aero_vtu(p / "a.vtu", planar_grid(2, 2), np.zeros(4), np.zeros(4),
                                  wake_corners=planar_grid(1, 3),
                                  wake_circulation=np.zeros((1, 3))), "3 columns"),
    (lambda p: vtu.wake_grid(np.zeros((3, 2)), [0.0, 0.1, 0.1]), "increase strictly"),
    (lambda p: vtu.write_pvd(p / "a.pvd", [(np.nan, "x.vtu")]), "time must be finite"),
])
def test_vtu_bad_input(tmp_path, meshio, call, match):
    with pytest.raises(VtuError, match=match):
        call(tmp_path)


def test_missing_meshio_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "meshio", None)         # import meshio → ImportError
    with pytest.raises(VtuError, match=r"install aefmu\[vtu\]"):
        vtu.write_structure_vtu(tmp_path / "a.vtu", *small_mesh(), np.zeros((6, 3)))


def test_pvd_series_continues_and_drops_after_a_resume_time(tmp_path, meshio):
    nodes, elements = small_mesh()
    series = vtu.PvdSeries(tmp_path, "structure")
    for t in (0.0, 0.1, 0.2, 0.3):
        series.add(t, vtu.write_structure_vtu(series.next_path(), nodes, elements,
                                              np.full((6, 3), t)))
    assert [e[1] for e in vtu.read_pvd(tmp_path / "structure.pvd")] == [
        f"structure/structure_{k:05d}.vtu" for k in range(4)]
    resumed = vtu.PvdSeries(tmp_path, "structure")          # a resumed run reopens it
    assert [e[0] for e in resumed.entries] == [0.0, 0.1, 0.2, 0.3]
    resumed.drop_after(0.15)
    assert not (tmp_path / "structure" / "structure_00002.vtu").exists()
    path = vtu.write_structure_vtu(resumed.next_path(), nodes, elements, np.zeros((6, 3)))
    assert path.name == "structure_00002.vtu"
    resumed.add(0.2, path)
    assert [e[0] for e in vtu.read_pvd(resumed.pvd)] == [0.0, 0.1, 0.2]
    with pytest.raises(VtuError, match="snapshot times must increase"):
        resumed.add(0.2, path)
    with pytest.raises(VtuError, match="name must be a plain file stem"):
        vtu.PvdSeries(tmp_path, "../x")
    (tmp_path / "bad.pvd").write_text("<VTKFile type='PolyData'/>")
    with pytest.raises(VtuError, match="not a VTK collection"):
        vtu.read_pvd(tmp_path / "bad.pvd")
