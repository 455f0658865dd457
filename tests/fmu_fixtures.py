"""Shared set-up of the FMU tests: build each FMU once per test session.

Imported by the ``test_fmu_*.py`` modules; the builds are cached in this module so that
several modules importing the fixtures still build only once. Meshes are coarse where
the physics of a test allows (the shell at 8 elements along the root, the lattice 8 x 8).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sysconfig
from pathlib import Path

import pytest

from master.fmi.build import _aero_build_data, _shell_build_data, build_fmu
from master.config import AeroConfig, Config, StructureConfig

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
N_CHORD_ELEMENTS = 8
#: the tests' small wing, at the paper's steps (5e-4 s, the default before 2.5e-4 s): the
#: communication step the tests take, one structural substep to it
TEST_CONFIG = dataclasses.replace(
    Config(), structure=StructureConfig(n_chord_elements=N_CHORD_ELEMENTS, max_substep=5e-4),
    aero=AeroConfig(n_chord=8, n_span=8, dt=5e-4))

_cache: dict[str, Path] = {}


def _root(tmp_path_factory) -> Path:
    if "root" not in _cache:
        _cache["root"] = tmp_path_factory.mktemp("fmus")
    return _cache["root"]


def standin_shell_fmu(tmp_path_factory) -> Path:
    """shell_structure.fmu around the linear spring-mass stand-in core."""
    if "standin_shell" not in _cache:
        root = _root(tmp_path_factory)
        core = root / "standin_core" / "standin_shell"
        core.mkdir(parents=True)
        shutil.copyfile(HERE / "fmu_standins" / "shell_core.py", core / "__init__.py")
        for name in ("mesh.py", "errors.py", "parameters.py", "stepping.py", "guard.py",
                     "rotations.py", "kernel_cache.py"):
            shutil.copyfile(REPO / "fmus" / "shell_structure" / name, core / name)
        _cache["standin_shell"] = build_fmu("shell_structure", _shell_build_data(TEST_CONFIG),
                                            root / "standin", core)
    return _cache["standin_shell"]


def real_fmu(tmp_path_factory, model_id: str) -> Path:
    if model_id not in _cache:
        root = _root(tmp_path_factory)
        data = (_shell_build_data(TEST_CONFIG) if model_id == "shell_structure"
                else _aero_build_data(TEST_CONFIG, None))
        _cache[model_id] = build_fmu(model_id, data, root / "real")
    return _cache[model_id]


def aero_fmu_with_lattice(out_dir: Path, **lattice) -> Path:
    """vlm_aero.fmu of the test configuration with ``lattice`` entries of its build file
    replaced (e.g. ``dt=1e-300``: what a configuration the build does not check gives)."""
    data = _aero_build_data(TEST_CONFIG, None)
    data["lattice"] = dict(data["lattice"], **lattice)
    return build_fmu("vlm_aero", data, Path(out_dir))


@pytest.fixture(scope="session")
def standin_shell(tmp_path_factory) -> Path:
    return standin_shell_fmu(tmp_path_factory)


@pytest.fixture(scope="session")
def shell_fmu(tmp_path_factory) -> Path:
    return real_fmu(tmp_path_factory, "shell_structure")


@pytest.fixture(scope="session")
def aero_fmu(tmp_path_factory) -> Path:
    return real_fmu(tmp_path_factory, "vlm_aero")


# -- third-party hosts (libcosim, the C host) --------------------------------------------
def python_paths() -> str:
    """Where this interpreter finds numpy and scipy (an embedded interpreter in a venv
    does not know the venv's site-packages)."""
    import numpy
    import scipy
    dirs = {str(Path(m.__file__).resolve().parent.parent) for m in (numpy, scipy)}
    return os.pathsep.join(sorted(dirs))


def libpython() -> Path:
    path = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    if not path.is_file():
        pytest.skip(f"this Python has no shared libpython ({path})")
    return path


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    exe = tmp_path_factory.mktemp("c_host") / "fmu_host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe),
                    str(HERE / "c_host" / "fmu_host.c"), "-ldl"], check=True,
                   capture_output=True, timeout=120)
    return exe
