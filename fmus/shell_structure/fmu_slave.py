"""FMI 2.0 co-simulation adapter of the shell core (model identifier ``shell_structure``).

Built by ``master.build`` with pythonfmu. Inside the FMU this file is
``resources/aefmu_shell_<tag>_slave.py``, the core package
``resources/aefmu_shell_<tag>_core`` and the FMI helpers
``resources/aefmu_shell_<tag>_fmi.py`` (unique names, ``<tag>`` a hash of the code:
pythonfmu imports by file name and caches modules per interpreter). The build also writes
``resources/aefmu_shell_build.json``: the mesh definition, the node coordinates it gives
and the parameter defaults of the wing configuration.

Variables (DESIGN.md section 4): parameters ``E nu rho thickness beta k_translation
k_rotation`` (fixed), ``max_substep newton_tol`` (tunable), strings ``theory root_bc``;
calculated parameters ``x0[k] y0[k] n_nodes``; input ``p[k]``; outputs ``ux[k] uy[k]
uz[k] vz[k] tip_ux tip_uy tip_uz tip_vz tip_az newton_iterations``.

Time stepping: a communication step h is split into ``ceil(h / max_substep)`` equal
Newmark steps; the pressure input is held constant over the communication step.
``newton_iterations`` is the total over the substeps of the last communication step.
"""

from __future__ import annotations

import json
import math
import traceback
from pathlib import Path

import numpy as np
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status

if __package__:                       # imported from the project (fmus.shell_structure)
    from . import ROOT_BCS, THEORIES, delta_wing_model, state_from_arrays, state_to_arrays
    from .. import fmi_common
    from .errors import ShellError
else:                                 # inside the FMU, imported by file name
    import importlib
    _prefix = __name__[:-len("slave")]          # aefmu_shell_<code tag>_ (see master.build)
    _core = importlib.import_module(_prefix + "core")
    delta_wing_model = _core.delta_wing_model
    state_from_arrays, state_to_arrays = _core.state_from_arrays, _core.state_to_arrays
    THEORIES, ROOT_BCS = _core.THEORIES, _core.ROOT_BCS
    ShellError = importlib.import_module(_prefix + "core.errors").ShellError
    fmi_common = importlib.import_module(_prefix + "fmi")

KIND = "shell_structure"
BUILD_FILE = "aefmu_shell_build.json"

P, CP = Fmi2Causality.parameter, Fmi2Causality.calculatedParameter
IN, OUT = Fmi2Causality.input, Fmi2Causality.output
FIXED, TUNABLE = Fmi2Variability.fixed, Fmi2Variability.tunable
CONT = Fmi2Variability.continuous

# name, unit, fixed/tunable, validity check (lo, hi, closed)
PHYSICS_PARAMETERS = (
    ("E", "Pa", FIXED, (0.0, math.inf, False)),
    ("nu", "1", FIXED, (-1.0, 0.5, False)),
    ("rho", "kg/m3", FIXED, (0.0, math.inf, False)),
    ("thickness", "m", FIXED, (0.0, math.inf, False)),
    ("beta", "s", FIXED, (0.0, 1.0, True)),
    ("k_translation", "N/m", FIXED, (0.0, math.inf, False)),
    ("k_rotation", "N.m/rad", FIXED, (0.0, math.inf, False)),
    ("max_substep", "s", TUNABLE, (0.0, math.inf, False)),
    ("newton_tol", "1", TUNABLE, (0.0, 1.0e-2, False)),
)


def read_build_file(resources: str | None) -> dict:
    path = Path(resources or ".") / BUILD_FILE
    return json.loads(path.read_text())


class ShellStructureFmu(fmi_common.FmuStateMixin, Fmi2Slave):
    """Corotational shell plate; all heavy set-up happens in exit_initialization_mode."""

    KIND = KIND

    description = "Corotational shell FE model of the delta-wing plate (aefmu)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=5.0e-4)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = KIND
        build = read_build_file(self.resources)
        self._mesh_args = build["mesh"]
        nodes = np.asarray(build["nodes"], dtype=float)          # (n_nodes, 3) m
        self._nodes = nodes
        self._tip = int(build["tip_node"])
        n = len(nodes)
        self._n_nodes = n
        defaults = build["defaults"]

        self.ports = fmi_common.PortTable(self)
        for name, unit, variability, _ in PHYSICS_PARAMETERS:
            self.ports.scalar(name, P, variability, start=float(defaults[name]), unit=unit)
        fmi_common.register_string_parameter(self, "theory", THEORIES, defaults["theory"])
        fmi_common.register_string_parameter(self, "root_bc", ROOT_BCS, defaults["root_bc"])
        self.ports.array("x0", n, CP, FIXED, nodes[:, 0], unit="m",
                         description="undeformed node x coordinate")
        self.ports.array("y0", n, CP, FIXED, nodes[:, 1], unit="m",
                         description="undeformed node y coordinate")
        fmi_common.register_integer(self, "n_nodes", CP, FIXED, lambda: self._n_nodes,
                                    "number of structural nodes N")
        self.ports.array("p", n, IN, CONT, 0.0, unit="Pa",
                         description="pressure lower minus upper, along the deformed normal")
        for name, unit in (("ux", "m"), ("uy", "m"), ("uz", "m"), ("vz", "m/s")):
            self.ports.array(name, n, OUT, CONT, 0.0, unit=unit)
        for name, unit in (("tip_ux", "m"), ("tip_uy", "m"), ("tip_uz", "m"),
                           ("tip_vz", "m/s"), ("tip_az", "m/s2")):
            self.ports.scalar(name, OUT, CONT, 0.0, unit=unit)
        self._newton_iterations = 0
        fmi_common.register_integer(self, "newton_iterations", OUT,
                                    Fmi2Variability.discrete,
                                    lambda: self._newton_iterations,
                                    "Newton iterations of the last communication step")
        self.ports.finalize(len(self.vars))

        self._model = None
        self._state = None

    # FMI model description ------------------------------------------------------------
    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        return fmi_common.complete_model_structure(root, self.ports, self._build_guid())

    def _build_guid(self) -> str:
        build = read_build_file(self.resources)
        return str(build.get("guid", self.guid))

    # FMI variable access (vectorised) ---------------------------------------------------
    def get_real(self, vrs):
        return self.ports.get_real(vrs)

    def set_real(self, vrs, values):
        self.ports.set_real(vrs, values)

    # initialization ---------------------------------------------------------------------
    def _parameter_errors(self) -> list[str]:
        errors = []
        for name, _, _, (lo, hi, closed) in PHYSICS_PARAMETERS:
            message = fmi_common.finite_in_range(name, self.ports.get(name), lo, hi, closed)
            if message:
                errors.append(message)
        if self.theory not in THEORIES:
            errors.append(f"theory = {self.theory!r}: must be one of {', '.join(THEORIES)}")
        if self.root_bc not in ROOT_BCS:
            errors.append(f"root_bc = {self.root_bc!r}: must be one of {', '.join(ROOT_BCS)}")
        return errors

    def exit_initialization_mode(self):
        errors = self._parameter_errors()
        if errors:
            message = "shell_structure: invalid parameter(s): " + "; ".join(errors)
            self.log(message, Fmi2Status.error)
            raise fmi_common.PortError(message)
        get = self.ports.get
        mesh, model = delta_wing_model(
            **self._mesh_args, thickness=get("thickness"), E=get("E"), nu=get("nu"),
            rho=get("rho"), theory=self.theory, beta=get("beta"), root_bc=self.root_bc,
            k_translation=get("k_translation"), k_rotation=get("k_rotation"))
        if np.shape(mesh.nodes) != self._nodes.shape or not np.array_equal(
                np.asarray(mesh.nodes, float), self._nodes):
            message = ("shell_structure: the core's mesh differs from the node set this "
                       "FMU was built with (rebuild the FMU)")
            self.log(message, Fmi2Status.error)
            raise fmi_common.PortError(message)
        self._model = model
        self._state = model.initial_state()
        self._write_outputs(self._state)
        self.ports.initialized = True

    # time stepping ----------------------------------------------------------------------
    def do_step(self, current_time, step_size):
        if self._model is None:
            self.log("shell_structure: do_step before exitInitializationMode",
                     Fmi2Status.error)
            return False
        start_state, start_values = self._state, self.ports.values.copy()
        start_iterations = self._newton_iterations
        try:
            if not (math.isfinite(step_size) and step_size > 0.0):
                raise fmi_common.PortError(f"communication step {step_size!r} must be > 0")
            pressure = self.ports["p"].copy()
            if not np.isfinite(pressure).all():
                raise fmi_common.PortError("pressure input p[k] contains NaN or inf")
            n_sub = max(1, math.ceil(step_size / self.ports.get("max_substep") - 1e-9))
            dt = step_size / n_sub
            tol = self.ports.get("newton_tol")
            state, iterations = self._state, 0
            for _ in range(n_sub):
                state, info = self._model.step(state, pressure, dt, tol=tol)
                iterations += int(info.newton_iterations)
                if not info.converged:
                    raise ShellError(f"Newton did not converge in a substep of {dt:.3g} s")
            self._state = state
            self._newton_iterations = iterations
            self._write_outputs(state)
            return True
        # The FMI boundary: whatever the core raises must become fmi2Discard with the
        # state untouched, never an exception escaping into pythonfmu (that is fmi2Fatal).
        except Exception as err:  # noqa: BLE001
            self._state = start_state
            self.ports.values[:] = start_values
            self._newton_iterations = start_iterations
            detail = "" if isinstance(err, (ShellError, fmi_common.PortError)) else (
                "\n" + traceback.format_exc(limit=6))
            self.log(f"shell_structure: step t = {current_time:.9g} s, h = {step_size:.3g} s "
                     f"discarded, state rolled back: {type(err).__name__}: {err}{detail}",
                     Fmi2Status.discard)
            return False

    def _write_outputs(self, state) -> None:
        u, v, a = state.u, state.v, state.a        # (n, 6) each; rotations in 3:6
        ports, tip = self.ports, self._tip
        ports["ux"][:], ports["uy"][:], ports["uz"][:] = u[:, 0], u[:, 1], u[:, 2]
        ports["vz"][:] = v[:, 2]
        ports["tip_ux"][:], ports["tip_uy"][:], ports["tip_uz"][:] = u[tip, :3]
        ports["tip_vz"][:] = v[tip, 2]
        ports["tip_az"][:] = a[tip, 2]

    # FMU state ----------------------------------------------------------------------------
    def _state_arrays(self) -> dict:
        arrays = {f"core.{key}": value for key, value in state_to_arrays(self._state).items()}
        arrays["fmu.ports"] = self.ports.values
        arrays["fmu.newton_iterations"] = np.array(self._newton_iterations, dtype=np.int64)
        arrays["fmu.initialized"] = np.array(self._model is not None)
        return arrays

    def _core_ready(self) -> bool:
        return self._model is not None

    def _restore_state(self, state) -> None:
        try:
            self._state = state_from_arrays(fmi_common.core_arrays(state), self._n_nodes)
        except ShellError as err:
            raise fmi_common.StateBlobError(f"{KIND}: {err}") from None
        self.ports.values[:] = state["fmu.ports"]
        self._newton_iterations = int(state["fmu.newton_iterations"])
