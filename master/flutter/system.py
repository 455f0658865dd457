"""The coupled linear discrete-time aeroelastic system at one speed, and its eigenvalues.

The discrete-time system is the coupled time loop's own, linearised: the vortex lattice's
step (fmus.vlm_aero.vortex_lattice) and the shell's step by its own integrator
(:func:`master.flutter.structure.integrator_transition`), tightly coupled (the aero step sees
the structure at the end of the step, the structure's end-of-step equilibrium the pressure
of that step), at the aero time step dt.

Aero (perturbation of the planar lattice; the model is linear, so it is the same at any
alpha): bound circulation G (n_p) and wake rows W_k (N rows x n_s strips),

    W^(n+1)_0 = G^n_TE,  W^(n+1)_k = W^n_(k-1)                (shift register)
    A_b G^(n+1) = U S q^(n+1) + V q'^(n+1) - A_w W^(n+1)      (eq. 36 / 37)
    dp^(n+1) = rho [U D G^(n+1) + (G^(n+1) - G^n) / dt]       (eq. 38, linear)

with S = E_slope Phi_z (collocation slope per modal coordinate), V = E_value Phi_z and
D the chordwise difference over the panel chord. A_w is the core's wake influence at the
speed's fixed row geometry k U dt.

Eigenvalues: an eigenvector with z^n (z != 0) has W_k = z^-(k+1) G_TE, which removes the
wake exactly and leaves the nonlinear eigenproblem in the structure's state x (3 n_m for
the average acceleration, 4 n_m with the pseudo-acceleration of the damped integrators):

    T(z) x = [z I - Phi_s - z Gamma_s F(z) E] x = 0,
    F(z) = B rho (U D + (1 - 1/z)/dt) A(z)^-1 [U S, V],
    A(z) = A_b + sum_k z^-(k+1) A_w,k E_TE^T   (a rank-n_s change of A_b, by Woodbury),

solved by the method of successive linear problems (Ruhe 1973,
:meth:`AeroelasticSystem.solve_eigen`). These are the exact eigenvalues of the discrete
system, of size n_x + n_p + N n_s, for the price of n_x; the full system's step and
transition matrix are here too, for checks on small meshes.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from master.flutter.structure import FlutterError, ModalStructure, integrator_transition

#: Newmark's average acceleration, (alpha_m, alpha_f, beta, gamma)
AVERAGE_ACCELERATION = (0.5, 0.5, 0.25, 0.5)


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
    rho kg/m^3; dt s; n_sub structural substeps per aero step; ``integrator`` the shell
    core's (alpha_m, alpha_f, beta, gamma) (``ShellModel.integrator``).
    """

    def __init__(self, structure: ModalStructure, ops: LatticeOperators, U: float,
                 rho: float, dt: float, n_sub: int = 1,
                 integrator: tuple[float, float, float, float] = AVERAGE_ACCELERATION) -> None:
        self.s, self.ops = structure, ops
        self.U, self.rho, self.dt, self.n_sub = float(U), float(rho), float(dt), int(n_sub)
        n, n_s = structure.n_modes, ops.n_s
        self.phi_s, self.gam_s = integrator_transition(structure, dt, n_sub, integrator)
        #: size of the structure's state x: 3 n (q, q', q'') or 4 n (and a_hat)
        self.n_x = self.phi_s.shape[0]
        self.E = np.eye(self.n_x)[: 2 * n]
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
        """The nonlinear eigenproblem matrix T(z) (n_x, n_x) (and dT/dz)."""
        eye = np.eye(self.n_x)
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
        """Eigenvalue near z0 -> (z, right eigenvector x (n_x), relative residual).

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
        return self.n_x + self.ops.n_p + self.n_rows * self.ops.n_s

    def step(self, X: np.ndarray, aero_scale: float = 1.0) -> np.ndarray:
        """One step of the full linear system: X = (x (n_x), G (n_p), W (N n_s))."""
        n, n_p, n_s, n_x = self._n, self.ops.n_p, self.ops.n_s, self.n_x
        x, G, W = X[:n_x], X[n_x:n_x + n_p], X[n_x + n_p:].reshape(self.n_rows, n_s)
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

