"""The convergence and sensitivity studies (master/sensitivity.py): their variants and
the point-load transfer, on a coarse wing."""

from __future__ import annotations

import numpy as np
import pytest

from master.study import sensitivity as se
from master.config import config_from_dict, load_config
from master.flutter.equilibrium import CorePieces

COARSE = {"structure": {"n_chord_elements": 8}, "aero": {"n_chord": 8, "n_span": 8}}


@pytest.fixture(scope="module")
def cores():
    return CorePieces(config_from_dict(COARSE))


@pytest.mark.parametrize("where", ["bound_vortex", "panel_centre", "collocation"])
def test_point_loads_keep_force_and_moments_of_the_point_forces(cores, where):
    # linear shape functions reproduce 1, x and y, so the nodal forces of a point force
    # have its resultant and its first moments exactly (all points lie on the mesh)
    iface, lat = cores.iface, cores.vl.lattice
    P = se.point_load_matrix(iface, lat, cores.mesh.elements, where)
    points = {"bound_vortex": lat.force_points, "panel_centre": lat.centroids,
              "collocation": lat.collocation}[where]
    dp = np.random.default_rng(3).uniform(-50.0, 120.0, iface.panel_area.size)
    panel_force = dp * iface.panel_area
    nodal_force = (P @ dp) * iface.shape_area
    xy = iface.struct_xy
    np.testing.assert_allclose(nodal_force.sum(), panel_force.sum(), rtol=1e-12)
    for axis in (0, 1):
        np.testing.assert_allclose(nodal_force @ xy[:, axis], panel_force @ points[:, axis],
                                   rtol=1e-12)


def test_load_points_differ_by_where_the_load_acts(cores):
    iface, lat = cores.iface, cores.vl.lattice
    dp = np.ones(iface.panel_area.size)
    x = [((se.point_load_matrix(iface, lat, cores.mesh.elements, w) @ dp) * iface.shape_area)
         @ iface.struct_xy[:, 0] for w in ("bound_vortex", "panel_centre", "collocation")]
    assert x[0] < x[1] < x[2]               # the quarter, half and three-quarter chord


def test_variant_configurations_load_back(tmp_path):
    for rows in se.studies().values():
        for row in rows:
            config = load_config(se.write_toml(row.overrides, tmp_path / f"{row.key}.toml"))
            for section, values in row.overrides.items():
                for name, value in values.items():
                    assert getattr(getattr(config, section), name) == value


def test_rows_have_distinct_keys_and_the_paper_row_is_shared():
    keys = {}
    for rows in se.studies().values():
        for row in rows:
            keys.setdefault(row.key, set()).add(
                (repr(row.overrides), row.alpha_deg, row.bc, row.transfer))
    assert all(len(v) == 1 for v in keys.values())       # one key, one variant
    paper = se.studies()["structural_mesh"][4]
    assert paper.key == se.studies()["vlm_mesh"][4].key  # 33 elements on 30 x 30: one run


def test_unknown_study_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(se.SensitivityError, match="no such study.*structural_mesh"):
        se.run(tmp_path, ["structural_mesh", "mesh_of_the_moon"])
    assert not (tmp_path / "convergence.json").exists()


def test_a_row_is_cached_with_its_inputs(tmp_path, monkeypatch):
    calls = []

    def fake_linearised(row, config_path):
        calls.append(row.value)
        return {"flutter_speed": 21.0, "flutter_frequency_hz": 15.0}

    monkeypatch.setattr(se, "linearised", fake_linearised)
    row = se.Row("wake_length", "4 root chords", COARSE)
    first = se.run_row(row, tmp_path)
    again = se.run_row(row, tmp_path)
    assert first == again and calls == ["4 root chords"]
    other = se.Row("wake_length", "4 root chords", COARSE, alpha_deg=2.0)
    se.run_row(other, tmp_path)
    assert len(calls) == 2


def test_one_lco_run_serves_every_row_of_the_same_configuration(tmp_path, monkeypatch):
    runs = []
    monkeypatch.setattr(se, "linearised", lambda row, path: {"flutter_speed": 21.0})
    monkeypatch.setattr(se, "lco", lambda row, path, folder: runs.append(folder) or
                        {"lco_amplitude": 2.9})
    a = se.Row("structural_mesh", "8", COARSE, lco=True)
    b = se.Row("study_resolution", "8, 4 deg", COARSE, alpha_deg=4.0, lco=True)
    assert a.key != b.key
    assert se.run_row(a, tmp_path)["lco_amplitude"] == 2.9
    assert se.run_row(b, tmp_path)["lco_amplitude"] == 2.9
    assert len(runs) == 1


def test_refreshing_the_table_takes_the_cached_lco_and_computes_nothing(tmp_path,
                                                                        monkeypatch):
    import json
    row = se.studies()["study_resolution"][3]                  # the paper's mesh at 4 deg
    cache = tmp_path / "convergence" / "rows" / f"{row.key}.json"
    cache.parent.mkdir(parents=True)
    cache.write_text(json.dumps({"lco": {"inputs": {}, "result": {"lco_amplitude": 2.9}}}))
    (tmp_path / "convergence.json").write_text(json.dumps({"study_resolution": {
        "rows": [{"value": row.value, "lco_amplitude": 0.5}, {"value": "other"}]}}))
    monkeypatch.setattr(se, "linearised", lambda *a: pytest.fail("computed"))
    monkeypatch.setattr(se, "lco", lambda *a: pytest.fail("computed"))
    se.refresh_table(tmp_path)
    rows = json.loads((tmp_path / "convergence.json").read_text())["study_resolution"]["rows"]
    assert rows == [{"value": row.value, "lco_amplitude": 2.9}, {"value": "other"}]
