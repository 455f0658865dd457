"""One coupled case: the two FMUs opened, parameterised and initialised as participants.

A case is the wing configuration plus what the experiments vary: the angle of attack,
the root boundary condition and the structural theory. The FMUs come from the build
cache (:mod:`master.fmi.cache`) or from explicit paths. With a ``start`` equilibrium
(the static aeroelastic solution: nodal pressure and u_z), the structure FMU starts at
rest in the static solution under that pressure (``initial_state = "static"``) and the
aero FMU with the steady wake of that shape (``wake_start = "steady"``), so the coupled
run starts in equilibrium.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from master.config import ROOT_BCS, THEORIES, Config
from master.errors import ConfigError, FmuError
from master.fmi.fmu_handle import FmuHandle
from master.fmi.participants import FmuParticipant
from master.inputs import check_alpha

#: the structure's Newton tolerance relative to the coupling tolerance: the structure's
#: answer must be converged well below the changes the coupling test resolves
NEWTON_TOL_FACTOR = 1e-2
STRUCTURE_OUTPUTS = ("uz", "vz", "az", "ux", "uy", "tip_ux", "tip_uy", "tip_uz", "tip_vz",
                     "tip_az")
AERO_OUTPUTS = ("p", "lift", "CL")


@dataclass(frozen=True)
class Case:
    """What a coupled experiment varies (the rest is the wing configuration)."""

    alpha_deg: float = 0.0
    bc: str = "fixed"
    theory: str = "corotational"

    def __post_init__(self) -> None:
        check_alpha(self.alpha_deg)
        if self.bc not in ROOT_BCS:
            raise ConfigError(f"bc = {self.bc!r}: must be one of {', '.join(ROOT_BCS)}")
        if self.theory not in THEORIES:
            raise ConfigError(f"theory = {self.theory!r}: must be one of "
                              f"{', '.join(THEORIES)}")

    @property
    def label(self) -> str:
        return f"{self.theory}-{self.bc}-a{self.alpha_deg:g}"


@dataclass
class OpenCase:
    """The initialised participants of a case and what the master needs to know."""

    aero: FmuParticipant
    structure: FmuParticipant
    n_nodes: int
    aero_dt: float               # s, the lattice's step: the coupling's base step
    thickness: float             # m, for u_z/h
    rho_air: float               # kg/m^3
    paths: dict

    def close(self) -> None:
        for participant in (self.aero, self.structure):
            participant.close()


def open_case(config: Config, case: Case, U0: float, *, fmus: dict | None = None,
              start: dict | None = None, log_fmi: bool = False,
              newton_tol: float | None = None) -> OpenCase:
    """Instantiate and initialise both FMUs for ``case`` at speed ``U0`` (m/s).

    ``fmus`` maps ``shell_structure``/``vlm_aero`` to FMU files (default: the build cache
    for ``config``, each FMU extracted once beside it: :func:`master.fmi.cache.extracted`). ``start`` with ``p`` and ``uz`` (n_nodes,) starts from that static
    equilibrium; without it both start at rest, undeformed, with an empty-circulation
    wake. Raises :class:`FmuError` naming the file when an FMU cannot be loaded or is not
    the one expected. ``newton_tol`` overrides the configuration's Newton tolerance of
    the structure (the coupling sets it below its own tolerance).
    """
    unzip = {}
    if fmus is None:
        from master.fmi.cache import cached_fmus, extracted
        fmus = cached_fmus(config)
        unzip = {model_id: extracted(path) for model_id, path in fmus.items()}
    paths = {k: Path(v) for k, v in fmus.items()}
    for model_id in ("shell_structure", "vlm_aero"):
        path = paths.get(model_id)
        if path is None or not path.is_file():
            raise FmuError(f"{model_id} FMU {path}: no such file (build it with "
                           f"'aefmu build')")
    structure_handle = aero_handle = None
    try:
        structure_handle = FmuHandle(paths["shell_structure"], "structure",
                                     unzip.get("shell_structure"), log_fmi=log_fmi)
        _expect(structure_handle, "shell_structure")
        aero_handle = FmuHandle(paths["vlm_aero"], "aero", unzip.get("vlm_aero"),
                                log_fmi=log_fmi)
        _expect(aero_handle, "vlm_aero")
        n = int(structure_handle.get("n_nodes"))
        if aero_handle.array_size("p") != n:
            raise FmuError(f"{paths['vlm_aero']}: {aero_handle.array_size('p')} interface "
                           f"nodes, but {paths['shell_structure']} has {n}: build both "
                           f"from the same configuration")
        shell_start: dict = {}
        aero_start: dict = {"U_inf": float(U0)}
        if start is not None:
            shell_start = {"initial_state": "static", "p": np.asarray(start["p"], float)}
            aero_start.update(wake_start="steady", uz=np.asarray(start["uz"], float))
        elif "wake_start" in aero_handle.vr:
            aero_start["wake_start"] = "empty"
        shell_parameters = {"theory": case.theory, "root_bc": case.bc}
        if newton_tol is not None:
            shell_parameters["newton_tol"] = float(newton_tol)
        structure_handle.initialize(parameters=shell_parameters, start_values=shell_start)
        aero_handle.initialize(parameters={"alpha_deg": float(case.alpha_deg)},
                               start_values=aero_start)
        structure = FmuParticipant(structure_handle, STRUCTURE_OUTPUTS)
        aero = FmuParticipant(aero_handle, AERO_OUTPUTS)
        return OpenCase(aero=aero, structure=structure, n_nodes=n,
                        aero_dt=float(aero_handle.get("aero_dt")),
                        thickness=float(structure_handle.get("thickness")),
                        rho_air=float(aero_handle.get("rho_air")), paths=paths)
    except BaseException:
        for handle in (aero_handle, structure_handle):
            if handle is not None:
                handle.free()
        raise


def _expect(handle: FmuHandle, model_id: str) -> None:
    found = handle.model_description.coSimulation.modelIdentifier
    if found != model_id:
        raise FmuError(f"{handle.path}: model identifier {found!r}, expected {model_id!r} "
                       f"(wrong FMU for this role)")
