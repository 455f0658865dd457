"""Vortex-lattice aerodynamics core: planar vortex rings and wake, unsteady loads, and the
mesh transfer to and from a structural node cloud.

Plain numpy/scipy and relative imports only: the aero FMU bundles this package under
another name.
"""

from .errors import VlmError, VlmInputError, VlmStateError
from .lattice import Lattice, build_lattice, delta_wing_corners, trapezoidal_wing_corners
from .state import (AeroState, StepInputs, StepOutputs, state_from_arrays,
                    state_to_arrays)
from .transfer import (CollocationMotion, Interface, LoadBalance,
                       node_areas_from_elements)
from .vortex_lattice import SteadySolution, VortexLattice

__all__ = [
    "AeroState", "CollocationMotion", "Interface", "LoadBalance", "node_areas_from_elements",
    "Lattice", "SteadySolution", "StepInputs", "StepOutputs", "VlmError",
    "VlmInputError", "VlmStateError", "VortexLattice", "build_lattice",
    "delta_wing_corners", "state_from_arrays", "state_to_arrays",
    "trapezoidal_wing_corners",
]
