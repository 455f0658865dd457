"""Linearised flutter analysis about the static aeroelastic equilibrium (``aefmu flutter``).

The discrete-time system is the coupled time loop's own, linearised: the vortex lattice's
step (fmus.vlm_aero.vortex_lattice) and the shell's Newmark step, tightly coupled (the
aero step sees the structure at the end of the step, the structure's end-of-step
equilibrium the pressure of that step), at the aero time step dt.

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
2e-6 for 0.5 (tests/test_generalized_alpha.py has the scalar method).

Aero (perturbation of the planar lattice; the model is linear, so it is the same at any
alpha): bound circulation G (n_p) and wake rows W_k (N rows x n_s strips),

    W^(n+1)_0 = G^n_TE,  W^(n+1)_k = W^n_(k-1)                (shift register)
    A_b G^(n+1) = U S q^(n+1) + V q'^(n+1) - A_w W^(n+1)      (eq. 36 / 37)
    dp^(n+1) = rho [U D G^(n+1) + (G^(n+1) - G^n) / dt]       (eq. 38, linear)

with S = E_slope Phi_z (collocation slope per modal coordinate), V = E_value Phi_z and
D the chordwise difference over the panel chord. A_w is the core's wake influence at the
speed's fixed row geometry k U dt.

Eigenvalues: an eigenvector with z^n (z != 0) has W_k = z^-(k+1) G_TE, which removes the
wake exactly and leaves the nonlinear eigenproblem in x (3 n_m):

    T(z) x = [z I - Phi_s - z Gamma_s F(z) E] x = 0,
    F(z) = B rho (U D + (1 - 1/z)/dt) A(z)^-1 [U S, V],
    A(z) = A_b + sum_k z^-(k+1) A_w,k E_TE^T   (a rank-n_s change of A_b, by Woodbury),

solved by the method of successive linear problems (Ruhe 1973) from the in-vacuo
eigenvalues, turning the aero on by homotopy at the first speed and following each branch
in U (eigenvector continuity checked by the MAC of the nodal mode shape). These are the
exact eigenvalues of the discrete system, of size 3 n_m + n_p + N n_s, for the price of
3 n_m. s = ln(z)/dt gives damping ratio and frequency; the flutter speed is where the
largest ln|z| crosses 0, interpolated and then refined by regula falsi in U.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from master.config import ROOT_BCS, THEORIES, Config, load_config
from master.flutter.equilibrium import CorePieces, StaticSolution, static_aeroelastic
from master import inputs as arguments
from master.errors import AefmuError, ConfigError

log = logging.getLogger(__name__)

MAX_ALPHA_DEG = 15.0
#: modes above the basis among which the basis at a new speed is matched (MAC) to the last
TRACKING_EXTRA = 4


class FlutterError(AefmuError):
    """The flutter analysis could not follow an eigenvalue branch, or bad input."""


# -- the linear structure ---------------------------------------------------------------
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
    from master.cli.main import describe_mode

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


# -- the linear lattice -----------------------------------------------------------------
class LatticeOperators:
    """Speed-independent operators of a :class:`VortexLattice`: A_b (LU), D, TE panels."""

    def __init__(self, vl) -> None:
        from fmus.vlm_aero.influence import bound_influence

        self.vl = vl
        lat = vl.lattice
        self.n_p, self.n_s = lat.n_panels, lat.n_span
        self.A_b = bound_influence(lat, vl.core_radius)
        self.lu_b = scipy.linalg.lu_factor(self.A_b)
        self.te = np.arange(self.n_p - self.n_s, self.n_p)
        # D G = (G_ij - G_(i-1)j) / chord_ij, the chordwise difference of loads.py
        rows = np.arange(self.n_s, self.n_p)
        D = sp.identity(self.n_p, format="lil")
        D[rows, rows - self.n_s] = -1.0
        self.D = sp.diags(1.0 / lat.chord) @ D.tocsr()


class AeroelasticSystem:
    """The coupled linear discrete-time system at one speed U (see the module docstring).

    ``structure`` :class:`ModalStructure`; ``ops`` :class:`LatticeOperators`; U m/s;
    rho kg/m^3; dt s; n_sub Newmark substeps per aero step.
    """

    def __init__(self, structure: ModalStructure, ops: LatticeOperators, U: float,
                 rho: float, dt: float, n_sub: int = 1) -> None:
        self.s, self.ops = structure, ops
        self.U, self.rho, self.dt, self.n_sub = float(U), float(rho), float(dt), int(n_sub)
        n, n_s = structure.n_modes, ops.n_s
        self.phi_s, self.gam_s = newmark_transition(structure, dt, n_sub)
        self.E = np.eye(3 * n)[: 2 * n]
        self.failure = ""           # why the last branch continuation was refused
        edges = ops.vl.initial_state(U, dt).wake_edges
        self.n_rows = len(edges) - 1
        self.A_w = np.asarray(ops.vl.wake_matrix(edges))                 # (n_p, N n_s)
        self.R = np.hstack([self.U * structure.slope, structure.upwash])  # (n_p, 2n)
        self.BD = self.rho * self.U * (ops.D.T @ structure.force.T).T    # (n, n_p)
        self.Brho = self.rho / self.dt * structure.force
        # rows of [B_D; B_rho; E_TE^T] A_b^-1 and their products with A_w and R
        te_rows = np.zeros((n_s, ops.n_p))
        te_rows[np.arange(n_s), ops.te] = 1.0
        left = np.vstack([self.BD, self.Brho, te_rows])
        left_inv = scipy.linalg.lu_solve(ops.lu_b, left.T, trans=1).T
        self._n = n
        # (rows n_s, wake rows): the sum over wake rows as one real matrix product per
        # real and imaginary part (a tensordot with the complex weights copies and
        # upcasts the whole array each call)
        self._LW = np.ascontiguousarray((left_inv @ self.A_w).reshape(
            len(left), self.n_rows, n_s).transpose(0, 2, 1)).reshape(-1, self.n_rows)
        self._LR = left_inv @ self.R
        self._k = np.arange(1, self.n_rows + 1)

    # -- frequency domain ----------------------------------------------------------------
    def aero_force(self, z: complex, derivative: bool = False):
        """F(z) (n_m, 2 n_m): generalised aero force of an eigen-motion z^n per (q, q');
        with ``derivative`` also dF/dz."""
        n = self._n
        k = self._k
        w = z ** (-k.astype(float))
        Y = self._wake_sum(w)                                             # (rows, n_s)
        c = 1.0 - 1.0 / z
        cap = np.eye(self.ops.n_s) + Y[2 * n:]
        Z = np.linalg.solve(cap, self._LR[2 * n:])
        YBc = Y[:n] + c * Y[n:2 * n]
        F = self._LR[:n] + c * self._LR[n:2 * n] - YBc @ Z
        if not derivative:
            return F
        dY = self._wake_sum(-k * w / z)
        dc = 1.0 / (z * z)
        dZ = -np.linalg.solve(cap, dY[2 * n:] @ Z)
        dF = (dc * self._LR[n:2 * n] - (dY[:n] + c * dY[n:2 * n] + dc * Y[n:2 * n]) @ Z
              - YBc @ dZ)
        return F, dF

    def _wake_sum(self, w: np.ndarray) -> np.ndarray:
        """sum_k LW[:, k, :] w_k (rows, n_s) for complex weights w (wake rows,)."""
        return (self._LW @ w.real + 1j * (self._LW @ w.imag)).reshape(-1, self.ops.n_s)

    def T(self, z: complex, aero_scale: float = 1.0, derivative: bool = False):
        """The nonlinear eigenproblem matrix T(z) (3 n_m, 3 n_m) (and dT/dz)."""
        eye = np.eye(3 * self._n)
        T = z * eye - self.phi_s
        dT = eye.astype(complex)
        if aero_scale:
            if derivative:
                F, dF = self.aero_force(z, True)
                GF = self.gam_s @ F @ self.E
                dT = dT - aero_scale * (GF + z * (self.gam_s @ dF @ self.E))
            else:
                GF = self.gam_s @ self.aero_force(z) @ self.E
            T = T - (aero_scale * z) * GF
        return (T, dT) if derivative else T

    def solve_eigen(self, z0: complex, aero_scale: float = 1.0, tol: float = 1e-14,
                    max_iterations: int = 40) -> tuple[complex, np.ndarray, float]:
        """Eigenvalue near z0 -> (z, right eigenvector x (3 n_m), relative residual).

        Successive linear problems: T(z_k) x = theta T'(z_k) x, z_(k+1) = z_k - theta with
        the theta nearest 0 (quadratic convergence). The iterations need only the
        eigenvalues (the QZ algorithm without vectors, 40 % cheaper); the eigenvector is
        that of the last linear problem, solved once more with vectors. (T(z)'s null
        vector, its smallest singular vector, is no substitute: near a close pair of
        branches it mixes them.)
        """
        z = complex(z0)
        previous = math.inf
        for _ in range(max_iterations):
            T0, dT = self.T(z, aero_scale, derivative=True)
            theta = scipy.linalg.eigvals(T0, dT)
            k = _nearest_zero(theta, self.U, z0)
            z_k, z = z, z - theta[k]
            step = abs(theta[k])
            # converged, or stalled at round-off (no longer quadratic)
            if step <= tol * max(abs(z), 1.0) or (step < 1e-9 and step > 0.1 * previous):
                break
            previous = step
        theta, X = scipy.linalg.eig(T0, dT)           # the last linear problem, at z_k
        x = X[:, _nearest_zero(theta, self.U, z_k)]
        T0 = self.T(z, aero_scale)
        smin = np.linalg.svd(T0, compute_uv=False)[-1]
        return z, x / np.linalg.norm(x), float(smin / np.linalg.norm(T0, 2))

    # -- time domain (the full state; used for checks and small meshes) -----------------
    def state_size(self) -> int:
        return 3 * self._n + self.ops.n_p + self.n_rows * self.ops.n_s

    def step(self, X: np.ndarray, aero_scale: float = 1.0) -> np.ndarray:
        """One step of the full linear system: X = (x (3 n_m), G (n_p), W (N n_s))."""
        n, n_p, n_s = self._n, self.ops.n_p, self.ops.n_s
        x, G, W = X[:3 * n], X[3 * n:3 * n + n_p], X[3 * n + n_p:].reshape(self.n_rows, n_s)
        W_new = np.vstack([G[self.ops.te][None, :], W[:-1]])
        lu = self.ops.lu_b
        X0 = self._X0()
        g_w = scipy.linalg.lu_solve(lu, self.A_w @ W_new.reshape(-1))
        BL = self.BD + self.Brho
        pred = X0 @ (self.E @ (self.phi_s @ x)) - g_w
        lhs = np.eye(n) - aero_scale * BL @ X0 @ self.E @ self.gam_s
        f = np.linalg.solve(lhs, aero_scale * (BL @ pred - self.Brho @ G))
        x_new = self.phi_s @ x + self.gam_s @ f
        G_new = X0 @ (self.E @ x_new) - g_w
        return np.concatenate([x_new, G_new, W_new.reshape(-1)])

    def _X0(self) -> np.ndarray:
        if not hasattr(self, "_x0"):
            self._x0 = scipy.linalg.lu_solve(self.ops.lu_b, self.R)
        return self._x0

    def dense_matrix(self) -> np.ndarray:
        """The full transition matrix (state_size, state_size) column by column (small
        meshes only)."""
        n = self.state_size()
        cols = [self.step(e) for e in np.eye(n)]
        return np.array(cols).T

    def dominant_eigenvalues(self, k: int = 40, tol: float = 1e-10) -> np.ndarray:
        """The k largest-modulus eigenvalues of the full system by Arnoldi (ARPACK, 'LM')
        on the matrix-free step: an independent check that no eigenvalue outside the
        tracked branches approaches the unit circle (the wake's sit well inside it)."""
        import scipy.sparse.linalg as spla

        n = self.state_size()
        op = spla.LinearOperator((n, n), matvec=self.step, dtype=float)
        return spla.eigs(op, k=k, which="LM", return_eigenvectors=False, tol=tol,
                         maxiter=20 * n)

    def eigen_state(self, z: complex, x: np.ndarray) -> np.ndarray:
        """Full complex state of the eigen-motion (z, x): bound and wake circulation."""
        G = self._gamma(z, self.E @ x)
        W = np.outer(z ** (-self._k.astype(float)), G[self.ops.te])
        return np.concatenate([x, G, W.reshape(-1)])

    def _gamma(self, z: complex, qv: np.ndarray) -> np.ndarray:
        """Bound circulation of the eigen-motion, A(z)^-1 R qv (dense; checks only)."""
        A = np.array(self.ops.A_b, complex)
        w = z ** (-self._k.astype(float))
        Wz = np.tensordot(self.A_w.reshape(self.ops.n_p, self.n_rows, self.ops.n_s), w,
                          axes=(1, 0))
        A[:, self.ops.te] += Wz
        return np.linalg.solve(A, self.R @ qv)


def _nearest_zero(theta: np.ndarray, U: float, z0: complex) -> int:
    """Index of the finite theta nearest 0 (the successive linear problems' update)."""
    ok = np.isfinite(theta)
    if not ok.any():
        raise FlutterError(f"U = {U} m/s: the eigenvalue iteration from z = {z0:.6g} broke "
                           f"down")
    return int(np.flatnonzero(ok)[np.argmin(np.abs(theta[ok]))])


# -- eigenvalue bookkeeping ---------------------------------------------------------------
def continuous(z: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(growth rate 1/s, damping ratio, frequency Hz) of discrete eigenvalues z."""
    s = np.log(np.asarray(z, complex)) / dt
    zeta = -s.real / np.maximum(np.abs(s), 1e-300)
    return s.real, zeta, s.imag / (2 * np.pi)


def mac(a: np.ndarray, b: np.ndarray) -> float:
    """Modal assurance criterion of two complex shapes, 0..1."""
    return float(abs(np.vdot(a, b)) ** 2 / (np.vdot(a, a).real * np.vdot(b, b).real))


@dataclass
class SpeedPoint:
    """Eigenvalues of every tracked branch at one speed."""

    U: float
    z: np.ndarray                 # (n_branches,) complex discrete eigenvalues
    vectors: np.ndarray           # (n_branches, 3 n_m) right eigenvectors (q, q', q'')
    shapes: np.ndarray            # (n_branches, ...) physical shapes for tracking
    structure: ModalStructure
    residual: float               # worst relative residual of the branch solutions
    static: StaticSolution | None = None
    dt: float = 5e-4

    @property
    def growth(self) -> np.ndarray:
        return continuous(self.z, self.dt)[0]

    @property
    def damping_ratios(self) -> np.ndarray:
        return continuous(self.z, self.dt)[1]

    @property
    def frequencies_hz(self) -> np.ndarray:
        return continuous(self.z, self.dt)[2]

    def participation(self, branch: int) -> np.ndarray:
        """(n_m,) share of each deformed-state mode in the branch's modal amplitude."""
        q = np.abs(self.vectors[branch, :self.structure.n_modes]) ** 2
        return q / q.sum()


def _solve_branches(system: AeroelasticSystem, guesses, previous_shapes, aero_scale=1.0,
                    min_mac: float = 0.6, isolation: float = 0.1):
    """Solve every branch from its guess; None where continuity or uniqueness fails.

    Continuity (MAC of the nodal shape with the previous point's >= ``min_mac``) is asked
    of every branch but the two highest: those live at the top of the truncated basis,
    where the deformed-state modes that make up the basis change with the speed (a mode
    from above the basis takes a place in it), so their shapes may jump; they are far
    above any flutter frequency and are followed by their eigenvalue alone. A branch whose
    eigenvalue moved by less than ``isolation`` of the distance from its guess to the
    nearest other branch's guess is unambiguous as well and needs no shape check: its
    shape may change where the deformed-state basis does (a mode of the basis near its
    top replaced by one from above, as on the von Kármán `fixed` wing at 4 deg, 42.6 m/s:
    branch 14 at 215.5 Hz moved by 0.03 of its distance to branch 15, while its shape's
    MAC fell to 0.15; with the shape check alone that analysis failed there).
    """
    zs, xs, shapes, worst = [], [], [], 0.0
    n = system.s.n_modes
    checked = n - 2 if n > 3 else n
    z_guess = np.asarray(guesses, complex)
    for k, z0 in enumerate(guesses):
        z, x, res = system.solve_eigen(z0, aero_scale)
        worst = max(worst, res)
        shape = system.s.physical(x[:n])
        if previous_shapes is not None and k < checked:
            own = mac(shape, previous_shapes[k])
            others = np.delete(z_guess, k)
            nearest = np.abs(others - z0).min() if others.size else np.inf
            if own < min_mac and not abs(z - z0) < isolation * nearest:
                system.failure = f"branch {k + 1} changed shape (MAC {own:.3f} < {min_mac})"
                return None
        if res > 1e-8:
            system.failure = f"branch {k + 1} did not converge (residual {res:.2e})"
            return None
        zs.append(z)
        xs.append(x)
        shapes.append(shape)
    zs = np.array(zs)
    gaps = np.abs(zs[:, None] - zs[None, :]) + np.eye(len(zs))
    if len(zs) > 1 and gaps.min() < 1e-9:
        i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
        system.failure = f"branches {i + 1} and {j + 1} converged to the same eigenvalue"
        return None
    return zs, np.array(xs), np.array(shapes), worst


def initial_branches(system: AeroelasticSystem, steps: int = 8):
    """Branches at the system's speed from the in-vacuo Newmark eigenvalues, the aero
    switched on by homotopy (aero_scale 0 -> 1) -> (z, x, shapes, residual)."""
    n = system.s.n_modes
    vals, vecs = np.linalg.eig(system.phi_s)
    upper = np.flatnonzero(vals.imag > 1e-12)
    upper = upper[np.argsort(np.angle(vals[upper]))][:n]
    z = vals[upper]
    shapes = np.array([system.s.physical(vecs[:n, k]) for k in upper])
    scale, step = 0.0, 1.0 / steps
    out = (z, vecs[:, upper].T, shapes, 0.0)
    while scale < 1.0:
        target = min(1.0, scale + step)
        trial = _solve_branches(system, out[0], out[2], target)
        if trial is None:
            step *= 0.5
            if step < 1e-3:
                raise FlutterError(f"U = {system.U} m/s: could not follow the eigenvalues "
                                   f"while switching the aerodynamics on")
            continue
        out, scale = trial, target
    return out


# -- the analysis ---------------------------------------------------------------------------
@dataclass
class FlutterResult:
    alpha_deg: float
    bc: str
    theory: str
    n_modes: int
    points: list[SpeedPoint]
    flutter_speed: float | None
    flutter_frequency_hz: float | None
    flutter_branch: int | None
    coalescing_modes: list[dict] = field(default_factory=list)
    wall_seconds: float = 0.0
    seconds_per_point: float = 0.0
    labels: tuple[str, ...] = ()
    base_frequencies_hz: list[float] = field(default_factory=list)
    crossings: list[dict] = field(default_factory=list)
    primary: dict | None = None

    def details(self) -> dict:
        """Beyond the contract: every crossing (with its branch's lowest damping ratio over
        the grid) and the primary instability (see :func:`primary_branch`)."""
        zeta = np.array([p.damping_ratios for p in self.points])
        crossings = [dict(c, min_damping_ratio=float(zeta[:, c["branch"] - 1].min()))
                     for c in self.crossings]
        return {"crossings": crossings, "primary": self.primary}

    def summary(self) -> dict:
        """The ``--json`` object (exactly the contract's keys)."""
        return {"alpha_deg": self.alpha_deg, "bc": self.bc, "theory": self.theory,
                "flutter_speed": self.flutter_speed,
                "flutter_frequency_hz": self.flutter_frequency_hz, "modes": self.n_modes,
                "points": [{"U": p.U,
                            "damping_ratios": [float(v) for v in p.damping_ratios],
                            "frequencies_hz": [float(v) for v in p.frequencies_hz]}
                           for p in self.points]}


class FlutterAnalysis:
    """Linearised flutter of one configuration, alpha, root condition and theory."""

    def __init__(self, config: Config, alpha_deg: float = 0.0, root_bc: str | None = None,
                 theory: str | None = None, n_modes: int = 16) -> None:
        _check_alpha(alpha_deg)
        if isinstance(n_modes, bool) or int(n_modes) != n_modes or n_modes < 1:
            raise FlutterError(f"modes = {n_modes!r}: must be an integer >= 1")
        self.config, self.alpha_deg, self.n_modes = config, float(alpha_deg), int(n_modes)
        self.cores = CorePieces(config, root_bc, theory)
        self.ops = LatticeOperators(self.cores.vl)
        self.n_sub = max(1, math.ceil(config.aero.dt / config.structure.max_substep - 1e-9))
        if config.structure.rho_infinity != 1.0:
            log.warning("the linearised analysis integrates the structure with Newmark's "
                        "average acceleration; the configured rho_infinity = %g (generalized "
                        "alpha) of the time domain damps the resolved modes by a damping "
                        "ratio of order (omega dt)^3 more", config.structure.rho_infinity)
        #: where the modes' collocation slope comes from (see :func:`wing_structure`)
        self.slope_source = "spline"
        self._flat: ModalStructure | None = None
        # (equilibrium, basis) at the speeds solved so far: warm starts and basis tracking
        self._solved: list[tuple[StaticSolution, ModalStructure]] = []
        # U -> (equilibrium, DeformedState): a speed step halved after a failed branch
        # continuation comes back to its far speed, whose equilibrium and modes do not
        # depend on the path (only the basis chosen from them does)
        self._deformed: dict[float, tuple[StaticSolution, DeformedState]] = {}

    def system(self, U: float, near: SpeedPoint | None = None
               ) -> tuple[AeroelasticSystem, StaticSolution]:
        """The linear system about the equilibrium at speed U (m/s).

        At alpha != 0 the equilibrium starts from, and the deformed-state basis follows,
        ``near``: the point the branches are followed from. Without it, the nearest speed
        solved so far. (Not the nearest always: after a speed step too large for the
        branches, that is the failed attempt at the far speed, or the very speed retried,
        whose basis may hold another mode near its top; the retry from a point halfway
        then repeated the failure, as at 14.66 m/s on soft springs.)
        """
        c = self.cores
        if self.alpha_deg == 0.0:
            # the flat plate at every speed: one structure serves the whole sweep
            static = static_aeroelastic(self.config, 0.0, U, cores=c, check_divergence=False)
            if self._flat is None:
                self._flat = wing_structure(c, static, self.n_modes,
                                            slope_source=self.slope_source)
            structure = self._flat
        else:
            if near is None:
                base = min(self._solved, key=lambda s: abs(s[0].U - U), default=None)
            else:
                base = (near.static, near.structure)
            solved = self._deformed.get(float(U))
            if solved is None:
                static = static_aeroelastic(self.config, self.alpha_deg, U, cores=c,
                                            u0=None if base is None else base[0].u)
                solved = (static, deformed_state(c, static, self.n_modes + TRACKING_EXTRA))
                self._deformed[float(U)] = solved
            static = solved[0]
            structure = wing_structure(c, static, self.n_modes,
                                       reference=None if base is None else base[1].shapes,
                                       extra=TRACKING_EXTRA, slope_source=self.slope_source,
                                       deformed=solved[1])
            self._solved.append((static, structure))
        return AeroelasticSystem(structure, self.ops, U, c.rho, c.dt, self.n_sub), static

    def point(self, U: float, previous: SpeedPoint | None, guess=None) -> SpeedPoint:
        system, static = self.system(U, previous)
        if previous is None:
            z, x, shapes, res = initial_branches(system)
        else:
            trial = _solve_branches(system, previous.z if guess is None else guess,
                                    previous.shapes)
            if trial is None:
                raise _StepTooLarge(system.failure)
            z, x, shapes, res = trial
        return SpeedPoint(U=float(U), z=z, vectors=x, shapes=shapes,
                          structure=system.s, residual=res, static=static, dt=system.dt)

    def _advance(self, previous: SpeedPoint, U: float, depth: int = 0) -> SpeedPoint:
        """The point at U from ``previous``, halving the speed step where a branch jumps."""
        try:
            return self.point(U, previous)
        except _StepTooLarge as why:
            if depth >= 5:
                raise FlutterError(f"could not follow the eigenvalue branches from "
                                   f"U = {previous.U} to {U} m/s: {why} even in a speed "
                                   f"step of {abs(U - previous.U):.3g} m/s") from None
            mid = 0.5 * (previous.U + U)
            log.info("halving the speed step %.4g -> %.4g m/s (%s)", previous.U, U, why)
            half = self._advance(previous, mid, depth + 1)
            return self._advance(half, U, depth + 1)

    def run(self, speeds, refine: bool = True) -> FlutterResult:
        speeds = check_speeds(speeds)
        t0 = time.perf_counter()
        points: list[SpeedPoint] = []
        for U in speeds:
            t = time.perf_counter()
            points.append(self._advance(points[-1], U) if points else self.point(U, None))
            p = points[-1]
            k = int(np.argmax(p.growth))
            log.info("U = %7.3f m/s: least stable branch %d, %.2f Hz, damping ratio %+.4f "
                     "(%.1f s)", U, k, p.frequencies_hz[k], p.damping_ratios[k],
                     time.perf_counter() - t)
        per_point = (time.perf_counter() - t0) / len(points)
        result = FlutterResult(self.alpha_deg, self.cores.root_bc, self.cores.theory,
                               self.n_modes, points, None, None, None,
                               seconds_per_point=per_point,
                               labels=points[0].structure.labels,
                               base_frequencies_hz=[float(f) for f in
                                                    points[0].structure.frequencies_hz])
        self._onset(result, refine)
        result.wall_seconds = time.perf_counter() - t0
        return result

    def _onset(self, result: FlutterResult, refine: bool) -> None:
        """The first crossing (the contract's flutter speed) and the primary one (the
        branch that becomes the most unstable over the grid), each refined."""
        pts = result.points
        result.crossings = all_crossings(pts)
        first = self._first_crossing(pts)
        if first is None:
            if pts[0].growth.max() >= 0:
                log.warning("already unstable at the lowest speed %.4g m/s", pts[0].U)
            return
        result.flutter_speed, result.flutter_frequency_hz, result.flutter_branch, \
            result.coalescing_modes = self._crossing(pts, *first, refine)
        k = primary_branch(pts, result.crossings)
        if k == result.flutter_branch:
            U, f = result.flutter_speed, result.flutter_frequency_hz
            modes = result.coalescing_modes
        else:
            i = next((i for i, (a, b) in enumerate(zip(pts[:-1], pts[1:]))
                      if a.growth[k] < 0 <= b.growth[k]), None)
            if i is None:                  # only a crossing from exactly zero: keep the first
                k, U, f = result.flutter_branch, result.flutter_speed, \
                    result.flutter_frequency_hz
                modes = result.coalescing_modes
            else:
                U, f, _, modes = self._crossing(pts, i, k, refine)
        zeta = min(float(p.damping_ratios[k]) for p in pts)
        result.primary = {"branch": k + 1, "flutter_speed": U, "flutter_frequency_hz": f,
                          "min_damping_ratio": zeta, "coalescing_modes": modes}

    @staticmethod
    def _first_crossing(pts: list[SpeedPoint]) -> tuple[int, int] | None:
        """(interval, branch) of the lowest-speed destabilising crossing, or None."""
        for i, (a, b) in enumerate(zip(pts[:-1], pts[1:])):
            ga, gb = a.growth, b.growth
            crossing = np.flatnonzero((ga < 0) & (gb >= 0))
            if len(crossing):
                return i, int(crossing[np.argmax(gb[crossing])])
        return None

    def _crossing(self, pts: list[SpeedPoint], i: int, k: int, refine: bool):
        """Branch k's crossing between points i and i+1: (U, f, k, coalescing modes)."""
        a, b = pts[i], pts[i + 1]
        w = a.growth[k] / (a.growth[k] - b.growth[k])
        U = a.U + w * (b.U - a.U)
        f = a.frequencies_hz[k] + w * (b.frequencies_hz[k] - a.frequencies_hz[k])
        if refine:
            U, f = self._refine(a, b, k, U)
        at = min(pts, key=lambda p: abs(p.U - U))
        share = at.participation(k)
        order = np.argsort(share)[::-1][:3]
        modes = [{"mode": int(j + 1), "frequency_hz": float(at.structure.frequencies_hz[j]),
                  "shape": at.structure.labels[j] if at.structure.labels else "",
                  "participation": float(share[j])} for j in order]
        return float(U), float(f), k, modes

    def _refine(self, a: SpeedPoint, b: SpeedPoint, k: int, U: float,
                tol: float = 1e-3) -> tuple[float, float]:
        """Regula falsi (Illinois) on the branch's growth rate in [a.U, b.U], to ``tol``
        m/s: the bracket's width, or a tenth of it for the last step."""
        lo, hi = a, b
        g_lo, g_hi = lo.growth[k], hi.growth[k]
        side = 0
        p = None
        for _ in range(12):
            w = (U - lo.U) / (hi.U - lo.U)
            guess = lo.z + w * (hi.z - lo.z)
            try:
                p = self.point(U, lo, guess=guess)
            except _StepTooLarge:
                p = self._advance(lo, U)
            g = p.growth[k]
            if abs(g) * a.dt < 1e-10 or hi.U - lo.U < tol:
                break
            if g < 0:
                lo, g_lo = p, g
                if side == -1:
                    g_hi *= 0.5
                side = -1
            else:
                hi, g_hi = p, g
                if side == 1:
                    g_lo *= 0.5
                side = 1
            U = lo.U + g_lo / (g_lo - g_hi) * (hi.U - lo.U)
            if abs(U - p.U) < 0.1 * tol:
                # the next estimate is within a tenth of the tolerance of this point
                # (superlinear convergence: nearer still to the root)
                break
        log.info("flutter onset refined to U = %.4f m/s (branch %d growth rate %.2e 1/s)",
                 p.U, k + 1, p.growth[k])
        return p.U, float(p.frequencies_hz[k])


def primary_branch(points: list[SpeedPoint], crossings: list[dict]) -> int:
    """The index of the branch, among those that become unstable in the grid, whose damping
    ratio falls lowest over the grid: the dominant instability (bending-torsion flutter on
    the delta wing, against the near-neutral high-frequency branches that wander across
    the unit circle with |zeta| of order 1e-3)."""
    unstable = sorted({c["branch"] - 1 for c in crossings if c["direction"] > 0})
    zeta = np.array([p.damping_ratios for p in points])              # (n_U, n_branches)
    return min(unstable, key=lambda k: float(zeta[:, k].min()))


def all_crossings(points: list[SpeedPoint]) -> list[dict]:
    """Every branch's crossings of the unit circle between the speed points, linearly
    interpolated in the growth rate: {"branch", "U", "frequency_hz", "direction"}
    (direction +1 destabilising, -1 restabilising), in order of speed."""
    out = []
    for a, b in zip(points[:-1], points[1:]):
        ga, gb = a.growth, b.growth
        for k in np.flatnonzero(np.sign(ga) != np.sign(gb)):
            w = ga[k] / (ga[k] - gb[k])
            out.append({"branch": int(k + 1), "U": float(a.U + w * (b.U - a.U)),
                        "frequency_hz": float(a.frequencies_hz[k] + w * (
                            b.frequencies_hz[k] - a.frequencies_hz[k])),
                        "direction": 1 if gb[k] > ga[k] else -1})
    return sorted(out, key=lambda c: c["U"])


class _StepTooLarge(Exception):
    pass


def flutter(config: Config, alpha_deg: float = 0.0, root_bc: str | None = None,
            theory: str | None = None, speeds=None, n_modes: int = 16,
            refine: bool = True) -> FlutterResult:
    """Linearised flutter analysis; see :class:`FlutterAnalysis`."""
    analysis = FlutterAnalysis(config, alpha_deg, root_bc, theory, n_modes)
    return analysis.run(DEFAULT_SPEEDS if speeds is None else speeds, refine=refine)


def deformed_frequencies(config: Config, alphas, U: float, root_bc: str | None = None,
                         theory: str | None = None, n: int = 6) -> list[dict]:
    """Natural frequencies (Hz) of the deformed state at the static aeroelastic
    equilibrium at speed U for each alpha (deg): the paper's mechanism."""
    from master.cli.main import describe_mode

    cores = CorePieces(config, root_bc, theory)
    out = []
    for alpha in alphas:
        static = static_aeroelastic(config, float(alpha), U, cores=cores)
        f_hz, shapes = cores.model.modes(n, static.u, static.p)
        tip = cores.mesh.node_sets["tip"][0]
        out.append({"alpha_deg": float(alpha), "U": float(U),
                    "tip_uz_over_h": float(static.u[tip, 2] / cores.model.thickness),
                    "frequencies_hz": [float(f) for f in f_hz],
                    "shapes": [describe_mode(s) for s in shapes]})
    return out


# -- input checks and the command line ----------------------------------------------------
DEFAULT_SPEEDS = "10:40:2.5"


def _check_alpha(alpha_deg) -> None:
    try:
        arguments.check_alpha(alpha_deg)
    except ConfigError as err:
        raise FlutterError(str(err)) from None


def check_speeds(speeds) -> list[float]:
    """The speeds (m/s), positive and strictly increasing (see :mod:`master.inputs`)."""
    try:
        return list(arguments.check_speeds(speeds))
    except ConfigError as err:
        raise FlutterError(str(err)) from None


parse_speeds = check_speeds


def add_parser(subparsers, parents=()) -> argparse.ArgumentParser:
    """Register ``aefmu flutter`` on an argparse subparsers object."""
    p = subparsers.add_parser("flutter", parents=list(parents),
                              help="linearised flutter about the static aeroelastic "
                                   "equilibrium")
    p.add_argument("--alpha", type=arguments.alpha, default=None,
                   help="root angle of attack, deg (default 0)")
    p.add_argument("--bc", choices=ROOT_BCS, default=None, help="root boundary condition")
    p.add_argument("--theory", choices=THEORIES, default=None, help="structural theory")
    p.add_argument("--speeds", type=arguments.speeds, default=None,
                   help=f"speeds, m/s: LIST or A:B:S (default {DEFAULT_SPEEDS})")
    p.add_argument("--modes", type=arguments.positive_int, default=16,
                   help="deformed-state modes kept (default 16)")
    p.add_argument("--config", type=Path, default=None,
                   help="wing configuration TOML (default: the paper's wing)")
    p.add_argument("--out", type=Path, default=None,
                   help="directory for flutter.json and the plots")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run ``aefmu flutter`` from parsed arguments; returns the exit status."""
    config = load_config(getattr(args, "config", None))
    alpha = 0.0 if args.alpha is None else args.alpha
    speeds = DEFAULT_SPEEDS if args.speeds is None else args.speeds
    result = flutter(config, alpha, args.bc, args.theory, speeds, args.modes)
    summary = summary_json(result)
    written = []
    if args.out is not None:
        written = write_outputs(result, Path(args.out))
    if args.json:
        print(json.dumps(summary))
        for path in written:
            print(f"wrote {path}", file=sys.stderr)
        return 0
    print(report_text(result))
    for path in written:
        print(f"wrote {path}")
    return 0


def summary_json(result: FlutterResult) -> dict:
    return result.summary()


def report_text(result: FlutterResult) -> str:
    lines = [f"linearised flutter: alpha = {result.alpha_deg:g} deg, root '{result.bc}', "
             f"{result.theory}, {result.n_modes} deformed-state modes"]
    if result.flutter_speed is None:
        lines.append(f"no flutter between {result.points[0].U:g} and "
                     f"{result.points[-1].U:g} m/s")
    else:
        lines.append(f"flutter speed {result.flutter_speed:.3f} m/s, frequency "
                     f"{result.flutter_frequency_hz:.2f} Hz (branch "
                     f"{result.flutter_branch + 1})")
        for m in result.coalescing_modes:
            lines.append(f"  mode {m['mode']:2d} ({m['frequency_hz']:.2f} Hz, {m['shape']}): "
                         f"{100 * m['participation']:.1f} %")
    if result.primary is not None and result.primary["branch"] != result.flutter_branch + 1:
        q = result.primary
        lines.append(f"primary instability (lowest damping ratio over the grid, "
                     f"{q['min_damping_ratio']:+.4f}): {q['flutter_speed']:.3f} m/s, "
                     f"{q['flutter_frequency_hz']:.2f} Hz (branch {q['branch']})")
    for c in result.crossings:
        word = "unstable" if c["direction"] > 0 else "stable again"
        lines.append(f"  branch {c['branch']:2d} {word} at {c['U']:.2f} m/s, "
                     f"{c['frequency_hz']:.2f} Hz (interpolated)")
    lines.append(f"{'U (m/s)':>8}  least stable: {'f (Hz)':>8} {'zeta':>9}")
    for p in result.points:
        k = int(np.argmax(p.growth))
        lines.append(f"{p.U:8.3f}  {'':13} {p.frequencies_hz[k]:8.2f} "
                     f"{p.damping_ratios[k]:+9.5f}")
    lines.append(f"{result.seconds_per_point:.2f} s per speed point")
    return "\n".join(lines)


def write_outputs(result: FlutterResult, out: Path) -> list[Path]:
    """flutter.json and the plots (damping and frequency vs U, root locus) in ``out``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "flutter.json"]
    paths[0].write_text(json.dumps(summary_json(result) | result.details(), indent=1))
    U = np.array([p.U for p in result.points])
    zeta = np.array([p.damping_ratios for p in result.points])
    freq = np.array([p.frequencies_hz for p in result.points])
    growth = np.array([p.growth for p in result.points])
    title = (f"alpha = {result.alpha_deg:g} deg, {result.bc}, {result.theory}, "
             f"{result.n_modes} modes")
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 7))
    for k in range(zeta.shape[1]):
        ax1.plot(U, zeta[:, k], ".-", lw=1)
        ax2.plot(U, freq[:, k], ".-", lw=1)
    ax1.axhline(0.0, color="k", lw=0.5)
    if result.flutter_speed is not None:
        for ax in (ax1, ax2):
            ax.axvline(result.flutter_speed, color="r", lw=0.8, ls="--")
    ax1.set_ylabel("damping ratio")
    ax1.set_ylim(max(zeta.min(), -0.5), min(zeta.max(), 0.5) + 0.01)
    low = freq[:, :min(6, freq.shape[1])]       # the aeroelastically relevant branches
    ax2.set_ylim(0.0, 1.15 * np.nanmax(low))
    ax2.set_ylabel("frequency (Hz)")
    ax2.set_xlabel("U (m/s)")
    ax1.set_title(title)
    fig.tight_layout()
    paths.append(out / "damping_frequency.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 5))
    for k in range(growth.shape[1]):
        sc = ax.scatter(growth[:, k], freq[:, k], c=U, s=10, cmap="viridis")
        ax.plot(growth[:, k], freq[:, k], lw=0.5, color="0.6")
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set_ylim(0.0, 1.15 * np.nanmax(low))
    fig.colorbar(sc, label="U (m/s)")
    ax.set_xlabel("growth rate Re(s) (1/s)")
    ax.set_ylabel("frequency Im(s)/2pi (Hz)")
    ax.set_title("root locus, " + title)
    fig.tight_layout()
    paths.append(out / "root_locus.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths
