"""FMI 2.0 co-simulation adapter of the shell core (model identifier ``shell_structure``).

Built by ``master.fmi.build`` with pythonfmu. Inside the FMU this file is
``resources/aefmu_shell_<tag>_slave.py``, the core package
``resources/aefmu_shell_<tag>_core`` and the FMI helpers package ``fmus/fmi_common``
``resources/aefmu_shell_<tag>_fmi`` (unique names, ``<tag>`` a hash of the code:
pythonfmu imports by file name and caches modules per interpreter). The build also writes
``resources/aefmu_shell_build.json``: the mesh definition, the node coordinates it gives
and the parameter defaults of the wing configuration.

Variables (the interface contract, docs/architecture.md): parameters ``E nu rho thickness beta k_translation
k_rotation rho_infinity amplitude_decay`` (fixed), ``max_substep newton_tol`` (tunable), strings ``theory root_bc
initial_state``, integer ``blas_threads``; calculated parameters ``x0[k] y0[k] n_nodes``;
input ``p[k]``; outputs ``ux[k] uy[k] uz[k] vz[k] az[k] tip_ux tip_uy tip_uz tip_vz
tip_az newton_iterations``. Every variable has a description in modelDescription.xml;
the ranges of the Real parameters are those of ``parameters.py`` of the core (their one
home).

``initial_state``: ``rest`` (default) starts undeformed and at rest; ``static`` solves,
in fmi2ExitInitializationMode, the nonlinear static equilibrium under the pressure
``p[k]`` set before it (the start values of the inputs) and starts at rest there, with
zero acceleration (a master uses this to start a speed ramp from the static aeroelastic
equilibrium). ``blas_threads`` (default 1) limits the BLAS threads of the set-up and of
every step (threadpoolctl; the host's setting is restored after each call).

Time stepping (the core's ``stepping.py``): a communication step h is split into
``ceil(h / max_substep)`` equal Newmark steps; the pressure input is held constant over the
communication step. ``newton_iterations`` is the total over the substeps of the last
communication step. A retry from the same state (after fmi2SetFMUstate) is warm-started
from the previous attempt, or repeats it bitwise for identical inputs.

Bad input never raises into pythonfmu (which would return fmi2Fatal and make libcosim
abort, see ``fmi_common.reporting``): a parameter value outside its range is refused at
set time with an error message naming the variable, the value and the range (sent to the
host's logger whatever its debug-logging setting); an instance whose set-up failed, or on
which a fixed parameter was set after initialization, returns fmi2Discard from every step
with the reason. A failed step (Newton divergence, non-finite input or output) is fmi2Discard
with the state rolled back.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability

if __package__:                       # imported from the project (fmus.shell_structure)
    from .. import fmi_common
    from . import ROOT_BCS, THEORIES, delta_wing_model, state_from_arrays, state_to_arrays
    from .errors import ShellError
    from .parameters import PARAMETERS, parameter_error
    from .guard import StateGuard
    from .stepping import Stepper
else:                                 # inside the FMU, imported by file name
    import importlib
    _prefix = __name__[:-len("slave")]          # aefmu_shell_<code tag>_ (see master.fmi.build)
    _core = importlib.import_module(_prefix + "core")
    delta_wing_model = _core.delta_wing_model
    state_from_arrays, state_to_arrays = _core.state_from_arrays, _core.state_to_arrays
    THEORIES, ROOT_BCS = _core.THEORIES, _core.ROOT_BCS
    Stepper = importlib.import_module(_prefix + "core.stepping").Stepper
    StateGuard = importlib.import_module(_prefix + "core.guard").StateGuard
    ShellError = importlib.import_module(_prefix + "core.errors").ShellError
    _parameters = importlib.import_module(_prefix + "core.parameters")
    PARAMETERS, parameter_error = _parameters.PARAMETERS, _parameters.parameter_error
    fmi_common = importlib.import_module(_prefix + "fmi")

KIND = "shell_structure"
BUILD_FILE = "aefmu_shell_build.json"

P, CP = Fmi2Causality.parameter, Fmi2Causality.calculatedParameter
IN, OUT = Fmi2Causality.input, Fmi2Causality.output
FIXED, TUNABLE = Fmi2Variability.fixed, Fmi2Variability.tunable
CONT = Fmi2Variability.continuous

#: the Real parameters (ranges, units, descriptions in parameters.py) and their variability
PHYSICS_PARAMETERS = (("E", FIXED), ("nu", FIXED), ("rho", FIXED), ("thickness", FIXED),
                      ("beta", FIXED), ("k_translation", FIXED), ("k_rotation", FIXED),
                      ("max_substep", TUNABLE), ("newton_tol", TUNABLE))
#: Real parameters added since the contract, registered after every other variable so that
#: the value references of those stay what they were
LATER_PARAMETERS = (("rho_infinity", FIXED), ("amplitude_decay", FIXED),
                    ("guard_rotation_step", FIXED), ("guard_inplane_ratio", FIXED))
INITIAL_STATES = ("rest", "static")
#: the guard's margins of the last communication step (guard.py): each measure over its
#: bound, the largest of the step's time steps; registered after LATER_PARAMETERS
GUARD_OUTPUTS = (("guard_rotation_margin", "largest rotation of a node in one time step "
                  "over guard_rotation_step (1: the step would be refused)"),
                 ("guard_inplane_margin", "largest in-plane speed of a node over "
                  "guard_inplane_ratio times the plate's out-of-plane speed (1: refused)"))

OUTPUT_ARRAYS = (("ux", "m", "nodal displacement in x"),
                 ("uy", "m", "nodal displacement in y"),
                 ("uz", "m", "nodal displacement in z (normal to the undeformed plate)"),
                 ("vz", "m/s", "nodal velocity in z"),
                 ("az", "m/s2", "nodal acceleration in z (Newmark acceleration)"))
TIP_OUTPUTS = (("tip_ux", "m", "displacement in x of the tip node"),
               ("tip_uy", "m", "displacement in y of the tip node"),
               ("tip_uz", "m", "displacement in z of the tip node"),
               ("tip_vz", "m/s", "velocity in z of the tip node"),
               ("tip_az", "m/s2", "acceleration in z of the tip node"))


def read_build_file(resources: str | None) -> dict:
    path = Path(resources or ".") / BUILD_FILE
    return json.loads(path.read_text())


def _checker(name: str):
    return lambda value: parameter_error(name, value)


class ShellStructureFmu(fmi_common.StepGuardMixin, fmi_common.ReportingMixin,
                        fmi_common.FmuStateMixin, Fmi2Slave):
    """Corotational shell plate; all heavy set-up happens in exit_initialization_mode."""

    KIND = KIND
    #: a state saved before generalized-alpha has no pseudo-acceleration: the core takes
    #: a_hat = a, exact for Newmark's average acceleration, the only integrator then
    OPTIONAL_STATE_KEYS = frozenset({"core.a_hat"})

    description = "Corotational shell FE model of the delta-wing plate (aefmu)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=5.0e-4)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._init_reporting(kwargs)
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
        self._register_parameters(PHYSICS_PARAMETERS, defaults)
        fmi_common.register_string_parameter(self, "theory", THEORIES, defaults["theory"],
                                             "structural theory")
        fmi_common.register_string_parameter(
            self, "root_bc", ROOT_BCS, defaults["root_bc"],
            "root condition: clamped, or clamped out of plane on in-plane springs")
        fmi_common.register_string_parameter(
            self, "initial_state", INITIAL_STATES, defaults.get("initial_state", "rest"),
            "start at rest undeformed, or at rest in the static equilibrium under the "
            "start values of p[k]")
        fmi_common.register_integer_parameter(self, "blas_threads", *fmi_common.BLAS_THREADS_RANGE,
                                              int(defaults.get("blas_threads", 1)),
                                              fmi_common.BLAS_THREADS_DESCRIPTION)
        self.ports.array("x0", n, CP, FIXED, nodes[:, 0], unit="m",
                         description="undeformed node x coordinate")
        self.ports.array("y0", n, CP, FIXED, nodes[:, 1], unit="m",
                         description="undeformed node y coordinate")
        fmi_common.register_integer(self, "n_nodes", CP, FIXED, lambda: self._n_nodes,
                                    "number of structural nodes N")
        self.ports.array("p", n, IN, CONT, 0.0, unit="Pa",
                         description="pressure lower minus upper, along the deformed normal")
        for name, unit, meaning in OUTPUT_ARRAYS:
            self.ports.array(name, n, OUT, CONT, 0.0, unit=unit, description=meaning)
        for name, unit, meaning in TIP_OUTPUTS:
            self.ports.scalar(name, OUT, CONT, 0.0, unit=unit, description=meaning)
        self._newton_iterations = 0
        fmi_common.register_integer(self, "newton_iterations", OUT,
                                    Fmi2Variability.discrete,
                                    lambda: self._newton_iterations,
                                    "Newton iterations of the last communication step")
        self._register_parameters(LATER_PARAMETERS, defaults)
        for name, meaning in GUARD_OUTPUTS:
            self.ports.scalar(name, OUT, Fmi2Variability.discrete, 0.0, unit="1",
                              description=meaning)
        fmi_common.register_integer(self, "refactorizations", OUT, Fmi2Variability.discrete,
                                    lambda: self._stepper.refactorizations
                                    if self._stepper is not None else 0,
                                    "iteration matrices factorised in the last communication "
                                    "step taken (a diagnostic of cost, not part of the state)")
        self.ports.finalize(len(self.vars))

        self._model = None
        self._state = None
        # the substeps of a communication step and the last attempt of one: a retry from
        # the same state after fmi2SetFMUstate starts Newton from it (warm start), or
        # returns it outright for identical inputs (bitwise repeat). Deliberately not part
        # of the FMU state: it only speeds up a retry (see the core's stepping.py).
        self._stepper = None
        self._blas = None

    def _register_parameters(self, parameters, defaults) -> None:
        for name, variability in parameters:
            lo, hi, lo_closed, hi_closed, unit, meaning = PARAMETERS[name]
            bounds = (f"{'[' if lo_closed else '('}{lo:g}, {hi:g}{']' if hi_closed else ')'}")
            self.ports.scalar(name, P, variability, start=float(defaults[name]), unit=unit,
                              description=f"{meaning}, in {bounds}", check=_checker(name))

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
    SETUP_ERRORS = (ShellError, fmi_common.PortError)

    def _clear_core(self) -> None:
        self._model = self._state = self._stepper = None

    def _set_up(self) -> None:
        get = self.ports.get
        mesh, model = delta_wing_model(
            **self._mesh_args, thickness=get("thickness"), E=get("E"), nu=get("nu"),
            rho=get("rho"), theory=self.theory, beta=get("beta"), root_bc=self.root_bc,
            k_translation=get("k_translation"), k_rotation=get("k_rotation"),
            rho_infinity=get("rho_infinity"), amplitude_decay=get("amplitude_decay"))
        if np.shape(mesh.nodes) != self._nodes.shape or not np.array_equal(
                np.asarray(mesh.nodes, float), self._nodes):
            raise ShellError("the core's mesh differs from the node set this FMU was built "
                             "with (rebuild the FMU)")
        state = model.initial_state()
        if self.initial_state == "static":
            pressure = self.ports["p"].copy()
            if not np.isfinite(pressure).all():
                raise ShellError("initial_state = 'static': the start values of p[k] "
                                 "contain NaN or inf")
            u = model.static(pressure=pressure)
            state = model.initial_state(u0=u)
            # at rest in equilibrium with the held pressure: zero acceleration
            state = dataclasses.replace(state, a=np.zeros_like(state.a))
            self.report(f"initial_state = 'static': static equilibrium under the start "
                        f"pressure, tip uz = {u[self._tip, 2]:.6g} m")
        self._model, self._state = model, state
        guard = StateGuard(np.asarray(mesh.nodes, float), self.theory == "corotational",
                           rotation_step=get("guard_rotation_step"),
                           inplane_ratio=get("guard_inplane_ratio"))
        self._stepper = Stepper(model, state_to_arrays, guard)
        self._write_outputs(state)

    # time stepping (the guard: fmi_common.StepGuardMixin.do_step) -----------------------
    STEP_ERRORS = (ShellError, fmi_common.PortError)

    def _core_snapshot(self):
        return self._state, self._newton_iterations

    def _core_rollback(self, snapshot) -> None:
        self._state, self._newton_iterations = snapshot

    def _advance(self, step_size: float) -> None:
        pressure = self.ports["p"].copy()
        if not np.isfinite(pressure).all():
            bad = int(np.flatnonzero(~np.isfinite(pressure))[0])
            raise fmi_common.PortError(f"pressure input p[{bad + 1}] = "
                                       f"{pressure[bad]!r}: must be finite")
        with self._blas:
            state, iterations = self._stepper.advance(
                self._state, pressure, step_size, self.ports.get("max_substep"),
                self.ports.get("newton_tol"))
        self._state = state
        self._newton_iterations = iterations
        self._write_outputs(state)
        for (name, _), margin in zip(GUARD_OUTPUTS, self._stepper.margins):
            self.ports[name][:] = margin

    def _write_outputs(self, state) -> None:
        u, v, a = state.u, state.v, state.a        # (n, 6) each; rotations in 3:6
        ports, tip = self.ports, self._tip
        ports["ux"][:], ports["uy"][:], ports["uz"][:] = u[:, 0], u[:, 1], u[:, 2]
        ports["vz"][:] = v[:, 2]
        ports["az"][:] = a[:, 2]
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
