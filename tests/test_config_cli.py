"""Configuration loading and the ``aefmu modes`` command."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from master.cli import main
from master.config import Config, ConfigError, load_config

DEFAULT = Path(__file__).resolve().parents[1] / "configs" / "duke_delta_wing.toml"


def test_default_file_spells_out_the_built_in_defaults():
    assert load_config(DEFAULT) == Config()
    assert load_config(None) == Config()


@pytest.mark.parametrize("text,field", [
    ("[material]\nnu = 0.5\n", "nu"),
    ("[material]\nthickness = -1e-3\n", "thickness"),
    ("[wing]\nclamp_start = 0.9\n", "clamp_end"),
    ("[structure]\ntheory = \"kirchhoff\"\n", "theory"),
    ("[structure]\nroot_bc = \"hinged\"\n", "root_bc"),
    ("[structure]\nn_chord_elements = 2.5\n", "n_chord_elements"),
    ("[aero]\nrho_air = 0\n", "rho_air"),
    ("[aero]\nwake = 4\n", "wake"),
    ("[aerodynamics]\nrho_air = 1.2\n", "aerodynamics"),
    ("[material]\nE = \"stiff\"\n", "E"),
])
def test_bad_fields_are_named(tmp_path, text, field):
    path = tmp_path / "wing.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=field):
        load_config(path)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[wing\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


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
