"""VTU snapshots of a running coupled case (``--vtu``): the deformed structure, and the
vortex lattice with its wake, for ParaView (collections ``structure.pvd``, ``aero.pvd``).

The structure's deformed shape comes from the shell FMU's outputs (u_x, u_y, u_z, v_z
and the pressure it was given). The lattice's circulation and wake come from the aero
FMU's serialized state (our own FMU's documented state format: ``core.gamma``,
``core.gamma_prev``, ``core.wake_gamma``, ``core.wake_edges``); the panel pressure is
recomputed from them by the lattice's own Bernoulli formula. The geometry (shell
elements, lattice rings) is built once from the configuration.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from master.config import Config
from master.experiments.vtu import PvdSeries, wake_grid, write_aero_vtu, write_structure_vtu

log = logging.getLogger(__name__)


class Snapshots:
    """Writes a snapshot pair every ``interval`` seconds of simulated time."""

    def __init__(self, out: Path, config: Config, interval: float, n_nodes: int) -> None:
        from fmus.vlm_aero.lattice import build_lattice, delta_wing_corners
        from master.models import shell_mesh

        mesh = shell_mesh(config)
        if len(mesh.nodes) != n_nodes:
            raise ValueError(f"the configuration's mesh has {len(mesh.nodes)} nodes, the "
                             f"shell FMU {n_nodes}: snapshots need the FMU's own config")
        self.nodes = np.asarray(mesh.nodes, float)
        self.elements = np.asarray(mesh.elements, int)
        w, a = config.wing, config.aero
        self.lattice = build_lattice(delta_wing_corners(w.root_chord, w.span, a.n_chord,
                                                        a.n_span), symmetric=True)
        self.rho = a.rho_air
        self.interval = float(interval)
        self.structure = PvdSeries(out, "structure")
        self.aero = PvdSeries(out, "aero")
        last = self.structure.entries[-1][0] if self.structure.entries else None
        self.next_time = 0.0 if last is None else last + self.interval

    def resume_at(self, t: float) -> None:
        """Forget snapshots after ``t`` (a resumed run writes them again)."""
        self.structure.drop_after(t)
        self.aero.drop_after(t)
        last = self.structure.entries[-1][0] if self.structure.entries else None
        self.next_time = 0.0 if last is None else last + self.interval

    def maybe_write(self, t: float, structure, aero, U: float, h: float) -> None:
        if t < self.next_time - 1e-12:
            return
        self.next_time = t + self.interval
        u = np.stack([structure.get("ux"), structure.get("uy"), structure.get("uz")], axis=1)
        path = write_structure_vtu(self.structure.next_path(), self.nodes, self.elements, u,
                                   vz=structure.get("vz"), p=aero.get("p"))
        self.structure.add(t, path)
        token = aero.save()
        try:
            blob = aero.serialize(token)
        finally:
            aero.free(token)
        from fmus.fmi_common import state_from_bytes
        from fmus.vlm_aero.loads import pressure_jump

        state = state_from_bytes(blob, "vlm_aero")
        gamma, gamma_prev = state["core.gamma"], state["core.gamma_prev"]
        dp = pressure_jump(self.lattice, gamma, (gamma - gamma_prev) / h, U, self.rho)
        edges, wake_gamma = state["core.wake_edges"], state["core.wake_gamma"]
        wake = None
        if len(wake_gamma):
            wake = wake_grid(self.lattice.shedding_line, edges)
        path = write_aero_vtu(self.aero.next_path(), self.lattice.ring_corners, gamma, dp,
                              wake_corners=wake,
                              wake_circulation=wake_gamma if wake is not None else None)
        self.aero.add(t, path)
