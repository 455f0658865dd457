"""Configuration loading (the ``aefmu modes`` command: tests/cli/test_modes.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from master.cli.main import main
from master.config import Config, ConfigError, load_config

DEFAULT = Path(__file__).resolve().parents[1] / "configs" / "duke_delta_wing.toml"


def test_default_file_spells_out_the_built_in_defaults():
    assert load_config(DEFAULT) == Config()
    assert load_config(None) == Config()


def test_the_paper_steps_file_gives_the_former_default_steps_and_nothing_else():
    import dataclasses

    paper = load_config(DEFAULT.parent / "paper_steps.toml")
    assert (paper.aero.dt, paper.structure.max_substep) == (5e-4, 5e-4)
    assert (Config().aero.dt, Config().structure.max_substep) == (2.5e-4, 2.5e-4)
    assert paper == dataclasses.replace(
        Config(), aero=dataclasses.replace(Config().aero, dt=5e-4),
        structure=dataclasses.replace(Config().structure, max_substep=5e-4))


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


# ----------------------------------------------------------------------------- issue 7 §4


def _cli(capsys, argv):
    """(exit status, stderr lines) of ``aefmu argv``."""
    status = main(argv)
    err = capsys.readouterr().err
    return status, [line for line in err.splitlines() if line.strip()]


@pytest.mark.parametrize("section, name, table", [
    ("aero", "rho_air", "vlm"), ("aero", "alpha_deg", "vlm"),
    ("aero", "wake_chords", "vlm"), ("aero", "dt", "vlm"),
    ("material", "E", "shell"), ("material", "nu", "shell"), ("material", "rho", "shell"),
    ("material", "thickness", "shell"), ("structure", "beta", "shell"),
    ("structure", "k_translation", "shell"), ("structure", "k_rotation", "shell"),
    ("structure", "max_substep", "shell"), ("structure", "newton_tol", "shell"),
])
def test_config_ranges_are_the_cores_ranges(section, name, table):
    """Each bound of the cores' parameter tables is the config's bound, with its message."""
    import math

    from fmus.shell_structure import parameters as shell
    from fmus.vlm_aero import parameters as vlm
    from master.config import config_from_dict

    module = {"vlm": vlm, "shell": shell}[table]
    lo, hi, lo_closed, hi_closed = module.PARAMETERS[name][:4]
    # the shortest step needs a short wake to stay within MAX_WAKE_ROWS
    other = {"wake_chords": 0.1} if name == "dt" else {}
    for bound, closed, outward in ((lo, lo_closed, -1.0), (hi, hi_closed, 1.0)):
        if not math.isfinite(bound):
            continue
        just_outside = bound + outward * max(abs(bound), 1.0) * 1e-9
        outside = just_outside if closed else bound
        with pytest.raises(ConfigError) as info:
            config_from_dict({section: {name: outside, **other}})
        assert str(info.value) == f"<dict>: [{section}] {module.parameter_error(name, outside)}"
        if closed:
            config_from_dict({section: {name: bound, **other}})  # the bound itself is in


@pytest.mark.parametrize("text, words", [
    ("[aero]\ndt = 1e-300\n", ["dt = 1e-300", "[1e-06, 0.1] s"]),
    ("[structure]\nn_chord_elements = 100000\n",
     ["n_chord_elements = 100000", "5000150001 nodes", "n_chord_elements <= 153"]),
    ("[structure]\nn_chord_elements = 200\n",
     ["n_chord_elements = 200", "20301 nodes", "121806 dofs", "n_chord_elements <= 153"]),
    ("[aero]\nn_chord = 1\nn_span = 1\n", ["n_chord = 1", ">= 2"]),
    ("[aero]\nn_span = 1\n", ["n_span = 1", ">= 2"]),
    ("[aero]\nn_chord = 60\nn_span = 60\n", ["60 * 60 = 3600 panels", "at most 2500"]),
])
def test_sizes_and_steps_refused_at_the_door(tmp_path, capsys, text, words):
    """Before: dt = 1e-300 built and hung at the first step, 100000 elements ended in a
    MemoryError traceback, 200 ran aefmu modes for over a minute without a word, a 1 x 1
    lattice built and failed with a QhullError in the FMU. Now: one line, status 2, at once."""
    import time

    path = tmp_path / "wing.toml"
    path.write_text(text)
    for command in (["modes"], ["build", "--out", str(tmp_path / "out")]):
        t0 = time.perf_counter()
        status, lines = _cli(capsys, command + ["--config", str(path)])
        assert time.perf_counter() - t0 < 5.0
        assert status == 2 and len(lines) == 1, lines
        assert lines[0].startswith(f"aefmu {command[0]}: error: {path}: [")
        for word in words:
            assert word in lines[0]
    assert not (tmp_path / "out").exists()


def test_largest_allowed_mesh_is_the_documented_limit():
    from fmus.shell_structure import mesh
    from master.config import config_from_dict

    n = mesh.max_chord_elements()
    assert mesh.delta_wing_size(n)[0] <= mesh.MAX_NODES < mesh.delta_wing_size(n + 1)[0]
    assert config_from_dict({"structure": {"n_chord_elements": n}})
    with pytest.raises(ConfigError, match=f"n_chord_elements = {n + 1}"):
        config_from_dict({"structure": {"n_chord_elements": n + 1}})
    small = mesh.delta_wing_mesh(n_chord_elements=7)
    assert (small.n_nodes, small.n_elements) == mesh.delta_wing_size(7)
    with pytest.raises(mesh.ShellInputError, match="limit is 12000 nodes"):
        mesh.delta_wing_mesh(n_chord_elements=100000)          # the core refuses too


@pytest.mark.parametrize("content, words", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", ["binary file", "NUL byte at offset 8"]),
    (b"[material]\n# Pl\xe9xiglas\nnu = 0.35\n",
     ["not UTF-8 text", "byte 0xe9", "line 2"]),
])
def test_binary_or_non_utf8_config_names_the_file(tmp_path, capsys, content, words):
    """Before: a UnicodeDecodeError message that named neither the file nor the line."""
    path = tmp_path / "wing.bin"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value).startswith(f"{path}: ")
    for word in words:
        assert word in str(info.value)
    status, lines = _cli(capsys, ["modes", "--config", str(path)])
    assert status == 2 and lines == [f"aefmu modes: error: {info.value}"]


def test_oversized_config_is_refused_without_reading_it_all(tmp_path):
    path = tmp_path / "huge.toml"
    path.write_bytes(b"# " + b"x" * 2_000_000 + b"\n")
    with pytest.raises(ConfigError, match="larger than 1000000 bytes, not a configuration file"):
        load_config(path)


@pytest.mark.parametrize("dt, rows", [(1e-6, 60960), (6e-6, 10160)])
def test_step_that_makes_a_huge_wake_is_refused(dt, rows):
    """dt in the parameter range but tiny for the wake: 4 root chords at U*dt per row."""
    from master.config import MAX_WAKE_ROWS, config_from_dict, wake_rows

    with pytest.raises(ConfigError, match=rf"dt = {dt!r}: .* holds {rows} rows; the limit "
                                          rf"is {MAX_WAKE_ROWS} rows"):
        config_from_dict({"aero": {"dt": dt}})
    assert wake_rows(Config(), 25.0) == 244                   # 4 * 0.381 / (25 * 2.5e-4)
    from fmus.vlm_aero import VortexLattice                   # the core agrees
    for U in (25.0, 7.3):
        state = VortexLattice.delta_wing(n_chord=4, n_span=4).initial_state(U, 2.5e-4)
        assert len(state.wake_gamma) == wake_rows(Config(), U)
    shorter = config_from_dict({"aero": {"dt": dt, "wake_chords": 4.0 * MAX_WAKE_ROWS / rows}})
    assert wake_rows(shorter, 25.0) <= MAX_WAKE_ROWS
