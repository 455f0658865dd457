"""FMI 2.0 co-simulation adapter of the vortex-lattice core (model identifier ``vlm_aero``).

Built by ``master.build`` with pythonfmu. Inside the FMU this file is
``resources/aefmu_vlm_<tag>_slave.py``, the core package ``resources/aefmu_vlm_<tag>_core``
and the FMI helpers ``resources/aefmu_vlm_<tag>_fmi.py`` (unique names, ``<tag>`` a hash
of the code: pythonfmu imports by file name and caches modules per interpreter). ``resources/aefmu_vlm_build.json`` holds the wing,
the lattice size, the aerodynamic time step and the interface node cloud fixed at build
time (the shell mesh nodes by default, or any x, y cloud from a CSV).

Variables (DESIGN.md section 4): parameters ``rho_air alpha_deg wake_chords`` (fixed);
inputs ``U_inf uz[k] vz[k]``; outputs ``p[k] lift CL``. As extensions, the calculated
parameters ``x0[k] y0[k] n_nodes`` give the interface nodes and ``aero_dt`` the step.

Time stepping: the lattice advances in steps of ``aero_dt``. A communication step that
is a multiple of it (to 1e-9 relative) is taken as that many steps of exactly
``aero_dt`` (the wake geometry and its influence matrix A_w stay fixed); any other
communication step h is taken in ``ceil(h / aero_dt)`` equal sub-steps, which changes the
wake geometry (A_w is rebuilt while it changes: correct, but slower). Inputs are held
constant over the communication step (``canInterpolateInputs`` is false) and apply at the
end of every sub-step, the core's convention. U_inf must be > 0 to step.
"""

from __future__ import annotations

import json
import math
import traceback
from pathlib import Path

import numpy as np
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status

if __package__:                       # imported from the project (fmus.vlm_aero)
    from . import VortexLattice
    from .. import fmi_common
    from .errors import VlmError
    from .transfer import Interface
else:                                 # inside the FMU, imported by file name
    import importlib
    _prefix = __name__[:-len("slave")]          # aefmu_vlm_<code tag>_ (see master.build)
    VortexLattice = importlib.import_module(_prefix + "core").VortexLattice
    VlmError = importlib.import_module(_prefix + "core.errors").VlmError
    Interface = importlib.import_module(_prefix + "core.transfer").Interface
    fmi_common = importlib.import_module(_prefix + "fmi")

KIND = "vlm_aero"
BUILD_FILE = "aefmu_vlm_build.json"

P, CP = Fmi2Causality.parameter, Fmi2Causality.calculatedParameter
IN, OUT = Fmi2Causality.input, Fmi2Causality.output
FIXED, CONT = Fmi2Variability.fixed, Fmi2Variability.continuous

PARAMETERS = (                        # name, unit, validity (lo, hi, closed)
    ("rho_air", "kg/m3", (0.0, math.inf, False)),
    ("alpha_deg", "deg", (-15.0, 15.0, True)),
    ("wake_chords", "1", (0.0, 100.0, False)),
)


def read_build_file(resources: str | None) -> dict:
    return json.loads((Path(resources or ".") / BUILD_FILE).read_text())


class VlmAeroFmu(fmi_common.FmuStateMixin, Fmi2Slave):
    """Unsteady vortex lattice of the delta wing on a fixed interface node cloud."""

    KIND = KIND

    description = "Unsteady vortex-lattice aerodynamics of the delta wing (aefmu)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=5.0e-4)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = KIND
        build = read_build_file(self.resources)
        self._wing, self._lattice = build["wing"], build["lattice"]
        self._guid = build.get("guid")
        nodes = np.asarray(build["nodes"], dtype=float)          # (n_nodes, 2) m
        self._nodes = nodes
        self._elements = (None if build.get("elements") is None
                          else np.asarray(build["elements"], dtype=np.int64))
        self._n_nodes = n = len(nodes)
        defaults = build["defaults"]

        self.ports = fmi_common.PortTable(self)
        for name, unit, _ in PARAMETERS:
            self.ports.scalar(name, P, FIXED, start=float(defaults[name]), unit=unit)
        self.ports.array("x0", n, CP, FIXED, nodes[:, 0], unit="m",
                         description="interface node x coordinate")
        self.ports.array("y0", n, CP, FIXED, nodes[:, 1], unit="m",
                         description="interface node y coordinate")
        fmi_common.register_integer(self, "n_nodes", CP, FIXED, lambda: self._n_nodes,
                                    "number of interface nodes N")
        self.ports.scalar("aero_dt", CP, FIXED, start=float(self._lattice["dt"]), unit="s",
                          description="time step of the lattice")
        self.ports.scalar("U_inf", IN, CONT, start=float(defaults["U_inf"]), unit="m/s",
                          description="free-stream speed (> 0 to step)")
        self.ports.array("uz", n, IN, CONT, 0.0, unit="m",
                         description="structural displacement normal to the wing")
        self.ports.array("vz", n, IN, CONT, 0.0, unit="m/s",
                         description="structural velocity normal to the wing")
        self.ports.array("p", n, OUT, CONT, 0.0, unit="Pa",
                         description="pressure lower minus upper at the interface nodes")
        self.ports.scalar("lift", OUT, CONT, 0.0, unit="N")
        self.ports.scalar("CL", OUT, CONT, 0.0, unit="1",
                          description="lift coefficient on the half-wing area c*b/2")
        self.ports.finalize(len(self.vars))

        self._vl = None
        self._interface = None
        self._state = None

    # FMI model description ------------------------------------------------------------
    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        return fmi_common.complete_model_structure(root, self.ports,
                                                   str(self._guid or self.guid))

    # FMI variable access (vectorised) ---------------------------------------------------
    def get_real(self, vrs):
        return self.ports.get_real(vrs)

    def set_real(self, vrs, values):
        self.ports.set_real(vrs, values)

    # initialization ---------------------------------------------------------------------
    def exit_initialization_mode(self):
        errors = [message for name, _, (lo, hi, closed) in PARAMETERS
                  if (message := fmi_common.finite_in_range(name, self.ports.get(name),
                                                            lo, hi, closed))]
        if errors:
            message = "vlm_aero: invalid parameter(s): " + "; ".join(errors)
            self.log(message, Fmi2Status.error)
            raise fmi_common.PortError(message)
        try:
            self._vl = VortexLattice.delta_wing(
                root_chord=self._wing["root_chord"], span=self._wing["span"],
                n_chord=self._lattice["n_chord"], n_span=self._lattice["n_span"],
                wake_chords=self.ports.get("wake_chords"))
            self._interface = Interface.for_lattice(self._vl, self._nodes,
                                                    elements=self._elements)
        except VlmError as err:
            self.log(f"vlm_aero: set-up failed: {err}", Fmi2Status.error)
            raise
        U = self.ports.get("U_inf")
        dt = self.ports.get("aero_dt")
        # with the speed known, start with the full-length wake geometry (zero
        # circulation): the same impulsive start, but A_w is built once
        self._state = (self._vl.initial_state(U, dt) if math.isfinite(U) and U > 0
                       else self._vl.initial_state())
        self.ports.initialized = True

    # time stepping ----------------------------------------------------------------------
    def _substeps(self, step_size: float) -> tuple[int, float]:
        dt = self.ports.get("aero_dt")
        n = max(1, round(step_size / dt))
        if abs(n * dt - step_size) <= 1e-9 * step_size:
            return n, dt
        n = max(1, math.ceil(step_size / dt))
        return n, step_size / n

    def do_step(self, current_time, step_size):
        if self._vl is None:
            self.log("vlm_aero: do_step before exitInitializationMode", Fmi2Status.error)
            return False
        start_state, start_values = self._state, self.ports.values.copy()
        try:
            if not (math.isfinite(step_size) and step_size > 0.0):
                raise fmi_common.PortError(f"communication step {step_size!r} must be > 0")
            U = self.ports.get("U_inf")
            if not (math.isfinite(U) and U > 0.0):
                raise fmi_common.PortError(f"U_inf = {U!r}: must be finite and > 0 to step")
            inputs = self._interface.step_inputs(
                U, self.ports.get("rho_air"), math.radians(self.ports.get("alpha_deg")),
                self.ports["uz"].copy(), self.ports["vz"].copy())
            n_sub, dt = self._substeps(step_size)
            state = self._state
            for _ in range(n_sub):
                state, outputs = self._vl.step(state, inputs, dt)
            self.ports["p"][:] = self._interface.to_struct(outputs.dp)
            self.ports["lift"][:] = outputs.lift
            self.ports["CL"][:] = outputs.CL
            self._state = state
            return True
        # The FMI boundary: whatever the core raises must become fmi2Discard with the
        # state untouched, never an exception escaping into pythonfmu (that is fmi2Fatal).
        except Exception as err:  # noqa: BLE001
            self._state = start_state
            self.ports.values[:] = start_values
            detail = "" if isinstance(err, (VlmError, fmi_common.PortError)) else (
                "\n" + traceback.format_exc(limit=6))
            self.log(f"vlm_aero: step t = {current_time:.9g} s, h = {step_size:.3g} s "
                     f"discarded, state rolled back: {type(err).__name__}: {err}{detail}",
                     Fmi2Status.discard)
            return False

    # FMU state ----------------------------------------------------------------------------
    def _state_arrays(self) -> dict:
        arrays = {f"core.{k}": v for k, v in self._vl.state_to_arrays(self._state).items()}
        arrays["fmu.ports"] = self.ports.values
        return arrays

    def _core_ready(self) -> bool:
        return self._vl is not None

    def _restore_state(self, state) -> None:
        try:
            self._state = self._vl.state_from_arrays(fmi_common.core_arrays(state))
        except VlmError as err:
            raise fmi_common.StateBlobError(f"{KIND}: {err}") from None
        self.ports.values[:] = state["fmu.ports"]
