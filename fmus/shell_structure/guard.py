"""A guard on the whole structural state: a time step whose result runs away is refused.

A coupling looks at the interface only (u_z, v_z, the pressure), so a structure can blow
up away from it unseen: in the reduced-mesh alpha = 4 deg case at 28.5 m/s, with the
average acceleration, the apex node's last accepted state was turned by 160 deg and spun
at 1.5e6 rad/s, its neighbour moved in plane at 470 m/s, while the interface fields still
converged. :class:`StateGuard` checks every time step of the core against two bounds and
raises :class:`RunawayError` naming the node, the dof, the value and the bound; the FMU
turns that into fmi2Discard, and the master halves the step.

- **Rotation increment per time step** (``guard_rotation_step``, rad): the largest
  rotation of a node from the step's start to its end (the finite rotation for the
  corotational theory, the small-rotation increment otherwise). Default 0.1 rad. The
  largest LCO measured (the paper's wing at alpha = 4 deg, ``fixed``, 32 m/s, tip peaks of
  80 h) turns a node by at most 0.056 rad in a 5e-4 s step
  (``benchmarks/guard_margins.py --U 32``), a runaway by radians. A genuine motion that
  exceeds the bound is refused once and passes at the halved step (its rotation per step
  halves); a runaway does not.
- **In-plane speed** (``guard_inplane_ratio``): the largest in-plane speed of a node
  against the largest out-of-plane speed of the plate, max(|v_z|, 0.1 m/s). A plate in
  bending moves in its plane by the foreshortening of its deflection; in the same LCO the
  ratio reaches 0.78, and the bound is 10 (the runaway above: 470 m/s in plane). The floor
  0.1 m/s keeps a plate nearly at rest (a start, a small disturbance) from a bound of zero.

Both are the shell FMU's parameters, validated by :mod:`.parameters`. This module is pure
numpy on two :class:`ShellState` and the node coordinates; no FMI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ShellError
from .rotations import rotation_matrix, rotation_vector

#: the out-of-plane speed below which the in-plane bound does not shrink, m/s
INPLANE_SPEED_FLOOR = 0.1

ROTATION_DOFS = ("rx", "ry", "rz")


class RunawayError(ShellError):
    """A time step's result ran away from the physical motion: the step is refused."""


@dataclass(frozen=True)
class StateGuard:
    """The bounds of one model: ``nodes`` (n, 3) m for the messages, ``corotational``
    whether rotations are finite (rotation vectors composed multiplicatively),
    ``rotation_step`` rad and ``inplane_ratio`` the bounds (the FMU's parameters; their
    defaults are the wing configuration's, ``master.config.StructureConfig``)."""

    nodes: np.ndarray
    corotational: bool
    rotation_step: float
    inplane_ratio: float

    def check(self, before, after, dt: float) -> tuple[float, float]:
        """Raise :class:`RunawayError` if the step ``before`` -> ``after`` (ShellState) of
        length dt (s) exceeds a bound; else its margins (rotation, in-plane), each
        measure over its bound (1 is the bound: how near the step came to a refusal)."""
        turn = self.rotation_increments(before.u[:, 3:], after.u[:, 3:])
        size = np.linalg.norm(turn, axis=1)
        k = int(np.argmax(size))
        if not size[k] <= self.rotation_step:          # also NaN
            dof = ROTATION_DOFS[int(np.argmax(np.abs(turn[k])))]
            raise RunawayError(
                f"runaway at t = {after.t:.9g} s: {self._node(k)} turned {size[k]:.3g} rad "
                f"(mostly about {dof}, {turn[k][ROTATION_DOFS.index(dof)]:+.3g} rad) in one "
                f"time step of {dt:.3g} s, beyond the bound guard_rotation_step = "
                f"{self.rotation_step:g} rad")
        rotation_margin = float(size[k] / self.rotation_step)
        v = after.v
        inplane = np.hypot(v[:, 0], v[:, 1])
        k = int(np.argmax(inplane))
        reference = max(float(np.abs(v[:, 2]).max()), INPLANE_SPEED_FLOOR)
        if not inplane[k] <= self.inplane_ratio * reference:
            axis = 0 if abs(v[k, 0]) >= abs(v[k, 1]) else 1
            raise RunawayError(
                f"runaway at t = {after.t:.9g} s: {self._node(k)} moves in plane at "
                f"{inplane[k]:.3g} m/s (dof u{'xy'[axis]}: v = {v[k, axis]:+.3g} m/s), "
                f"beyond guard_inplane_ratio = {self.inplane_ratio:g} times the plate's "
                f"largest out-of-plane speed (at least {INPLANE_SPEED_FLOOR:g} m/s), "
                f"{reference:.3g} m/s")
        return rotation_margin, float(inplane[k] / (self.inplane_ratio * reference))

    def rotation_increments(self, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """(n, 3) rotation vector of each node's rotation over the step (rotations
        ``before``, ``after`` (n, 3) as the theory stores them)."""
        if not self.corotational:
            return after - before
        R0, R1 = rotation_matrix(before), rotation_matrix(after)
        return rotation_vector(R1 @ R0.transpose(0, 2, 1))

    def _node(self, k: int) -> str:
        x, y = self.nodes[k, 0], self.nodes[k, 1]
        return f"node {k} at (x, y) = ({x:.4g}, {y:.4g}) m"
