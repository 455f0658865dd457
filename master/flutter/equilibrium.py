"""Static aeroelastic equilibrium of the wing: the state the flutter analysis linearises
about and the speed ramp starts from.

Unknown: the structural displacement u (n_nodes, 6). The load is the steady vortex-lattice
pressure of the deformed wing, transferred to the nodes and applied as a follower pressure
(corotational; along the initial normal for ``linear`` and ``von_karman``):

    r(u) = f_int(u) - f_p(u, p(u)) = 0,      p(u) = P dp(alpha, E_slope u_z),

where dp is :meth:`VortexLattice.steady` with the wake of the unsteady model at that speed
and aero time step (its full wake is one ring of length N U dt carrying the trailing-edge
circulation, so a constant-input run of :meth:`VortexLattice.step` converges to exactly
this dp), E_slope the thin-plate spline's chordwise slope and P the pressure transfer.
dp is affine in the slope, so the Jacobian is

    J = K_t(u, p) - F(u) P Q E_slope Z,

K_t the structure's tangent with stress stiffening and the follower load stiffness, F(u)
the (linear in p) map from nodal pressure to nodal forces, Q = d dp / d slope and Z the
selection of u_z. Newton's method with J applied matrix-free, solved by GMRES preconditioned
with the sparse LU of K_t (the aero part is a low-rank-like perturbation, so GMRES needs few
iterations), with continuation in alpha where the full step fails. At the solution the
static aeroelastic stability is checked: the dominant eigenvalue mu of K_t^{-1} (F P Q E Z)
must stay below 1 (mu = 1 is static divergence; the dynamic pressure ratio to divergence
is about 1/mu for small deformation).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from fmus.shell_structure.linear_solve import factorize

from master.config import Config
from master.errors import AefmuError
from master.inputs import check_alpha
from master.models import interface, shell_model, vortex_lattice

log = logging.getLogger(__name__)


class StaticConvergenceError(AefmuError):
    """The static aeroelastic iteration did not converge."""


class StaticDivergenceError(AefmuError):
    """The static aeroelastic equilibrium is unstable (above the divergence speed)."""


@dataclass(frozen=True)
class StaticSolution:
    """Static aeroelastic equilibrium at (alpha, U).

    u (n_nodes, 6) m and rad (rotation vectors for the corotational theory); p (n_nodes,) Pa
    nodal pressure lower minus upper; uz (n_nodes,) m; dp (n_panels,) Pa on the lattice;
    CL on the half-wing area; ``iterations`` Newton iterations over all continuation steps;
    ``residual`` final max |r| / force scale; ``divergence_ratio`` dominant eigenvalue mu
    of K_t^-1 A_aero (static divergence at 1); ``wake_length`` m of the steady wake used.
    """

    alpha_deg: float
    U: float
    u: np.ndarray
    p: np.ndarray
    uz: np.ndarray
    dp: np.ndarray
    CL: float
    iterations: int
    residual: float
    divergence_ratio: float
    wake_length: float
    alpha_steps: int


class CorePieces:
    """The cores of one configuration, root condition and theory, built once.

    Holds ``mesh``, ``model`` (ShellModel), ``vl`` (VortexLattice), ``iface`` (Interface),
    ``rho`` kg/m^3 and ``dt`` s (the aero step).
    """

    def __init__(self, config: Config, root_bc: str | None = None,
                 theory: str | None = None) -> None:
        self.config = config
        self.mesh, self.model = shell_model(config, root_bc=root_bc, theory=theory)
        self.vl = vortex_lattice(config)
        self.iface = interface(self.vl, self.mesh)
        self.rho = config.aero.rho_air
        self.dt = config.aero.dt
        self.root_bc = root_bc or config.structure.root_bc
        self.theory = self.model.theory

    def wake_edges(self, U: float) -> np.ndarray:
        """Row edges (n_rows+1,) m of the unsteady model's full wake at speed U, step dt."""
        return self.vl.initial_state(U, self.dt).wake_edges

    def steady_dp(self, alpha: float, U: float, uz: np.ndarray, wake_length: float
                  ) -> tuple[np.ndarray, float]:
        """(dp (n_panels,) Pa, CL) of the steady lattice with the slope of nodal ``uz``."""
        s = self.vl.steady(alpha, U, self.rho, slope=self.iface.E_slope @ uz,
                           wake_length=wake_length)
        return s.dp, s.CL


