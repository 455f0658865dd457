"""The paper's wing as a ready model, and its two root boundary conditions."""

from __future__ import annotations

from .errors import ShellInputError
from .mesh import Mesh, delta_wing_mesh
from .model import ShellModel

ROOT_BCS = ("fixed", "springs")


def apply_root_bc(model: ShellModel, mesh: Mesh, root_bc: str = "fixed",
                  k_translation: float = 1.0e6, k_rotation: float = 1.0e3) -> ShellModel:
    """Clamp the ``root_clamp`` nodes.

    ``fixed``: all six dofs fixed. ``springs``: uz, rx, ry fixed; ux, uy held by linear
    springs k_translation (N/m per node) and rz by k_rotation (N*m/rad per node).
    """
    clamp = mesh.node_sets["root_clamp"]
    if root_bc == "fixed":
        model.fix(clamp, "ux uy uz rx ry rz")
    elif root_bc == "springs":
        model.fix(clamp, "uz rx ry")
        model.add_springs(clamp, "ux uy", k_translation)
        model.add_springs(clamp, "rz", k_rotation)
    else:
        raise ShellInputError(f"root_bc = {root_bc!r}: must be one of {', '.join(ROOT_BCS)}")
    return model


def delta_wing_model(root_chord: float = 0.381, span: float = 0.381,
                     n_chord_elements: int = 33, clamp_start: float = 0.2,
                     clamp_end: float = 0.8, thickness: float = 1.6e-3, E: float = 3.3e9,
                     nu: float = 0.35, rho: float = 1299.0, theory: str = "corotational",
                     beta: float = 0.0, root_bc: str = "fixed", k_translation: float = 1.0e6,
                     k_rotation: float = 1.0e3, drill_factor: float = 1e-3,
                     local_strains: str = "linear", rho_infinity: float = 1.0,
                     amplitude_decay: float = 0.0):
    """(mesh, model) of the paper's delta wing; defaults are the paper's values."""
    mesh = delta_wing_mesh(root_chord, span, n_chord_elements, clamp_start, clamp_end)
    model = ShellModel(mesh.nodes, mesh.elements, thickness=thickness, E=E, nu=nu, rho=rho,
                       theory=theory, beta=beta, drill_factor=drill_factor,
                       local_strains=local_strains, rho_infinity=rho_infinity,
                       amplitude_decay=amplitude_decay)
    apply_root_bc(model, mesh, root_bc, k_translation, k_rotation)
    return mesh, model
