"""Building the FMUs: determinism, contract variables, fmpy validate, CSV errors."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmu_fixtures import TEST_CONFIG, aero_fmu, shell_fmu, standin_shell  # noqa: F401
from master.fmi.build import (_shell_build_data, build_fmu, fix_pythonfmu_binary,
                          read_interface_nodes)
from master.errors import ConfigError

SHELL_CONTRACT = {
    # name: (causality, variability, unit)
    "E": ("parameter", "fixed", "Pa"), "nu": ("parameter", "fixed", "1"),
    "rho": ("parameter", "fixed", "kg/m3"), "thickness": ("parameter", "fixed", "m"),
    "beta": ("parameter", "fixed", "s"), "k_translation": ("parameter", "fixed", "N/m"),
    "k_rotation": ("parameter", "fixed", "N.m/rad"),
    "max_substep": ("parameter", "tunable", "s"), "newton_tol": ("parameter", "tunable", "1"),
    "theory": ("parameter", "fixed", None), "root_bc": ("parameter", "fixed", None),
    "n_nodes": ("calculatedParameter", "fixed", None),
    "x0[1]": ("calculatedParameter", "fixed", "m"), "y0[1]": ("calculatedParameter", "fixed", "m"),
    "p[1]": ("input", "continuous", "Pa"),
    "ux[1]": ("output", "continuous", "m"), "uy[1]": ("output", "continuous", "m"),
    "uz[1]": ("output", "continuous", "m"), "vz[1]": ("output", "continuous", "m/s"),
    "tip_ux": ("output", "continuous", "m"), "tip_uy": ("output", "continuous", "m"),
    "tip_uz": ("output", "continuous", "m"), "tip_vz": ("output", "continuous", "m/s"),
    "tip_az": ("output", "continuous", "m/s2"),
    "newton_iterations": ("output", "discrete", None),
}
AERO_CONTRACT = {
    "rho_air": ("parameter", "fixed", "kg/m3"), "alpha_deg": ("parameter", "fixed", "deg"),
    "wake_chords": ("parameter", "fixed", "1"), "U_inf": ("input", "continuous", "m/s"),
    "uz[1]": ("input", "continuous", "m"), "vz[1]": ("input", "continuous", "m/s"),
    "p[1]": ("output", "continuous", "Pa"), "lift": ("output", "continuous", "N"),
    "CL": ("output", "continuous", "1"),
}


def _check_contract(path, contract, n_nodes):
    md = read_model_description(str(path))
    variables = {v.name: v for v in md.modelVariables}
    for name, (causality, variability, unit) in contract.items():
        v = variables[name]
        assert (v.causality, v.variability) == (causality, variability), name
        assert v.unit == unit, name
    for base in {n.split("[")[0] for n in contract if "[" in n}:
        names = [f"{base}[{k}]" for k in range(1, n_nodes + 1)]
        assert all(n in variables for n in names)
        assert f"{base}[{n_nodes + 1}]" not in variables
    return md


def test_shell_fmu_contract_and_nodes(shell_fmu):
    data = _shell_build_data(TEST_CONFIG)
    nodes = np.asarray(data["nodes"])
    md = _check_contract(shell_fmu, SHELL_CONTRACT, len(nodes))
    assert md.coSimulation.modelIdentifier == "shell_structure"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    from master.fmi.fmu_handle import FmuHandle   # calculated parameters: the mesh nodes
    with FmuHandle(shell_fmu, "nodes") as h:
        assert h.get("n_nodes") == len(nodes)
        np.testing.assert_array_equal(h.get_array("x0"), nodes[:, 0])
        np.testing.assert_array_equal(h.get_array("y0"), nodes[:, 1])


def test_aero_fmu_contract(aero_fmu):
    n = len(_shell_build_data(TEST_CONFIG)["nodes"])
    md = _check_contract(aero_fmu, AERO_CONTRACT, n)
    assert md.coSimulation.modelIdentifier == "vlm_aero"


@pytest.mark.parametrize("which", ["standin_shell", "shell_fmu", "aero_fmu"])
def test_fmpy_validate_is_clean(which, request):
    assert validate_fmu(str(request.getfixturevalue(which))) == []


def test_build_is_deterministic(tmp_path, standin_shell):
    data = _shell_build_data(TEST_CONFIG)
    a = build_fmu("shell_structure", data, tmp_path / "a")
    b = build_fmu("shell_structure", data, tmp_path / "b")
    assert a.read_bytes() == b.read_bytes()
    with zipfile.ZipFile(a) as zf:
        names = zf.namelist()
        assert names == sorted(names)
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    # the GUID depends on the contents: another configuration gives another GUID
    guid = read_model_description(str(a)).guid
    assert guid != read_model_description(str(standin_shell)).guid


def test_bundled_modules_have_unique_names(shell_fmu, standin_shell):
    def top_level(path):
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            assert not any("__pycache__" in n or n.endswith("fmu_slave.py") for n in names)
            slave = zf.read("resources/slavemodule.txt").decode()
        return slave, {n.split("/")[1] for n in names if n.startswith("resources/")}, names

    slave, top, names = top_level(shell_fmu)
    prefix = slave[:-len("slave")]
    assert prefix.startswith("aefmu_shell_") and len(prefix) == len("aefmu_shell_") + 11
    assert top == {f"{slave}.py", f"{prefix}fmi", f"{prefix}core",
                   "aefmu_shell_build.json", "pythonfmu", "slavemodule.txt"}
    # the fmi_common package, every module of it, as the folder <prefix>fmi
    package = Path(__file__).resolve().parents[2] / "fmus" / "fmi_common"
    assert {n.split("/", 2)[2] for n in names if n.startswith(f"resources/{prefix}fmi/")} == {
        f.name for f in package.glob("*.py")}
    # another core (the stand-in) gets other module names: both can live in one process
    other, _, _ = top_level(standin_shell)
    assert other != slave and other.startswith("aefmu_shell_")


def test_pythonfmu_fixes_patch_only_two_spots(shell_fmu):
    import pythonfmu
    from pathlib import Path
    original = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64"
                / "libpythonfmu-export.so").read_bytes()
    with zipfile.ZipFile(shell_fmu) as zf:
        shipped = zf.read("binaries/linux64/shell_structure.so")
    assert len(shipped) == len(original) and shipped != original
    differ = np.flatnonzero(np.frombuffer(shipped, np.uint8) != np.frombuffer(original, np.uint8))
    assert len(differ) <= 3                                  # one ret, one short jump
    assert fix_pythonfmu_binary(shipped) == shipped            # idempotent
    assert fix_pythonfmu_binary(b"not an elf file") == b"not an elf file"


@pytest.mark.parametrize("text, message", [
    ("x,y\n0,0\n1,0\n1,abc\n", "line 4"),
    ("0 0\n1 0\n1 1 0 5\n", "line 3: expected 2 columns"),
    ("0,0\n1,0\n# comment\n\n1,nan\n", "line 5: coordinates must be finite"),
    ("0,0\n1,0\n0,0\n", "line 3: node (0.0, 0.0) repeats line 1"),
    ("0,0\n1,1\n", "at least 3 interface nodes"),
    ("0,0\n1,1\n2,2\n", "collinear"),
])
def test_interface_csv_errors_name_the_line(tmp_path, text, message):
    path = tmp_path / "nodes.csv"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_interface_nodes(path)


def test_interface_csv_formats(tmp_path):
    path = tmp_path / "nodes.csv"
    path.write_text("# my plate\nx;y\n0;0\n0.3;0\n0.3;0.2\n")
    np.testing.assert_array_equal(read_interface_nodes(path), [[0, 0], [0.3, 0], [0.3, 0.2]])
    path.write_text("0 0 0\n0.3 0 0\n0.3 0.2 0.001\n")
    assert read_interface_nodes(path).shape == (3, 2)
    with pytest.raises(ConfigError, match="cannot read"):
        read_interface_nodes(tmp_path / "missing.csv")


def test_build_fmus_with_csv(tmp_path):
    from master.fmi.build import build_fmus
    xs, ys = np.meshgrid(np.linspace(0.0, 0.381, 7), np.linspace(0.0, 0.381, 7))
    keep = xs >= ys
    csv = tmp_path / "cloud.csv"
    csv.write_text("x,y\n" + "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in zip(xs[keep], ys[keep])))
    paths = build_fmus(TEST_CONFIG, tmp_path / "out", csv)
    assert sorted(paths) == ["shell_structure", "vlm_aero"]
    md = read_model_description(str(paths["vlm_aero"]))
    n = sum(1 for v in md.modelVariables if v.name.startswith("p["))
    assert n == int(keep.sum())
    assert validate_fmu(str(paths["vlm_aero"])) == []


# ----------------------------------------------------------------------------- refusals


def _delta_cloud(n=7, scale=1.0):
    """(m, 2) nodes of a regular grid on the paper's planform (x >= y), times ``scale``."""
    xs, ys = np.meshgrid(np.linspace(0.0, 0.381, n), np.linspace(0.0, 0.381, n))
    keep = xs >= ys
    return np.stack([xs[keep], ys[keep]], axis=1) * scale


