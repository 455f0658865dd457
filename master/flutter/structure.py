"""The wing's linear structure about the static aeroelastic equilibrium, in a modal basis
of the deformed state, and its Newmark step.

Structure, about the equilibrium (u0, p0) of :mod:`master.flutter.equilibrium`, in n_m modes Phi
of the deformed state (mass-normalised eigenvectors of the symmetric part of K_t):

    M q'' + C q' + K q = B dp,
    M = Phi^T M Phi,  K = Phi^T K_t(u0, p0) Phi  (material + geometric + follower-load
    stiffness, unsymmetric),  C = Phi^T beta K_mat Phi,  B = Phi^T F(u0) P,

F(u0) the map from nodal pressure to nodal forces on the deformed surface (corotational;
the initial normal otherwise) and P the panel-to-node pressure transfer. The Newmark
average-acceleration step (the shell core's, with the pressure held over its
ceil(dt / max_substep) substeps) gives x_(n+1) = Phi_s x_n + Gamma_s f_(n+1) for
x = (q, q', q''). It is the trapezoidal rule, so it neither damps nor excites: any
growth or decay is the coupling's. With ``[structure] rho_infinity < 1`` the time domain
integrates with the generalized-alpha method instead; this analysis keeps the average
acceleration (and says so in its log), which differs for the resolved modes by a numerical
damping ratio of order (omega dt)^3: 1e-8 at 16 Hz and 5e-4 s for rho_infinity = 0.9,
2e-6 for 0.5 (tests/fmus/shell_structure/test_generalized_alpha.py has the scalar method).

:class:`FlutterError`, the flutter analysis's own failure, lives here, at the bottom of the
package's modules (structure, system, tracking, sweep).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from master.errors import AefmuError
from master.flutter.equilibrium import CorePieces, StaticSolution
from master.flutter.shapes import describe_mode

#: modes above the basis among which the basis at a new speed is matched (MAC) to the last
TRACKING_EXTRA = 4


class FlutterError(AefmuError):
    """The flutter analysis could not follow an eigenvalue branch, or bad input."""


@dataclass(frozen=True)
class ModalStructure:
    """Structure reduced to n_m coordinates, with its coupling to a lattice of n_p panels.

    M, C, K (n_m, n_m); force (n_m, n_p) generalised force per panel dp (N/Pa, i.e. m^2);
    slope (n_p, n_m) collocation dz/dx per coordinate; upwash (n_p, n_m) collocation w
    per coordinate rate. ``frequencies_hz`` (n_m,) and ``shapes`` (n_m, n_nodes, 6) of the
    basis if it is a modal one (None otherwise); ``labels`` names of the coordinates.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    force: np.ndarray
    slope: np.ndarray
    upwash: np.ndarray
    frequencies_hz: np.ndarray | None = None
    shapes: np.ndarray | None = None
    labels: tuple[str, ...] = ()

    @property
    def n_modes(self) -> int:
        return self.M.shape[0]

    def physical(self, q: np.ndarray) -> np.ndarray:
        """A flat physical shape of coordinates q (n_m,) for mode tracking."""
        if self.shapes is None:
            return q
        return np.tensordot(q, self.shapes, axes=(0, 0)).reshape(-1)


SLOPE_SOURCES = ("spline", "rotations")


def pressure_force_matrix(model, u: np.ndarray) -> np.ndarray:
    """F (n_dof, n_nodes): nodal forces per unit nodal pressure at displacement u (the
    pressure load is linear in the pressure)."""
    n = model.n_nodes
    F = np.empty((model.n_dof, n))
    unit = np.zeros(n)
    for k in range(n):
        unit[k] = 1.0
        F[:, k] = model.pressure_forces(u, unit)[0]
        unit[k] = 0.0
    return F


@dataclass(frozen=True)
class DeformedState:
    """The structure about one equilibrium, before the choice of a basis: its lowest modes
    (``frequencies_hz`` (k,), ``shapes`` (k, n_nodes, 6)), the tangent ``K_t`` and the
    damping ``C`` (sparse, free dofs; C None without damping) and ``F`` (n_free, n_nodes),
    the nodal forces per unit nodal pressure."""

    frequencies_hz: np.ndarray
    shapes: np.ndarray
    K_t: sp.spmatrix
    C: sp.spmatrix | None
    F: np.ndarray


def deformed_state(cores: CorePieces, static: StaticSolution, n: int) -> DeformedState:
    """The :class:`DeformedState` about ``static`` with its n lowest modes."""
    model = cores.model
    free = model.assembler.free_ids
    u0, p0 = static.u, static.p
    f_hz, shapes = model.modes(n, u0, p0)
    K_t = model.tangent_matrix(u0, None, p0)
    C = (model.tangent_matrix(u0, None, p0, damping_coef=1.0) - K_t) if model.beta else None
    return DeformedState(f_hz, shapes, K_t, C, pressure_force_matrix(model, u0)[free])


def wing_structure(cores: CorePieces, static: StaticSolution, n_modes: int,
                   reference: np.ndarray | None = None, extra: int = TRACKING_EXTRA,
                   slope_source: str = "spline",
                   deformed: DeformedState | None = None) -> ModalStructure:
    """The wing's :class:`ModalStructure` about the equilibrium ``static``.

    Without ``reference`` the basis is the n_modes lowest modes of the deformed state.
    With ``reference`` (n_modes, n_nodes, 6), the basis at a nearby speed, it is the
    n_modes of the lowest n_modes + ``extra`` that match those best (MAC, one to one): the
    deformed modes near the top of the basis change order with the speed, and a basis
    that swapped one mode for another would break the branches' continuity.

    ``slope_source``: the modes' collocation slope dz/dx from the spline through the nodal
    u_z ("spline", what the FMUs do) or from the nodal rotations, -theta_y interpolated by
    the same spline ("rotations"; a sensitivity variant of the load transfer).
    """
    if slope_source not in SLOPE_SOURCES:
        raise FlutterError(f"slope_source = {slope_source!r}: must be one of "
                           f"{', '.join(SLOPE_SOURCES)}")
    model, iface = cores.model, cores.iface
    free = model.assembler.free_ids
    wanted = n_modes if reference is None else n_modes + extra
    if deformed is None:
        deformed = deformed_state(cores, static, wanted)
    if len(deformed.frequencies_hz) < wanted:
        raise FlutterError(f"the deformed state holds {len(deformed.frequencies_hz)} modes: "
                           f"{wanted} wanted")
    if reference is None:
        f_hz, shapes = deformed.frequencies_hz[:n_modes], deformed.shapes[:n_modes]
    else:
        f_all, all_shapes = deformed.frequencies_hz[:wanted], deformed.shapes[:wanted]
        a = all_shapes.reshape(len(f_all), -1)
        b = reference.reshape(n_modes, -1)
        overlap = (a @ b.T) ** 2 / np.outer((a * a).sum(1), (b * b).sum(1))
        chosen: list[int] = []
        for _ in range(n_modes):
            masked = overlap.copy()
            masked[chosen] = -1.0
            i, j = np.unravel_index(np.argmax(masked), masked.shape)
            chosen.append(int(i))
            overlap[:, j] = -1.0
        keep = np.sort(chosen)
        f_hz, shapes = f_all[keep], all_shapes[keep]
    phi = shapes.reshape(n_modes, -1)[:, free].T                     # (n_free, n_m)
    K = phi.T @ (deformed.K_t @ phi)
    M = phi.T @ (model.mass[free][:, None] * phi)
    C = np.zeros_like(K) if deformed.C is None else phi.T @ (deformed.C @ phi)
    P = sp.csr_matrix(iface.P)
    force = np.asarray((P.T @ (deformed.F.T @ phi)).T)                # (n_m, n_p)
    uz = shapes[:, :, 2].T                                            # (n_nodes, n_m)
    slope = (iface.E_slope @ uz if slope_source == "spline"
             else -(iface.E_value @ shapes[:, :, 4].T))                # theta_y = -w,x
    return ModalStructure(M=M, C=C, K=K, force=force, slope=slope,
                          upwash=iface.E_value @ uz, frequencies_hz=f_hz, shapes=shapes,
                          labels=tuple(describe_mode(s) for s in shapes))


def newmark_transition(s: ModalStructure, dt: float, n_sub: int = 1
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(Phi_s (3n, 3n), Gamma_s (3n, n)): x_(n+1) = Phi_s x_n + Gamma_s f over one step dt
    of ``n_sub`` Newmark (1/4, 1/2) substeps with the force f held, x = (q, q', q'')."""
    n = s.n_modes
    h = dt / n_sub
    eye = np.eye(n)
    A_inv = np.linalg.inv(s.M + 0.5 * h * s.C + 0.25 * h * h * s.K)
    acc = np.hstack([-A_inv @ s.K, -A_inv @ (s.C + h * s.K),
                     -A_inv @ (0.5 * h * s.C + 0.25 * h * h * s.K)])    # a_(n+1) per x_n
    base = np.block([[eye, h * eye, 0.25 * h * h * eye],
                     [0 * eye, eye, 0.5 * h * eye],
                     [0 * eye, 0 * eye, 0 * eye]])
    lift = np.vstack([0.25 * h * h * eye, 0.5 * h * eye, eye])
    phi1 = base + lift @ acc
    gam1 = lift @ A_inv
    phi_s, gam_s = np.eye(3 * n), np.zeros((3 * n, n))
    for _ in range(n_sub):
        phi_s, gam_s = phi1 @ phi_s, phi1 @ gam_s + gam1
    return phi_s, gam_s

