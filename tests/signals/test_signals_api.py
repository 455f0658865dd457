"""master.signals as a package: it exports every name the rest of the code uses, each from
the one module that defines it, and its modules import one another only downward."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import re
from pathlib import Path

import master.signals as signals

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "master" / "signals"
#: lowest first, as the package docstring lists them: a module imports only earlier ones
MODULES = ("prepare", "spectrum", "cycles", "damping", "onset", "point")


def test_the_names_used_outside_the_package_import_from_it():
    # what master/experiments/ramp.py, master/study/sensitivity.py and the tests
    # (tests/experiments, tests/flutter, tests/signals) call through ``pp`` or import
    from master.signals import (DampedResponse, FlutterOnset, PostprocessError,  # noqa: F401
                                RIPPLE_FRACTION, _confirmed_extrema, _refine,
                                amplitude_change_per_cycle, critical_pole, cycle_peaks,
                                damped_response, dominant_frequency, fit_damping,
                                flutter_onset_from_amplitude, flutter_onset_from_damping,
                                growth_window, harmonic_amplitudes, landau_fit,
                                lco_amplitude, linear_growth, resample_uniform,
                                speed_point, steady_state)
    from master.signals.cycles import RIPPLE_FRACTION as ripple      # sensitivity.py
    assert ripple is RIPPLE_FRACTION
    assert issubclass(PostprocessError, ValueError)


def test_every_pp_name_in_the_code_is_exported():
    """Every ``pp.<name>`` in a file of master/, tests/ or benchmarks/ that imports
    ``from master import signals as pp`` resolves on the package."""
    used = {}
    for path in [*REPO.glob("master/**/*.py"), *REPO.glob("tests/**/*.py"),
                 *REPO.glob("benchmarks/*.py")]:
        text = path.read_text()
        if not re.search(r"^\s*from master import signals as pp\b", text, re.M):
            continue
        for name in re.findall(r"\bpp\.([A-Za-z_]\w*)", text):
            used.setdefault(name, set()).add(str(path.relative_to(REPO)))
    assert {"speed_point", "damped_response", "cycle_peaks"} <= set(used)
    missing = {name: sorted(files) for name, files in used.items()
               if not hasattr(signals, name)}
    assert not missing, f"used as pp.<name> but not exported by master.signals: {missing}"


def _defined_public_names(module: str) -> set[str]:
    """Top-level functions, classes and constants that ``master.signals.<module>`` defines."""
    tree = ast.parse((PACKAGE / f"{module}.py").read_text())
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                elts = target.elts if isinstance(target, ast.Tuple) else [target]
                names |= {e.id for e in elts if isinstance(e, ast.Name)}
    return {n for n in names if not n.startswith("_") and n != "log"}


def test_all_is_every_public_name_each_from_its_one_home_module():
    homes = {}
    for module in MODULES:
        mod = importlib.import_module(f"master.signals.{module}")
        for name in _defined_public_names(module):
            assert name not in homes, f"{name} defined in {homes[name]} and {module}"
            homes[name] = module
            assert getattr(signals, name) is getattr(mod, name), name
    assert sorted(signals.__all__) == sorted(homes)
    assert len(signals.__all__) == len(set(signals.__all__))


def test_the_package_has_its_modules_and_no_postprocess():
    files = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    assert files == set(MODULES)
    assert importlib.util.find_spec("master.signals.postprocess") is None
    for module in MODULES:
        assert f"master.signals.{module}" in signals.__doc__, module


def test_the_modules_import_one_another_only_downward():
    upward = []
    for rank, module in enumerate(MODULES):
        tree = ast.parse((PACKAGE / f"{module}.py").read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                    "master.signals."):
                other = node.module.split(".")[2]
                if MODULES.index(other) >= rank:
                    upward.append(f"{module} imports {other}")
    assert not upward, upward