def _write_cloud(path, xy):
    path.write_text("x,y\n" + "".join(f"{x!r},{y!r}\n" for x, y in xy.tolist()))
    return path


def _moved(xy, dx):
    """The cloud with its tip node (0.381, 0.381) moved dx metres downstream."""
    out = xy.copy()
    tip = int(np.argmax(out[:, 0] + out[:, 1]))
    out[tip, 0] += dx
    return out


@pytest.mark.parametrize("label, xy", [
    ("on the wing", _delta_cloud()),
    ("millimetres", _delta_cloud(scale=1000.0)),
    ("tip node 6 % of c downstream", _moved(_delta_cloud(), 0.06 * 0.381)),
    ("tip node 1e-3 of c downstream", _moved(_delta_cloud(), 1e-3 * 0.381)),
])
def test_build_refuses_exactly_what_the_aero_fmu_refuses(label, xy):
    """The build runs the FMU's own interface set-up (Interface.for_lattice on the
    configured lattice), so it refuses a node cloud if and only if the FMU would."""
    from fmus.vlm_aero import Interface, VlmError, VortexLattice
    from master.fmi.build import _aero_build_data

    a, w = TEST_CONFIG.aero, TEST_CONFIG.wing
    vl = VortexLattice.delta_wing(root_chord=w.root_chord, span=w.span, n_chord=a.n_chord,
                                  n_span=a.n_span)
    try:
        Interface.for_lattice(vl, xy)
        fmu_message = None
    except VlmError as err:
        fmu_message = str(err)
    try:
        _aero_build_data(TEST_CONFIG, xy)
        build_message = None
    except ConfigError as err:
        build_message = str(err)
    assert (build_message is None) == (fmu_message is None), label
    if fmu_message is not None:
        assert build_message.endswith(fmu_message) and "interface-nodes CSV" in build_message
    assert (fmu_message is None) == (label in ("on the wing", "tip node 1e-3 of c downstream"))


