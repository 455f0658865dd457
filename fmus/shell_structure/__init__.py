"""Geometrically nonlinear flat-shell finite elements for plates (numpy/scipy only).

Corotational (default), von Karman and linear theories on one element: membrane Q4 with
incompatible modes (CST for triangles), discrete-Kirchhoff bending (DKQ/DKT), a small
drilling stiffness, lumped mass; Newmark-Newton dynamics as a pure step function.
"""

from .errors import ConvergenceError, ShellError, ShellInputError
from .mesh import Mesh, delta_wing_mesh, rectangle_mesh
from .model import THEORIES, ShellModel
from .state import (ShellState, StepInfo, pseudo_acceleration, state_from_arrays,
                    state_to_arrays)
from .presets import ROOT_BCS, apply_root_bc, delta_wing_model

__all__ = [
    "ConvergenceError", "ShellError", "ShellInputError", "Mesh", "delta_wing_mesh",
    "rectangle_mesh", "ShellModel", "ShellState", "StepInfo", "state_from_arrays", "pseudo_acceleration",
    "state_to_arrays", "ROOT_BCS", "THEORIES", "apply_root_bc", "delta_wing_model",
]