def _apply_correction(model, u: np.ndarray, du: np.ndarray) -> np.ndarray:
    """u + du, rotations composed multiplicatively for the corotational theory."""
    from fmus.shell_structure.rotations import rotation_matrix, rotation_vector

    new = u.copy()
    new[:, :3] += du[:, :3]
    if model.theory == "corotational":
        new[:, 3:] = rotation_vector(rotation_matrix(du[:, 3:]) @ rotation_matrix(u[:, 3:]))
    else:
        new[:, 3:] += du[:, 3:]
    return new


class _Problem:
    """Residual and Jacobian pieces of the static aeroelastic problem at (alpha, U)."""

    def __init__(self, cores: CorePieces, U: float, wake_length: float) -> None:
        self.c, self.U, self.L = cores, U, wake_length
        self.free = cores.model.assembler.free_ids
        self.n_nodes = cores.model.n_nodes

    def pressure(self, alpha: float, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        dp, CL = self.c.steady_dp(alpha, self.U, u[:, 2], self.L)
        return self.c.iface.P @ dp, dp, CL

    def residual(self, alpha: float, u: np.ndarray):
        """(r on free dofs, p nodal, dp, CL, load scale N)."""
        model = self.c.model
        p, dp, CL = self.pressure(alpha, u)
        f_int, _, _ = model.internal_forces(u)
        f_p, _ = model.pressure_forces(u, p)
        scale = max(np.abs(f_p[self.free]).max(), 1e-9 * model.E * model.thickness ** 2)
        return (f_int - f_p)[self.free], p, dp, CL, scale

    def aero_stiffness(self, u: np.ndarray):
        """v (free dofs) -> F(u) P Q E_slope Z v (free dofs): the aero load of a deflection."""
        model, iface, vl = self.c.model, self.c.iface, self.c.vl
        free, n = self.free, self.n_nodes

        def apply(v: np.ndarray) -> np.ndarray:
            full = np.zeros(6 * n)
            full[free] = v
            slope = iface.E_slope @ full.reshape(n, 6)[:, 2]
            dp = vl.steady(0.0, self.U, self.c.rho, slope=slope, wake_length=self.L).dp
            f, _ = model.pressure_forces(u, iface.P @ dp)
            return f[free]
        return apply


def _newton(problem: _Problem, alpha: float, u: np.ndarray, tol: float,
            max_iterations: int):
    """Newton iterations at one alpha from u -> (u, iterations, rel. residual) or None."""
    model = problem.c.model
    free = problem.free
    size = model.thickness
    length = float(np.sqrt(np.mean(problem.c.iface.node_area)))
    for it in range(max_iterations + 1):
        r, p, _, _, scale = problem.residual(alpha, u)
        norm = float(np.abs(r).max() / scale) if np.all(np.isfinite(r)) else math.inf
        if not math.isfinite(norm):
            return None
        log.debug("alpha %.4g rad, Newton %d: relative residual %.3e", alpha, it, norm)
        if norm <= tol:
            return u, it, norm
        if it == max_iterations:
            return None
        K = model.tangent_matrix(u, None, p).tocsc()
        try:
            lu = factorize(K)              # the shell's symmetric-mode LU (COLAMD fallback)
        except RuntimeError:
            return None
        aero = problem.aero_stiffness(u)
        J = spla.LinearOperator(K.shape, matvec=lambda v: K @ v - aero(v), dtype=float)
        M = spla.LinearOperator(K.shape, matvec=lu.solve, dtype=float)
        du, _ = spla.gmres(J, -r, M=M, rtol=1e-10, atol=0.0, restart=60, maxiter=5)
        # judged by the true residual: the thin plate's membrane stiffness limits what
        # round-off lets GMRES reach, and Newton needs no more than a few digits here
        if not (np.all(np.isfinite(du))
                and np.abs(J @ du + r).max() <= 1e-6 * np.abs(r).max()):
            return None
        full = np.zeros(6 * problem.n_nodes)
        full[free] = du
        du = full.reshape(-1, 6)
        u = _apply_correction(model, u, du)
        # a displacement criterion besides the force one: round-off in the membrane
        # forces of a thin plate is far above the residual of small loads (the model's
        # static solve does the same); rotations count times the element size, and the
        # motion scale has a floor of 1e-3 h
        if _size(du, length) <= tol * max(_size(u, length), 1e-3 * size):
            r, p, _, _, scale = problem.residual(alpha, u)
            return u, it + 1, float(np.abs(r).max() / scale)
    return None


def _size(u: np.ndarray, length: float) -> float:
    """Largest translation or rotation times ``length`` (m) of u (n_nodes, 6)."""
    return max(float(np.abs(u[:, :3]).max()), length * float(np.abs(u[:, 3:]).max()))


def divergence_ratio(problem: _Problem, u: np.ndarray, p: np.ndarray) -> float:
    """Real part of the dominant eigenvalue of K_t^-1 A_aero at (u, p); 1 is divergence."""
    model = problem.c.model
    K = model.tangent_matrix(u, None, p).tocsc()
    lu = factorize(K)
    aero = problem.aero_stiffness(u)
    op = spla.LinearOperator(K.shape, matvec=lambda v: lu.solve(aero(v)), dtype=float)
    try:
        vals = spla.eigs(op, k=3, which="LR", return_eigenvectors=False, tol=1e-8,
                         maxiter=2000)
    except spla.ArpackNoConvergence as err:
        vals = err.eigenvalues
        if len(vals) == 0:
            return math.nan
    return float(np.max(vals.real))


def static_aeroelastic(config: Config, alpha_deg: float, U: float,
                       root_bc: str | None = None, theory: str | None = None, *,
                       cores: CorePieces | None = None, tol: float = 1e-9,
                       max_iterations: int = 25, check_divergence: bool = True,
                       u0: np.ndarray | None = None) -> StaticSolution:
    """Nonlinear static aeroelastic equilibrium at alpha_deg (deg) and U (m/s).

    ``cores`` reuses the built cores (they must match config, root_bc and theory).
    ``u0`` (n_nodes, 6), e.g. the solution at a nearby speed, starts Newton at the full
    alpha; where that fails the solve restarts from the flat plate with continuation.
    ``tol`` bounds max |r| / max |f_p| (relative residual) at the solution. Raises
    :class:`StaticConvergenceError` if Newton fails even with small alpha increments and
    :class:`StaticDivergenceError` if the equilibrium is statically unstable.
    """
    if not (isinstance(U, (int, float)) and math.isfinite(U) and U > 0):
        raise AefmuError(f"U = {U!r}: must be a finite speed > 0 m/s")
    check_alpha(alpha_deg, "alpha_deg")
    cores = cores or CorePieces(config, root_bc, theory)
    edges = cores.wake_edges(U)
    problem = _Problem(cores, float(U), float(edges[-1]))
    alpha = math.radians(alpha_deg)
    u = np.zeros((cores.model.n_nodes, 6))
    done, increment, iterations, steps = 0.0, 1.0, 0, 0
    if u0 is not None:
        trial = _newton(problem, alpha, np.array(u0, dtype=float), tol, max_iterations)
        if trial is not None:
            u, iterations, _ = trial
            done, steps = 1.0, 1
    while done < 1.0 - 1e-12:
        target = min(1.0, done + increment)
        trial = _newton(problem, target * alpha, u, tol, max_iterations)
        if trial is None:
            increment *= 0.5
            if increment < 1.0 / 256:
                raise StaticConvergenceError(
                    f"static aeroelastic solution at U = {U} m/s, alpha = {alpha_deg} deg "
                    f"did not converge beyond {done * alpha_deg:.4g} deg (Newton fails even "
                    f"for alpha increments of {increment * 2 * alpha_deg:.3g} deg): above "
                    f"the divergence speed, or a deformation the model cannot follow")
            continue
        u, its, norm = trial
        iterations += its
        steps += 1
        done = target
        increment = min(1.0 - done, 2 * increment) if done < 1.0 else increment
    r, p, dp, CL, scale = problem.residual(alpha, u)
    norm = float(np.abs(r).max() / scale)
    ratio = divergence_ratio(problem, u, p) if check_divergence else math.nan
    log.info("static aeroelastic: U = %.3f m/s, alpha = %.3f deg: %d Newton iterations in "
             "%d alpha steps, residual %.2e, tip uz %.4g m, CL %.4f, divergence ratio %.3f",
             U, alpha_deg, iterations, steps, norm, u[cores.mesh.node_sets["tip"][0], 2], CL,
             ratio)
    if check_divergence and ratio >= 1.0:
        raise StaticDivergenceError(
            f"static aeroelastic equilibrium at U = {U} m/s, alpha = {alpha_deg} deg is "
            f"statically unstable: dominant eigenvalue of K_t^-1 A_aero = {ratio:.4f} >= 1 "
            f"(U above the divergence speed)")
    return StaticSolution(alpha_deg=float(alpha_deg), U=float(U), u=u, p=p, uz=u[:, 2].copy(),
                          dp=dp, CL=float(CL), iterations=iterations, residual=norm,
                          divergence_ratio=ratio, wake_length=float(edges[-1]),
                          alpha_steps=steps)