def test_build_refuses_nodes_far_outside_before_writing(tmp_path, capsys):
    """Before: a CSV in millimetres built, and the aero FMU failed when it initialised."""
    import time

    from master.fmi.build import build_fmus
    from master.cli.main import main

    csv = _write_cloud(tmp_path / "mm.csv", _delta_cloud(scale=1000.0))
    with pytest.raises(ConfigError, match="outside the wing planform"):
        build_fmus(TEST_CONFIG, tmp_path / "out", csv)
    assert not list((tmp_path / "out").glob("*.fmu"))
    t0 = time.perf_counter()
    status = main(["build", "--interface-nodes", str(csv), "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert time.perf_counter() - t0 < 10.0
    assert status == 2 and len(lines) == 1
    assert "interface-nodes CSV, 28 nodes" in lines[0] and "538 m outside" in lines[0]
    assert not list((tmp_path / "out").glob("*.fmu"))


@pytest.mark.parametrize("n_chord, n_span", [(1, 1), (1, 3), (3, 1), (1, 8), (8, 1)])
def test_lattice_below_two_by_two_fails_in_the_core_and_is_refused_by_the_config(
        n_chord, n_span):
    """One panel along the chord or the span leaves the pressure points collinear: the
    aero FMU's interface set-up fails (a QhullError at initialisation, before). The
    config refuses it now, naming the field and the minimum."""
    from scipy.spatial import QhullError

    from fmus.vlm_aero import VlmError, VortexLattice
    from master.config import config_from_dict
    from master.models import interface_for_nodes, shell_mesh

    mesh = shell_mesh(TEST_CONFIG)
    with pytest.raises((QhullError, VlmError)):
        interface_for_nodes(VortexLattice.delta_wing(n_chord=n_chord, n_span=n_span),
                            mesh.nodes[:, :2], mesh.elements)
    bad = "n_chord" if n_chord == 1 else "n_span"
    with pytest.raises(ConfigError, match=rf"\[aero\] {bad} = 1: must be an integer >= 2"):
        config_from_dict({"aero": {"n_chord": n_chord, "n_span": n_span}})


def test_smallest_allowed_lattice_runs_in_fmpy(tmp_path):
    """2 x 2 is the real minimum: its FMU initialises, steps and gives finite pressure
    with the lift of a positive angle of attack."""
    import dataclasses

    from fmpy import simulate_fmu

    from master.fmi.build import _aero_build_data
    from master.config import AeroConfig

    config = dataclasses.replace(TEST_CONFIG, aero=AeroConfig(n_chord=2, n_span=2))
    fmu = build_fmu("vlm_aero", _aero_build_data(config, None), tmp_path)
    n = len(_shell_build_data(TEST_CONFIG)["nodes"])
    result = simulate_fmu(str(fmu), start_values={"U_inf": 25.0, "alpha_deg": 2.0},
                          stop_time=0.005, output_interval=5e-4,
                          output=["CL", "lift"] + [f"p[{k}]" for k in range(1, n + 1)])
    assert len(result) == 11 and result["time"][-1] == pytest.approx(0.005)
    pressure = np.stack([result[f"p[{k}]"] for k in range(1, n + 1)], axis=1)
    assert np.isfinite(pressure).all() and np.isfinite(result["CL"]).all()
    assert (result["CL"][1:] > 0).all() and (result["lift"][1:] > 0).all()


def test_aero_build_file_starts_at_a_speed_of_the_papers_range():
    """Before: U_inf started at 0, so the aero FMU's default experiment did nothing."""
    from master.fmi.build import _aero_build_data

    assert _aero_build_data(TEST_CONFIG, None)["defaults"]["U_inf"] == 25.0


@pytest.mark.parametrize("out", ["README.md", "/proc/x"])
def test_build_out_that_cannot_be_a_folder_is_one_line(out, capsys):
    """Before: a FileExistsError / FileNotFoundError traceback after the build work."""
    import os
    import time
    from pathlib import Path

    from master.cli.main import main

    if out.startswith("/proc") and not Path("/proc/self").exists():
        pytest.skip("no /proc on this system")
    repo = Path(__file__).resolve().parents[2]
    target = repo / out if not os.path.isabs(out) else Path(out)
    before = target.read_bytes() if target.is_file() else None
    t0 = time.perf_counter()
    status = main(["build", "--out", str(target)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert time.perf_counter() - t0 < 2.0
    assert status == 2 and len(lines) == 1, lines
    assert lines[0].startswith("aefmu build: error: output folder") and str(target) in lines[0]
    if before is not None:
        assert target.read_bytes() == before


@pytest.mark.parametrize("label, xy", [
    ("millimetres", _delta_cloud(scale=1000.0)),
    ("tip node 6 % of c downstream", _moved(_delta_cloud(), 0.06 * 0.381)),
])
def test_planform_check_alone_gives_the_fmus_refusal(monkeypatch, label, xy):
    """Above SLOW_NODES the build runs only the planform check: same verdict and words."""
    import master.fmi.build as build
    from fmus.vlm_aero import Interface, VlmError
    from master.models import vortex_lattice

    monkeypatch.setattr(build, "SLOW_NODES", 10)
    with pytest.raises(VlmError) as fmu:
        Interface.for_lattice(vortex_lattice(TEST_CONFIG), xy)
    with pytest.raises(ConfigError) as built:
        build._aero_build_data(TEST_CONFIG, xy)
    assert str(built.value).endswith(str(fmu.value)), label


def test_interface_cloud_above_the_node_limit_is_refused():
    from fmus.shell_structure.mesh import MAX_NODES
    from master.fmi.build import _aero_build_data

    rng = np.random.default_rng(7)
    xy = rng.uniform(0.0, 0.381, (MAX_NODES + 1, 2))
    xy[:, 0] = np.maximum(xy[:, 0], xy[:, 1])
    with pytest.raises(ConfigError, match=f"{MAX_NODES + 1} nodes.*more than {MAX_NODES}"):
        _aero_build_data(TEST_CONFIG, xy)


@pytest.mark.parametrize("content, words", [
    (b"x,y\n0,0\n\x00\x01\x02", ["binary file", "NUL byte at offset 8"]),
    (b"# n\xf6des\nx,y\n0,0\n", ["not UTF-8 text", "byte 0xf6", "line 1"]),
])
def test_binary_or_non_utf8_interface_csv_names_the_file(tmp_path, capsys, content, words):
    """Before: a UnicodeDecodeError that named neither the file nor the line."""
    from master.cli.main import main

    path = tmp_path / "nodes.csv"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as info:
        read_interface_nodes(path)
    assert str(info.value).startswith(f"{path}: ")
    for word in words:
        assert word in str(info.value)
    status = main(["build", "--interface-nodes", str(path), "--out", str(tmp_path / "out")])
    assert status == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"aefmu build: error: {info.value}"]
