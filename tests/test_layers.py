"""The import graph: every package of the master imports only from packages below it.

The order is written down here, once, bottom first. A module may import from its own
package and from any layer below its own; the physics cores (``fmus``) import nothing of
the master.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# bottom first; the names on one line are one layer (they may not import each other
# upward either: a layer's members import only from lower layers or from themselves)
LAYERS = (
    ("errors",),
    ("config", "files", "inputs"),
    ("models", "plots"),
    ("fmi",),
    ("coupling",),
    ("signals",),
    ("flutter",),
    ("experiments",),
    ("study",),
    ("report",),
    ("cli",),
)
RANK = {name: k for k, layer in enumerate(LAYERS) for name in layer}


def _unit(module: str) -> str:
    """``master.coupling.engine`` -> ``coupling``; ``master.config`` -> ``config``."""
    parts = module.split(".")
    assert parts[0] == "master", module
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path, package: str) -> list[tuple[int, str]]:
    """(line, absolute module) of every import in ``path``, also those inside functions."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.append((node.lineno, module))
    return found


def _master_modules():
    for path in sorted((REPO / "master").rglob("*.py")):
        rel = path.relative_to(REPO).with_suffix("")
        parts = list(rel.parts)
        package = ".".join(parts if parts[-1] == "__init__" else parts[:-1])
        if parts[-1] == "__init__":
            package = ".".join(parts[:-1])
        yield path, ".".join(p for p in parts if p != "__init__"), package


def test_every_master_module_is_in_a_layer():
    units = {_unit(name) for _, name, _ in _master_modules()} - {""}
    assert units <= set(RANK), f"not in LAYERS: {sorted(units - set(RANK))}"


def test_no_package_imports_a_package_above_it():
    upward = []
    for path, name, package in _master_modules():
        unit = _unit(name)
        if not unit:
            continue
        for line, module in _imports(path, package):
            if not module.startswith("master."):
                continue
            other = _unit(module)
            if other != unit and RANK[other] >= RANK[unit]:
                upward.append(f"{path.relative_to(REPO)}:{line} ({unit}) imports {module} "
                              f"({other})")
    assert not upward, "imports upward or sideways:\n" + "\n".join(upward)


def test_the_physics_cores_import_nothing_of_the_master():
    offenders = []
    for path in sorted((REPO / "fmus").rglob("*.py")):
        for line, module in _imports(path, "fmus"):
            if module == "master" or module.startswith("master."):
                offenders.append(f"{path.relative_to(REPO)}:{line} imports {module}")
    assert not offenders, "\n".join(offenders)
