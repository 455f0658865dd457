"""Linearised flutter analysis about the static aeroelastic equilibrium (``aefmu flutter``).

The coupled time loop's own discrete-time system (the vortex lattice's step and the
shell's Newmark step, tightly coupled, at the aero time step), linearised about the
static equilibrium at each speed; its exact eigenvalues followed in speed, and the speed
where the least stable one leaves the unit circle. One job per module, bottom first:

- :mod:`~master.flutter.shapes`: one word for a mode shape (``bending``, ``torsion``...);
- :mod:`~master.flutter.equilibrium`: the static aeroelastic equilibrium, the state the
  analysis linearises about (and the ramp starts from);
- :mod:`~master.flutter.structure`: the deformed state, its modal basis
  (:class:`ModalStructure`), the pressure-force map and the Newmark transition;
  :class:`FlutterError`;
- :mod:`~master.flutter.system`: the lattice's operators and the coupled linear system at
  one speed (:class:`AeroelasticSystem`), its eigenvalue iteration and full-state step;
- :mod:`~master.flutter.tracking`: the eigenvalue branches started at the first speed and
  followed from point to point (MAC), their crossings of the unit circle and the primary
  branch;
- :mod:`~master.flutter.sweep`: the analysis over the speeds (:class:`FlutterAnalysis`,
  :func:`flutter`, :class:`FlutterResult`), its defaults (:data:`DEFAULT_MODES`,
  :data:`DEFAULT_SPEEDS`) and the deformed-state frequencies against alpha.

The command line is :mod:`master.cli.flutter`. The names below are those used outside the
package.
"""

from master.flutter.equilibrium import (CorePieces, StaticDivergenceError, StaticSolution,
                                        static_aeroelastic)
from master.flutter.shapes import describe_mode
from master.flutter.structure import FlutterError
from master.flutter.sweep import (DEFAULT_MODES, DEFAULT_SPEEDS, FlutterAnalysis, FlutterResult,
                                  deformed_frequencies, flutter)

__all__ = ["CorePieces", "DEFAULT_MODES", "DEFAULT_SPEEDS", "FlutterAnalysis", "FlutterError",
           "FlutterResult", "StaticDivergenceError", "StaticSolution", "deformed_frequencies",
           "describe_mode", "flutter", "static_aeroelastic"]
