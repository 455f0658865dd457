"""The wing's linear structure about the static aeroelastic equilibrium, in a modal basis
of the deformed state, and its Newmark step.

Structure, about the equilibrium (u0, p0) of :mod:`master.flutter.equilibrium`, in n_m modes Phi
of the deformed state (mass-normalised eigenvectors of the symmetric part of K_t):

    M q'' + C q' + K q = B dp,
    M = Phi^T M Phi,  K = Phi^T K_t(u0, p0) Phi  (material + geometric + follower-load
    stiffness, unsymmetric),  C = Phi^T beta K_mat Phi,  B = Phi^T F(u0) P,

F(u0) the map from nodal pressure to nodal forces on the deformed surface (corotational;
the initial normal otherwise) and P the panel-to-node pressure transfer. The shell core's
own time integrator, with the pressure held over its ceil(dt / max_substep) substeps,
gives x_(n+1) = Phi_s x_n + Gamma_s f_(n+1) (:func:`integrator_transition`):

- Newmark's average acceleration (the default ``[structure]``, x = (q, q', q'')): the
  trapezoidal rule, which neither damps nor excites, so that any growth or decay is the
  coupling's;
- the generalized alpha (``rho_infinity < 1``) and Newmark with amplitude decay
  (``amplitude_decay > 0``), x = (q, q', q'', a_hat) with the pseudo-acceleration a_hat of
  the core's Arnold & Bruls form: the same numerical damping of the resolved modes as the
  time domain (for a 16 Hz mode at 5e-4 s a damping ratio of order (omega dt)^3, 1e-8, for
  rho_infinity = 0.9; about gamma omega dt / 2, 1e-4, for amplitude_decay = 0.005).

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



def integrator_transition(s: ModalStructure, dt: float, n_sub: int = 1,
                          coefficients: tuple[float, float, float, float] = (0.5, 0.5, 0.25, 0.5)
                          ) -> tuple[np.ndarray, np.ndarray]:
    """(Phi_s, Gamma_s) of one step dt of ``n_sub`` substeps of the shell core's integrator
    ``coefficients`` = (alpha_m, alpha_f, beta, gamma)
    (:func:`fmus.shell_structure.time_integration.integrator_coefficients`) with the force
    held: :func:`newmark_transition` (3n) for the average acceleration, else the map of
    x = (q, q', q'', a_hat) (4n, 4n) and (4n, n) of the Arnold & Bruls update

        q1 = q + h q' + h^2 ((1/2 - beta) a_hat + beta a_hat1),
        q1' = q' + h ((1 - gamma) a_hat + gamma a_hat1),
        (1 - alpha_f) q1'' = (1 - alpha_m) a_hat1 + alpha_m a_hat - alpha_f q'',
        M q1'' + C q1' + K q1 = f.
    """
    from fmus.shell_structure.time_integration import is_average_acceleration

    if is_average_acceleration(coefficients):
        return newmark_transition(s, dt, n_sub)
    alpha_m, alpha_f, beta, gamma = coefficients
    n = s.n_modes
    h = dt / n_sub
    eye, zero = np.eye(n), np.zeros((n, n))
    ca = (1.0 - alpha_m) / (1.0 - alpha_f)
    A_inv = np.linalg.inv(ca * s.M + gamma * h * s.C + beta * h * h * s.K)
    # the known part of each end-state quantity per x_n, and its coefficient of a_hat1
    known = {"q": np.hstack([eye, h * eye, zero, (0.5 - beta) * h * h * eye]),
             "v": np.hstack([zero, eye, zero, (1.0 - gamma) * h * eye]),
             "a": np.hstack([zero, zero, -alpha_f / (1.0 - alpha_f) * eye,
                             alpha_m / (1.0 - alpha_f) * eye])}
    lift = {"q": beta * h * h, "v": gamma * h, "a": ca}
    # a_hat1 = A^-1 (f - M a_known - C v_known - K q_known)
    ah_x = -A_inv @ (s.M @ known["a"] + s.C @ known["v"] + s.K @ known["q"])
    phi1 = np.vstack([known[k] + lift[k] * ah_x for k in ("q", "v", "a")] + [ah_x])
    gam1 = np.vstack([lift[k] * A_inv for k in ("q", "v", "a")] + [A_inv])
    phi_s, gam_s = np.eye(4 * n), np.zeros((4 * n, n))
    for _ in range(n_sub):
        phi_s, gam_s = phi1 @ phi_s, phi1 @ gam_s + gam1
    return phi_s, gam_s
