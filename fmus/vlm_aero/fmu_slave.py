"""FMI 2.0 co-simulation adapter of the vortex-lattice core (model identifier ``vlm_aero``).

Built by ``master.fmi.build`` with pythonfmu. Inside the FMU this file is
``resources/aefmu_vlm_<tag>_slave.py``, the core package ``resources/aefmu_vlm_<tag>_core``
and the FMI helpers package ``fmus/fmi_common`` ``resources/aefmu_vlm_<tag>_fmi`` (unique
names, ``<tag>`` a hash of the code: pythonfmu imports by file name and caches modules per
interpreter).
``resources/aefmu_vlm_build.json`` holds the wing, the lattice size, the aerodynamic time
step and the interface node cloud fixed at build time (the shell mesh nodes by default,
or any x, y cloud from a CSV).

Variables (the interface contract, docs/architecture.md): parameters ``rho_air alpha_deg wake_chords`` (fixed,
ranges from the core's ``parameters.py``), string ``wake_start``, integer
``blas_threads``; inputs ``U_inf uz[k] vz[k]``; outputs ``p[k] lift CL`` and the force
balance of the pressure transfer of the last step, ``lift_lattice`` (lift integrated on
the lattice), ``lift_nodes`` (on the structure's nodal areas, after the transfer) and
the relative errors ``lift_transfer_error pitching_transfer_error
rolling_transfer_error`` (|nodes - lattice| / |lattice|, the denominator floored at 1e-12
of the dynamic-pressure scale so the value is always finite). As extensions, the
calculated parameters ``x0[k] y0[k] n_nodes`` give the interface nodes and ``aero_dt``
the step. Every variable has a description in modelDescription.xml.

Start (``wake_start``): ``steady`` (default) starts from the converged steady solution
of the discrete unsteady system at the start values of ``U_inf`` and ``alpha_deg`` and
the slope of the start values of ``uz[k]`` (wake rows carrying the steady circulation;
the outputs at t = 0 are the steady loads), so that a run with constant inputs stays
steady. ``empty`` is the impulsive start: a full-length wake of zero circulation (the
starting vortex appears in the first step). ``U_inf`` starts at 25 m/s (in the paper's
speed range) unless the build file gives a positive default; with U_inf <= 0 at the end
of initialization the wake starts empty and stepping needs U_inf > 0.

Wake size: a wake of ``wake_chords`` root chords shed at ``U_inf * aero_dt`` per step
has ``ceil(wake_chords * c / (U_inf * aero_dt))`` rows; a speed that implies more rows
than the core's :data:`MAX_WAKE_ROWS` is refused with a message naming U_inf, aero_dt,
wake_chords, the implied rows and the lowest acceptable speed: at initialization (the
set-up fails) and at any step (fmi2Discard).

Time stepping: the lattice advances in steps of ``aero_dt``. A communication step that
is a multiple of it (to 1e-9 relative) is taken as that many steps of exactly
``aero_dt``; any other communication step h is taken in ``ceil(h / aero_dt)`` equal
sub-steps, at the same cost per sub-step (the wake's influence is tabulated per row
edge, so no spacing of the rows is more expensive than another). Inputs are held constant over the communication step (``canInterpolateInputs``
is false) and apply at the end of every sub-step, the core's convention. A step whose
outputs would not be finite is discarded. ``blas_threads`` (default 1) limits the BLAS
threads of the set-up and of every step (threadpoolctl).

Bad input never raises into pythonfmu (fmi2Fatal, and an abort of libcosim): see
``fmi_common.reporting`` and the shell adapter's docstring.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability

if __package__:                       # imported from the project (fmus.vlm_aero)
    from . import VortexLattice
    from . import vortex_lattice as _vl_module
    from .. import fmi_common
    from .errors import VlmError
    from .parameters import PARAMETERS, parameter_error
    from .transfer import Interface
else:                                 # inside the FMU, imported by file name
    import importlib
    _prefix = __name__[:-len("slave")]          # aefmu_vlm_<code tag>_ (see master.fmi.build)
    VortexLattice = importlib.import_module(_prefix + "core").VortexLattice
    _vl_module = importlib.import_module(_prefix + "core.vortex_lattice")
    VlmError = importlib.import_module(_prefix + "core.errors").VlmError
    Interface = importlib.import_module(_prefix + "core.transfer").Interface
    _parameters = importlib.import_module(_prefix + "core.parameters")
    PARAMETERS, parameter_error = _parameters.PARAMETERS, _parameters.parameter_error
    fmi_common = importlib.import_module(_prefix + "fmi")

KIND = "vlm_aero"
BUILD_FILE = "aefmu_vlm_build.json"

P, CP = Fmi2Causality.parameter, Fmi2Causality.calculatedParameter
IN, OUT = Fmi2Causality.input, Fmi2Causality.output
FIXED, CONT = Fmi2Variability.fixed, Fmi2Variability.continuous

REAL_PARAMETERS = ("rho_air", "alpha_deg", "wake_chords")
WAKE_STARTS = ("steady", "empty")
DEFAULT_U_INF = 25.0            # m/s, used when the build file has no positive default
#: wake rows allowed: the core's bound where it defines one
MAX_WAKE_ROWS = int(getattr(_vl_module, "MAX_WAKE_ROWS", 10_000))

BALANCE_OUTPUTS = (
    ("lift_lattice", "N", "lift of the last step's pressure integrated on the lattice "
                          "panels (the aero side of the transfer)"),
    ("lift_nodes", "N", "lift of the transferred nodal pressure p[k] on the structure's "
                        "nodal areas"),
    ("lift_transfer_error", "1", "relative lift error of the pressure transfer, "
                                 "|lift_nodes - lift_lattice| / |lift_lattice|"),
    ("pitching_transfer_error", "1", "relative pitching-moment error of the pressure "
                                     "transfer (moments about the apex)"),
    ("rolling_transfer_error", "1", "relative rolling-moment error of the pressure "
                                    "transfer (moments about the root)"),
)


def read_build_file(resources: str | None) -> dict:
    return json.loads((Path(resources or ".") / BUILD_FILE).read_text())


def _checker(name: str):
    return lambda value: parameter_error(name, value)


def wake_rows(U: float, dt: float, wake_chords: float, chord: float) -> float:
    """Rows of a wake ``wake_chords * chord`` long shed at ``U * dt`` per step."""
    return math.ceil(wake_chords * chord / (U * dt)) if U * dt > 0 else math.inf


class VlmAeroFmu(fmi_common.StepGuardMixin, fmi_common.ReportingMixin,
                 fmi_common.FmuStateMixin, Fmi2Slave):
    """Unsteady vortex lattice of the delta wing on a fixed interface node cloud."""

    KIND = KIND

    description = "Unsteady vortex-lattice aerodynamics of the delta wing (aefmu)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=5.0e-4)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._init_reporting(kwargs)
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
        u_default = float(defaults.get("U_inf") or 0.0)
        if not (math.isfinite(u_default) and u_default > 0.0):
            u_default = DEFAULT_U_INF

        self.ports = fmi_common.PortTable(self)
        for name in REAL_PARAMETERS:
            lo, hi, lo_closed, hi_closed, unit, meaning = PARAMETERS[name]
            bounds = (f"{'[' if lo_closed else '('}{lo:g}, {hi:g}{']' if hi_closed else ')'}")
            self.ports.scalar(name, P, FIXED, start=float(defaults[name]), unit=unit,
                              description=f"{meaning}, in {bounds}", check=_checker(name))
        fmi_common.register_string_parameter(
            self, "wake_start", WAKE_STARTS, defaults.get("wake_start", "steady"),
            "initial wake: the steady wake at the start values of U_inf, alpha_deg and "
            "uz[k], or an impulsive start from a zero-circulation wake")
        fmi_common.register_integer_parameter(self, "blas_threads", *fmi_common.BLAS_THREADS_RANGE,
                                              int(defaults.get("blas_threads", 1)),
                                              fmi_common.BLAS_THREADS_DESCRIPTION)
        self.ports.array("x0", n, CP, FIXED, nodes[:, 0], unit="m",
                         description="interface node x coordinate")
        self.ports.array("y0", n, CP, FIXED, nodes[:, 1], unit="m",
                         description="interface node y coordinate")
        fmi_common.register_integer(self, "n_nodes", CP, FIXED, lambda: self._n_nodes,
                                    "number of interface nodes N")
        self.ports.scalar("aero_dt", CP, FIXED, start=float(self._lattice["dt"]), unit="s",
                          description="time step of the lattice")
        self.ports.scalar("U_inf", IN, CONT, start=u_default, unit="m/s",
                          description="free-stream speed (> 0 to step)")
        self.ports.array("uz", n, IN, CONT, 0.0, unit="m",
                         description="structural displacement normal to the wing")
        self.ports.array("vz", n, IN, CONT, 0.0, unit="m/s",
                         description="structural velocity normal to the wing")
        self.ports.array("p", n, OUT, CONT, 0.0, unit="Pa",
                         description="pressure lower minus upper at the interface nodes")
        self.ports.scalar("lift", OUT, CONT, 0.0, unit="N",
                          description="lift of the half wing (the lattice's loads)")
        self.ports.scalar("CL", OUT, CONT, 0.0, unit="1",
                          description="lift coefficient on the half-wing area c*b/2")
        for name, unit, meaning in BALANCE_OUTPUTS:
            self.ports.scalar(name, OUT, CONT, 0.0, unit=unit, description=meaning)
        self.ports.finalize(len(self.vars))

        self._vl = None
        self._interface = None
        self._state = None
        self._blas = None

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
    SETUP_ERRORS = (VlmError, fmi_common.PortError)

    def _clear_core(self) -> None:
        self._vl = self._interface = self._state = None

    def _set_up(self) -> None:
        message = parameter_error("dt", self.ports.get("aero_dt"))
        if message:                          # fixed at build time: the build file is wrong
            raise fmi_common.PortError(f"aero_dt: {message} (rebuild the FMU with a valid "
                                       f"[aero] dt)")
        U = self.ports.get("U_inf")
        if math.isfinite(U) and U > 0.0:
            self._check_wake_size(U, self.ports.get("aero_dt"))
        vl = VortexLattice.delta_wing(
            root_chord=self._wing["root_chord"], span=self._wing["span"],
            n_chord=self._lattice["n_chord"], n_span=self._lattice["n_span"],
            wake_chords=self.ports.get("wake_chords"))
        interface = Interface.for_lattice(vl, self._nodes, elements=self._elements)
        self._balance_weights = self._load_balance_weights(interface)
        dt = self.ports.get("aero_dt")
        if not (math.isfinite(U) and U > 0.0):
            state = vl.initial_state()       # no speed yet: the wake grows from empty
        elif self.wake_start == "empty":
            state = vl.initial_state(U, dt)
        else:
            rho, alpha = self.ports.get("rho_air"), math.radians(self.ports.get("alpha_deg"))
            uz = self.ports["uz"].copy()
            slope = interface.step_inputs(U, rho, alpha, uz, np.zeros_like(uz)).slope
            state = vl.initial_state(U, dt, steady_alpha=alpha, slope=slope)
            steady = vl.steady(alpha, U, rho, slope=slope)
            self._write_outputs(interface, steady.dp, steady.lift, steady.CL, U, rho)
        self._vl, self._interface, self._state = vl, interface, state

    def _check_wake_size(self, U: float, dt: float) -> None:
        """Refuse a speed whose wake, shed every ``dt``, would have more rows than the
        bounds allow."""
        chords = self.ports.get("wake_chords")
        chord = float(self._wing["root_chord"])
        limit = MAX_WAKE_ROWS
        rows = wake_rows(U, dt, chords, chord)
        if rows > limit:
            u_min = chords * chord / (limit * dt)      # m/s
            raise fmi_common.PortError(
                f"U_inf = {U!r} m/s with a step of {dt!r} s (aero_dt = "
                f"{self.ports.get('aero_dt')!r} s) and wake_chords = {chords!r} "
                f"implies {rows:.6g} wake rows (wake_chords * root chord / (U_inf * "
                f"aero_dt)), more than the {limit} allowed: U_inf must be >= {u_min:.4g} "
                f"m/s (or rebuild with a larger [aero] dt or a shorter wake)")

    # time stepping ----------------------------------------------------------------------
    def _substeps(self, step_size: float) -> tuple[int, float]:
        dt = self.ports.get("aero_dt")
        n = max(1, round(step_size / dt))
        if abs(n * dt - step_size) <= 1e-9 * step_size:
            return n, dt
        n = max(1, math.ceil(step_size / dt))
        return n, step_size / n

    STEP_ERRORS = (VlmError, fmi_common.PortError)

    def _core_snapshot(self):
        return self._state

    def _core_rollback(self, snapshot) -> None:
        self._state = snapshot

    def _advance(self, step_size: float) -> None:
        """One communication step (the guard: fmi_common.StepGuardMixin.do_step)."""
        U = self.ports.get("U_inf")
        if not (math.isfinite(U) and U > 0.0):
            raise fmi_common.PortError(f"U_inf = {U!r}: must be finite and > 0 to step")
        n_sub, dt = self._substeps(step_size)
        if n_sub > 1_000_000:
            raise fmi_common.PortError(
                f"communication step {step_size!r} s is {n_sub} aero steps of "
                f"aero_dt = {self.ports.get('aero_dt')!r} s: more than 1e6")
        self._check_wake_size(U, dt)
        rho = self.ports.get("rho_air")
        with self._blas:
            inputs = self._interface.step_inputs(
                U, rho, math.radians(self.ports.get("alpha_deg")),
                self.ports["uz"].copy(), self.ports["vz"].copy())
            state = self._state
            for _ in range(n_sub):
                state, outputs = self._vl.step(state, inputs, dt)
            if not (np.isfinite(outputs.dp).all() and math.isfinite(outputs.lift)):
                raise VlmError("the step produced NaN or inf pressures")
            self._write_outputs(self._interface, outputs.dp, outputs.lift, outputs.CL,
                                U, rho)
        self._state = state

    @staticmethod
    def _load_balance_weights(interface) -> tuple[np.ndarray, np.ndarray]:
        """Rows lift, pitching, rolling moment of :meth:`Interface.load_balance` as
        weights on the panel pressure (3, n_panels) and on the nodal pressure (3, n_nodes):
        the balance of a step is then two small products (a few microseconds, against
        about 0.3 ms for ``load_balance``, which transfers the pressure again)."""
        def weights(area, xy):
            arm = np.asarray(xy, float)[:, :2] - np.asarray(interface.moment_reference)
            return np.stack([area, -area * arm[:, 0], area * arm[:, 1]])
        return (weights(np.asarray(interface.panel_area, float), interface.pressure_xy),
                weights(np.asarray(interface.node_area, float), interface.struct_xy))

    def _write_outputs(self, interface, dp, lift, CL, U, rho) -> None:
        """p[k], lift, CL and the transfer's force balance of the pressure ``dp``."""
        ports = self.ports
        ports["p"][:] = interface.to_struct(dp)
        ports["lift"][:], ports["CL"][:] = lift, CL
        w_aero, w_struct = self._balance_weights
        aero, struct = w_aero @ dp, w_struct @ ports["p"]     # lift, pitching, rolling
        force_scale = 0.5 * rho * U * U * self._vl_area()
        scale = np.array([force_scale, force_scale * float(self._wing["root_chord"]),
                          force_scale * float(self._wing["root_chord"])])
        ports["lift_lattice"][:], ports["lift_nodes"][:] = aero[0], struct[0]
        errors = np.abs(struct - aero) / np.maximum(np.maximum(np.abs(aero), 1e-12 * scale),
                                                    1e-300)
        ports["lift_transfer_error"][:] = errors[0]
        ports["pitching_transfer_error"][:] = errors[1]
        ports["rolling_transfer_error"][:] = errors[2]
        if not np.isfinite(ports.values).all():
            raise VlmError("the step produced NaN or inf outputs")

    def _vl_area(self) -> float:
        return 0.5 * float(self._wing["root_chord"]) * float(self._wing["span"])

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
