"""The shell model: boundary conditions, residual and tangent, and the three analyses.

- :meth:`ShellModel.modes` natural frequencies about the undeformed or a preloaded state;
- :meth:`ShellModel.static` nonlinear static solution, load stepping and Newton;
- :meth:`ShellModel.step` one time step with Newton-Raphson, a pure function of a
  :class:`ShellState`: Newmark's constant average acceleration (``rho_infinity = 1``, the
  default), the generalized-alpha method with numerical damping of the high frequencies
  (``rho_infinity < 1``) or Newmark's method with an amplitude decay factor
  (``amplitude_decay > 0``). The step itself lives in :mod:`.time_integration`, the LU
  factors of its iteration matrices and their reuse in :mod:`.linear_solve`, the state
  and its serialisation in :mod:`.state`.

Global dofs are node-major [ux, uy, uz, rx, ry, rz]. For the corotational theory the
rotational part of a displacement is the rotation vector of the finite nodal rotation; for
``linear`` and ``von_karman`` it is the small rotation.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import corotational as cr
from . import theories, time_integration
from .assembly import DOF_NAMES, ReducedAssembler
from .compiled_tangent import prepare_compiled_tangent
from .elements import check_element_shapes, local_stiffness, lumped_mass
from .errors import ConvergenceError, ShellInputError
from .linear_solve import FactorCache
from .loads import (prepare_compiled_pressure, pressure_forces, reference_pressure_forces,
                    reference_pressure_matrix)
from .parameters import parameter_error
from .rotations import rotate, rotation_matrix, rotation_vector
from .state import ShellState
from .von_karman import VonKarmanElements

THEORIES = ("corotational", "von_karman", "linear")
#: strain measure of the corotational local element: linear (small deformational
#: displacements), or with the von Karman (Green) terms of the local w (paper eq. 23-25, 27)
LOCAL_STRAINS = ("linear", "von_karman")


#: corrections below this many times eps times the element size are round-off
#: (:meth:`ShellModel._small_correction`)
ROUND_OFF_CORRECTION = 16.0


def _parse_dofs(dofs) -> np.ndarray:
    names = dofs.split() if isinstance(dofs, str) else list(dofs)
    if not names:
        raise ShellInputError("no dof names given; use any of " + " ".join(DOF_NAMES))
    unknown = [n for n in names if n not in DOF_NAMES]
    if unknown:
        raise ShellInputError(f"unknown dof name(s) {', '.join(map(repr, unknown))}; "
                              f"allowed: {' '.join(DOF_NAMES)}")
    return np.array([DOF_NAMES.index(n) for n in names])


class ShellModel:
    """Flat-shell finite-element model of a plate (6 dofs per node).

    nodes (n, 3) m; elements (m, 4) node ids, counter-clockwise seen from the side the
    positive pressure pushes towards; a triangle repeats its third node in column 4.
    ``local_strains="von_karman"`` (corotational only) adds the Green-strain terms of the
    element-frame deflections and their initial-stress matrix, both stress-stiffening
    terms of the paper's eq. 27; the default linear local element keeps the frame-rotation
    one only, which the paper finds decides the answer (its triangles have zero frame-
    normal deflections, so the extra terms act on warped quads alone).
    """

    def __init__(self, nodes, elements, thickness: float, E: float, nu: float, rho: float,
                 theory: str = "corotational", beta: float = 0.0, drill_factor: float = 1e-3,
                 local_strains: str = "linear", rho_infinity: float = 1.0,
                 amplitude_decay: float = 0.0):
        nodes = np.asarray(nodes, dtype=float)
        elements = np.asarray(elements)
        if nodes.ndim != 2 or nodes.shape[1] != 3 or len(nodes) < 3:
            raise ShellInputError(f"nodes has shape {nodes.shape}: expected (n >= 3, 3)")
        if not np.all(np.isfinite(nodes)):
            raise ShellInputError("nodes hold NaN or infinite coordinates")
        if elements.ndim != 2 or elements.shape[1] != 4 or len(elements) == 0:
            raise ShellInputError(f"elements has shape {elements.shape}: expected (m >= 1, 4)")
        if not np.issubdtype(elements.dtype, np.integer):
            raise ShellInputError("elements must hold integer node ids")
        if elements.min() < 0 or elements.max() >= len(nodes):
            raise ShellInputError(f"element node ids must lie in [0, {len(nodes) - 1}]")
        unused = np.setdiff1d(np.arange(len(nodes)), elements)
        if unused.size:
            raise ShellInputError(f"node(s) {unused[:10].tolist()} belong to no element")
        for name, value in (("thickness", thickness), ("E", E), ("rho", rho), ("nu", nu),
                            ("beta", beta), ("rho_infinity", rho_infinity),
                            ("amplitude_decay", amplitude_decay)):
            message = parameter_error(name, value)       # the ranges of parameters.py
            if message:
                raise ShellInputError(message)
        if theory not in THEORIES:
            raise ShellInputError(f"theory = {theory!r}: must be one of {', '.join(THEORIES)}")
        if local_strains not in LOCAL_STRAINS:
            raise ShellInputError(f"local_strains = {local_strains!r}: must be one of "
                                  f"{', '.join(LOCAL_STRAINS)}")
        if local_strains != "linear" and theory != "corotational":
            raise ShellInputError(f"local_strains = {local_strains!r} applies to the "
                                  f"corotational theory only (theory = {theory!r})")
        self.local_strains = local_strains

        self.nodes = nodes
        self.elements = elements.astype(np.int64)
        self.thickness, self.E, self.nu, self.rho = float(thickness), float(E), float(nu), float(rho)
        self.theory, self.beta = theory, float(beta)
        self.rho_infinity, self.amplitude_decay = float(rho_infinity), float(amplitude_decay)
        #: (alpha_m, alpha_f, beta, gamma) of the time integrator
        self.integrator = time_integration.integrator_coefficients(self.rho_infinity,
                                                                   self.amplitude_decay)
        self.n_nodes, self.n_dof = len(nodes), 6 * len(nodes)

        is_tri = self.elements[:, 3] == self.elements[:, 2]
        degenerate = is_tri & ((self.elements[:, 0] == self.elements[:, 1])
                               | (self.elements[:, 1] == self.elements[:, 2])
                               | (self.elements[:, 0] == self.elements[:, 2]))
        if degenerate.any():
            raise ShellInputError(f"element(s) {np.flatnonzero(degenerate)[:10].tolist()} "
                                  f"repeat a node other than the third")
        weights = np.where(is_tri[:, None], [1 / 3, 1 / 3, 1 / 3, 0.0], 0.25)
        X = nodes[self.elements]
        with np.errstate(invalid="ignore", divide="ignore"):
            fr0 = cr.frames(X, weights)
        bad = ~np.all(np.isfinite(fr0.R), axis=(1, 2))
        if bad.any():
            raise ShellInputError(f"degenerate element(s) {np.flatnonzero(bad)[:10].tolist()}: "
                                  f"zero area or collinear nodes")
        X_loc = np.einsum("eji,eaj->eai", fr0.R, X - fr0.centroid[:, None, :])
        check_element_shapes(X_loc[..., :2], is_tri)
        mean_normal = fr0.R[:, :, 2].sum(axis=0)
        flipped = fr0.R[:, :, 2] @ mean_normal <= 0
        if flipped.any():
            raise ShellInputError(f"inverted element(s) {np.flatnonzero(flipped)[:10].tolist()}: "
                                  f"their node order runs against the rest of the mesh")
        K_loc = local_stiffness(X_loc[..., :2], is_tri, thickness, E, nu, drill_factor)
        self.ed = theories.ElementData(self.elements, is_tri, weights, X, fr0.R, X_loc, K_loc)
        self._x_rel = self.ed.X_rel
        self._rotation_index = cr.rotation_gather_index(self.elements)
        edges = np.linalg.norm(X - np.roll(X, 1, axis=1), axis=2)
        self._element_size = float(edges[edges > 0].mean())

        mass_el = lumped_mass(X_loc[..., :2], is_tri, thickness, rho)      # (n_el, 4, 6)
        self.mass = np.bincount((6 * self.elements[:, :, None] + np.arange(6)).ravel(),
                                weights=mass_el.ravel(), minlength=self.n_dof)

        self._k_linear = None
        if theory == "linear":
            T = theories.linear_transformation(fr0.R)
            self._k_linear = (T.transpose(0, 2, 1) @ K_loc @ T)
        if theory == "corotational":              # compiled loops, where numba is installed
            prepare_compiled_pressure()
            if local_strains == "linear" and not self.beta:
                cr.prepare_compiled_residual()
                prepare_compiled_tangent()
        self._reference_pressure = (None if theory == "corotational"
                                    else reference_pressure_matrix(self.ed.X))
        self._vk = None
        if theory == "von_karman" or local_strains == "von_karman":
            self._vk = VonKarmanElements(self.ed, thickness, E, nu, drill_factor)

        self.fixed = np.zeros(self.n_dof, bool)
        self.springs = np.zeros(self.n_dof)
        self._rotational_springs = False
        self._assembler: ReducedAssembler | None = None
        self._factor_cache = FactorCache()

    # ------------------------------------------------------------------ boundary conditions
    def _node_dofs(self, node_ids, dofs) -> np.ndarray:
        node_ids = np.atleast_1d(np.asarray(node_ids))
        if node_ids.size == 0:
            raise ShellInputError("empty node set")
        if not np.issubdtype(node_ids.dtype, np.integer) or node_ids.min() < 0 \
                or node_ids.max() >= self.n_nodes:
            raise ShellInputError(f"node ids must be integers in [0, {self.n_nodes - 1}]")
        return (6 * node_ids[:, None] + _parse_dofs(dofs)[None, :]).ravel()

    def fix(self, node_ids, dofs: str = "ux uy uz rx ry rz") -> "ShellModel":
        """Fix (zero) the named dofs at the nodes."""
        self.fixed[self._node_dofs(node_ids, dofs)] = True
        self._invalidate()
        return self

    def add_springs(self, node_ids, dofs: str, k: float) -> "ShellModel":
        """Linear springs to ground: k in N/m on translations, N*m/rad on rotations."""
        if not (np.isfinite(k) and k > 0):
            raise ShellInputError(f"spring stiffness k = {k!r}: must be finite and > 0")
        np.add.at(self.springs, self._node_dofs(node_ids, dofs), float(k))
        self._rotational_springs = bool(np.any(self.springs.reshape(-1, 6)[:, 3:] != 0.0))
        self._invalidate()
        return self

    def _invalidate(self) -> None:
        self._assembler = None
        self._factor_cache.clear()

    @property
    def assembler(self) -> ReducedAssembler:
        if self._assembler is None:
            self._assembler = ReducedAssembler(self.elements, self.n_nodes, ~self.fixed)
        return self._assembler

    def rigid_body_modes_free(self) -> int:
        """Number of rigid-body motions that the supports and springs leave unrestrained."""
        centre = self.nodes.mean(axis=0)
        r = self.nodes - centre
        modes = np.zeros((6, self.n_nodes, 6))
        for i in range(3):
            modes[i, :, i] = 1.0
            axis = np.eye(3)[i]
            modes[3 + i, :, :3] = np.cross(axis, r)
            modes[3 + i, :, 3 + i] = 1.0
        modes = modes.reshape(6, -1)
        restraint = np.concatenate([modes[:, self.fixed],
                                    modes[:, self.springs > 0] * np.sqrt(self.springs[self.springs > 0])],
                                   axis=1)
        if restraint.shape[1] == 0:
            return 6
        s = np.linalg.svd(restraint / np.abs(restraint).max(), compute_uv=False)
        return int(np.sum(s < 1e-9 * max(s.max(), 1e-300))) + max(0, 6 - len(s))

    # ------------------------------------------------------------------ residual pieces
    def _gather(self, vec: np.ndarray) -> np.ndarray:
        """(n_nodes, 6) -> element vectors (n_el, 24)."""
        return vec[self.elements].reshape(len(self.elements), 24)

    def internal_forces(self, u: np.ndarray, v: np.ndarray | None = None,
                        tangent: bool = False, R: np.ndarray | None = None):
        """Internal (elastic + damping + spring) forces at displacement u (n_nodes, 6).

        Returns (f (n_dof,), k_mat (n_el,24,24) | None, k_geo (n_el,24,24) | None).
        R (n_nodes, 3, 3) overrides the nodal rotations of the corotational theory.
        """
        v_el = self._gather(v) if (v is not None and self.beta) else np.zeros((len(self.elements), 24))
        if self.theory == "corotational":
            x = self._x_rel + u[self.elements, :3]
            Rn = rotation_matrix(u[:, 3:]) if R is None else R
            fe, km, kg = theories.corotational_forces(
                self.ed, x, cr.gather_rotations(Rn, self._rotation_index), v_el, self.beta,
                tangent,
                local=self._vk if self.local_strains == "von_karman" else None)
        elif self.theory == "linear":
            fe, km, kg = theories.linear_forces(self.ed, self._gather(u), v_el, self.beta,
                                                tangent, self._k_linear)
        else:
            fe, km, kg = self._vk.forces(self._gather(u), v_el, self.beta, tangent)
        u_springs = u
        if R is not None and self._rotational_springs:
            # the rotations of u may be stale where R carries the current iterate (the
            # corotational Newton loop updates R only): the springs see R's rotations
            u_springs = u.copy()
            u_springs[:, 3:] = rotation_vector(R)
        f = self.assembler.vector(fe) + self.springs * u_springs.ravel()
        return f, km, kg

    def pressure_forces(self, u: np.ndarray, pressure: np.ndarray, tangent: bool = False):
        """Nodal forces of the nodal pressure (n_nodes,) Pa, lower minus upper.

        Corotational: along the deformed normal (follower), with its load stiffness
        -d f/d u (n_el, 24, 24). Linear and von Karman: along the initial normal, on the
        initial area (no load stiffness).
        """
        p_el = pressure[self.elements]
        n_el = len(self.elements)
        if self.theory == "corotational":
            x = self._x_rel + u[self.elements, :3]
            fe, k = pressure_forces(x, p_el, stiffness=tangent)
            k_full = None
            if tangent:
                k_full = np.zeros((n_el, 4, 6, 4, 6))
                k_full[:, :, :3, :, :3] = k.reshape(n_el, 4, 3, 4, 3)
                k_full = k_full.reshape(n_el, 24, 24)
        else:
            fe = reference_pressure_forces(self.ed.X, p_el, self.ed.normal0,
                                           self._reference_pressure)
            k_full = None
        return self.assembler.translation_vector(fe), k_full

    def _check_pressure(self, pressure) -> np.ndarray:
        if pressure is None:
            return np.zeros(self.n_nodes)
        p = np.asarray(pressure, dtype=float)
        if p.shape != (self.n_nodes,):
            raise ShellInputError(f"pressure has shape {p.shape}: expected ({self.n_nodes},)")
        if not np.all(np.isfinite(p)):
            bad = np.flatnonzero(~np.isfinite(p))
            raise ShellInputError(f"pressure is NaN or infinite at node(s) {bad[:10].tolist()}")
        return p

    def _check_forces(self, forces) -> np.ndarray:
        if forces is None:
            return np.zeros(self.n_dof)
        f = np.asarray(forces, dtype=float)
        if f.shape != (self.n_nodes, 6):
            raise ShellInputError(f"forces has shape {f.shape}: expected ({self.n_nodes}, 6)")
        if not np.all(np.isfinite(f)):
            raise ShellInputError("forces hold NaN or infinity")
        return f.ravel()

    def tangent_matrix(self, u: np.ndarray, v: np.ndarray | None = None,
                       pressure: np.ndarray | None = None, mass_coef: float = 0.0,
                       damping_coef: float = 0.0) -> sp.csc_matrix:
        """Reduced K_t + damping_coef * C + mass_coef * M at u (free dofs only)."""
        _, km, kg = self.internal_forces(u, v, tangent=True)
        material_coef = 1.0 + damping_coef * self.beta
        ke = km * material_coef + kg if material_coef != 1.0 else km + kg
        if pressure is not None and self.theory == "corotational":
            n_el = len(self.elements)
            x = self._x_rel + u[self.elements, :3]
            _, kp = pressure_forces(x, pressure[self.elements], stiffness=True)
            ke.reshape(n_el, 4, 6, 4, 6)[:, :, :3, :, :3] += kp.reshape(n_el, 4, 3, 4, 3)
        return self.assembler.matrix(ke, self.springs + mass_coef * self.mass)

    def _force_scale(self) -> float:
        """Absolute floor for residual norms, N: E h^2 times 1e-9."""
        return 1e-9 * self.E * self.thickness ** 2

    def _require_supported(self, what: str) -> None:
        n_free = self.rigid_body_modes_free()
        if n_free:
            raise ShellInputError(f"{what}: {n_free} rigid-body mode(s) are left free by the "
                                  f"supports; fix or spring-support more dofs")

    # ------------------------------------------------------------------ analyses
    def modes(self, n: int = 6, u: np.ndarray | None = None, pressure=None):
        """Natural frequencies (Hz) and shapes (n, n_nodes, 6) about u (default undeformed).

        The shapes are mass-normalised, and each has its largest-magnitude dof positive,
        so that repeated calls give the same shapes, signs included (the Lanczos
        iteration starts from a fixed vector as well). About a preloaded state (u from
        :meth:`static`, with the same pressure) the tangent includes stress stiffening and
        the follower-load stiffness; its symmetric part is used (the load stiffness of a
        follower pressure is not symmetric).
        """
        if int(n) != n or n < 1:
            raise ShellInputError(f"n = {n!r}: number of modes must be an integer >= 1")
        n = int(n)
        asm = self.assembler
        if n >= asm.n_free - 1:
            raise ShellInputError(f"n = {n}: the model has only {asm.n_free} free dofs")
        u = np.zeros((self.n_nodes, 6)) if u is None else np.asarray(u, float)
        p = self._check_pressure(pressure) if pressure is not None else None
        K = self.tangent_matrix(u, None, p)
        K = 0.5 * (K + K.T)
        m = self.mass[asm.free_ids]
        M = sp.diags(m)
        # a negative shift keeps shift-invert regular even with free rigid-body modes
        shift = -1e-3 * (K.diagonal() / m).min()
        vals, vecs = spla.eigsh(K.tocsc(), k=n, M=M, sigma=shift, which="LM",
                                v0=np.ones(asm.n_free))
        order = np.argsort(vals)
        vals, vecs = vals[order], vecs[:, order]
        peak = vecs[np.argmax(np.abs(vecs), axis=0), np.arange(n)]
        vecs = vecs * np.where(peak < 0.0, -1.0, 1.0)
        f_hz = np.sqrt(np.maximum(vals, 0.0)) / (2 * np.pi)
        shapes = np.zeros((n, self.n_dof))
        shapes[:, asm.free_ids] = vecs.T
        return f_hz, shapes.reshape(n, self.n_nodes, 6)

    def static(self, forces=None, pressure=None, steps: int = 10, tol: float = 1e-8,
               max_iterations: int = 30, u0: np.ndarray | None = None) -> np.ndarray:
        """Nonlinear static solution (n_nodes, 6) under lambda * (forces, pressure).

        forces (n_nodes, 6) keep their direction; pressure (n_nodes,) Pa, lower minus upper,
        follows the deformed normal (corotational). ``steps`` equal load increments, full
        Newton in each, an increment halved (up to 8 times) where Newton fails; raises
        :class:`ConvergenceError` with the load level reached.
        """
        f_fixed = self._check_forces(forces)
        p = self._check_pressure(pressure)
        if int(steps) != steps or steps < 1:
            raise ShellInputError(f"steps = {steps!r}: must be an integer >= 1")
        self._require_supported("static solve")
        u = np.zeros((self.n_nodes, 6)) if u0 is None else np.array(u0, dtype=float)
        R = rotation_matrix(u[:, 3:]) if self.theory == "corotational" else None
        level, increment, halvings = 0.0, 1.0 / steps, 0
        while level < 1.0 - 1e-12:
            target = min(1.0, level + increment)
            trial = self._static_increment(u, R, target, f_fixed, p, tol, max_iterations)
            if trial is None:
                halvings += 1
                if halvings > 8:
                    raise ConvergenceError(f"static solve did not converge beyond load level "
                                           f"{level:.4g} (increment {increment:.3g})",
                                           load_level=level)
                increment *= 0.5
                continue
            u, R = trial
            level = target
        return u

    def _static_increment(self, u, R, level, f_fixed, p, tol, max_iterations):
        asm = self.assembler
        u = u.copy()
        R = None if R is None else R.copy()
        p_level = level * p
        f_ref, correction = None, None
        for _ in range(max_iterations):
            f_int, km, kg = self.internal_forces(u, None, tangent=True, R=R)
            f_p, kp = self.pressure_forces(u, p_level, tangent=True)
            r = (f_int - f_p - level * f_fixed)[asm.free_ids]
            if f_ref is None:
                f_ref = max(np.abs(f_p + level * f_fixed).max(), self._force_scale())
            if not np.all(np.isfinite(r)):
                return None
            if np.abs(r).max() <= tol * f_ref or self._small_correction(correction, u, tol):
                return u, R
            ke = km + kg + (kp if kp is not None else 0.0)
            K = asm.matrix(ke, self.springs)
            try:
                du = spla.spsolve(K, -r)
            except RuntimeError:
                return None
            if not np.all(np.isfinite(du)):
                return None
            correction = np.zeros(self.n_dof)
            correction[asm.free_ids] = du
            correction = correction.reshape(self.n_nodes, 6)
            u[:, :3] += correction[:, :3]
            if R is None:
                u[:, 3:] += correction[:, 3:]
            else:
                R = rotate(correction[:, 3:], R)
                u[:, 3:] = rotation_vector(R)
        return None

    def _correction_weights(self) -> np.ndarray:
        """Weights of the free dofs in correction norms: 1 on translations, the mean
        element size (m) on rotations, as in :meth:`_small_correction`."""
        w = np.ones((self.n_nodes, 6))
        w[:, 3:] = self._element_size
        return w.reshape(-1)[self.assembler.free_ids]

    def _small_correction(self, correction, u, tol: float) -> bool:
        """Displacement criterion: the last Newton correction is below tol of the motion u.

        Static solves pass the total displacement; time steps pass the step's increment,
        since 4/dt^2 times a correction is an acceleration error.

        Rotations count times the mean element size; the floor 1e-6 h stops the test from
        demanding round-off-level corrections of a structure at rest. Needed besides the
        force criterion because a thin plate's membrane stiffness turns round-off in the
        positions into residual forces far above small applied loads.

        A correction below :data:`ROUND_OFF_CORRECTION` times the round-off of an
        element's own coordinates (eps times the element size) is accepted whatever tol
        asks: the residual cannot resolve anything finer. That round-off times the
        membrane stiffness is the residual's floor, measured on the delta wing loaded at
        alpha = 2 deg, 11 m/s: 1.3 E h eps times the element size on 8, 16 and 33
        elements (relative to the load: 2e-9 to 1.2e-8, the last on the paper's mesh,
        where the default Newton tolerance is 1e-8); below it Newton iterated to its limit
        and failed the step.
        """
        if correction is None:
            return False
        scale = self._element_size
        size = max(np.abs(u[:, :3]).max(), scale * np.abs(u[:, 3:]).max(), 1e-6 * self.thickness)
        step = max(np.abs(correction[:, :3]).max(), scale * np.abs(correction[:, 3:]).max())
        return step <= max(tol * size, ROUND_OFF_CORRECTION * np.finfo(float).eps * scale)

    # ------------------------------------------------------------------ dynamics
    def initial_state(self, u0: np.ndarray | None = None, v0: np.ndarray | None = None,
                      t0: float = 0.0) -> ShellState:
        """State at rest (or at u0, v0) with the acceleration that balances zero load."""
        z = np.zeros((self.n_nodes, 6))
        u = z.copy() if u0 is None else np.array(u0, dtype=float)
        v = z.copy() if v0 is None else np.array(v0, dtype=float)
        for name, arr in (("u0", u), ("v0", v)):
            if arr.shape != (self.n_nodes, 6) or not np.all(np.isfinite(arr)):
                raise ShellInputError(f"{name} must be a finite ({self.n_nodes}, 6) array")
        u.reshape(-1)[self.fixed] = 0.0
        v.reshape(-1)[self.fixed] = 0.0
        a = z.copy()
        if u0 is not None or v0 is not None:
            f_int, _, _ = self.internal_forces(u, v)
            free = self.assembler.free_ids
            a.reshape(-1)[free] = -f_int[free] / self.mass[free]
        return ShellState(float(t0), u, v, a, z.copy(), z.copy(), np.zeros(self.n_nodes), 0.0)

    def step(self, state: ShellState, pressure, dt: float, tol: float = 1e-6,
             max_iterations: int = 25, guess: ShellState | None = None):
        """One time step (:attr:`integrator`; Newmark beta = 1/4, gamma = 1/2 by default)
        -> (new_state, StepInfo).

        Newton starts from the unchanged-(pseudo-)acceleration predictor, or, where that
        predictor's relative residual exceeds 1, from the unchanged velocity or the
        unchanged position if either has a smaller residual (see the predictor in
        :func:`.time_integration._newmark_step`). Modified Newton with Anderson mixing of
        the corrections (:class:`.time_integration._AndersonMixing`): the iteration matrix
        of the state is reused while the residual contracts by at least 0.3 per iteration
        once three corrections are mixed, and rebuilt at the current iterate where it does
        not (or where the residual grows). Convergence: max |residual| <= tol *
        max(|load|, |inertia|, floor), or the last correction, mixed and unmixed, below tol
        of the step's increment.

        ``guess``: the new state of an earlier attempt of this step (same start state and
        dt, another pressure), as the coupling's subiterations produce after a rollback.
        Newton then starts from its displacement instead of the predictor, with the
        iteration matrix it ended with (recorded in its ``tangent_*``, normally still in the
        LU cache) instead of the start state's; see :func:`.time_integration.check_guess`
        for what is checked. Where Newton fails from the guess, the step is solved again
        without it (StepInfo's newton_iterations then counts both attempts). The result is
        a pure function of (state, pressure, dt, tol, guess); without a guess it is the
        cold step, bit for bit.
        Raises ConvergenceError; never returns NaN. ``state`` and ``guess`` are not modified.
        """
        return time_integration.step(self, state, pressure, dt, tol, max_iterations, guess)

    # ------------------------------------------------------------------ outputs
    def displacements(self, state: ShellState) -> np.ndarray:
        """(n_nodes, 6) displacements of a state."""
        return state.u

    def energies(self, state: ShellState) -> tuple[float, float]:
        """(kinetic, strain) energy in J; strain energy of the local elements plus springs."""
        kinetic = 0.5 * float(np.sum(self.mass * state.v.ravel() ** 2))
        return kinetic, self.strain_energy(state.u)

    def strain_energy(self, u: np.ndarray) -> float:
        if self.theory == "corotational":
            x = self._x_rel + u[self.elements, :3]
            Rn = rotation_matrix(u[:, 3:])[self.elements]
            d = cr.kinematics(x, Rn, self.ed.X_loc, self.ed.R0, self.ed.weights, jacobian=False).d_loc
            if self.local_strains == "von_karman":
                elastic = self._vk.local_strain_energy(d)
            else:
                elastic = 0.5 * np.einsum("ei,eij,ej->", d, self.ed.K_loc, d)
        elif self.theory == "linear":
            q = self._gather(u)
            elastic = 0.5 * np.einsum("ei,eij,ej->", q, self._k_linear, q)
        else:
            elastic = self._vk.strain_energy(self._gather(u))
        return float(elastic + 0.5 * np.sum(self.springs * u.ravel() ** 2))
