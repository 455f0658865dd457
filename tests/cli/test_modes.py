"""``aefmu modes``: the natural frequencies and mode shapes of the wing."""

from __future__ import annotations

import json

import pytest

from master.cli.main import main


def test_modes_json_is_one_object(capsys):
    assert main(["modes", "--n", "4", "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out)
    assert set(data) >= {"frequencies_hz", "n_nodes", "n_elements", "bc"}
    assert (data["n_nodes"], data["n_elements"], data["bc"]) == (595, 561, "fixed")
    f = data["frequencies_hz"]
    assert len(f) == 4 and all(a < b for a, b in zip(f, f[1:]))
    assert f[0] == pytest.approx(4.811, abs=0.01)
    assert data["descriptions"][:2] == ["bending", "torsion"]


def test_modes_text_and_bad_config_exit_status(tmp_path, capsys):
    assert main(["modes", "--bc", "springs", "--n", "2"]) == 0
    assert "springs" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text("[material]\nnu = 0.7\n")
    assert main(["modes", "--config", str(bad)]) == 2
    assert "nu" in capsys.readouterr().err


def test_legitimate_but_slow_mesh_says_so(tmp_path, capsys, monkeypatch):
    """A mesh above SLOW_NODES gets a warning on stderr even without -v (before: over a
    minute without a word at 200 elements, which is now refused)."""
    from fmus.shell_structure import mesh

    monkeypatch.setattr(mesh, "SLOW_NODES", 100)       # 8 elements: 45 nodes; use 15
    path = tmp_path / "wing.toml"
    path.write_text("[structure]\nn_chord_elements = 15\n")
    assert main(["modes", "--n", "1", "--config", str(path)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("WARNING master.cli.modes: 136 nodes: the modes take")
