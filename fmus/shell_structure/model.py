"""The shell model: boundary conditions, residual and tangent, and the three analyses.

- :meth:`ShellModel.modes` natural frequencies about the undeformed or a preloaded state;
- :meth:`ShellModel.static` nonlinear static solution, load stepping and Newton;
- :meth:`ShellModel.step` one time step with Newton-Raphson, a pure function of a
  :class:`ShellState`: Newmark's constant average acceleration (``rho_infinity = 1``, the
  default) or the generalized-alpha method with numerical damping of the high frequencies
  (``rho_infinity < 1``).

Global dofs are node-major [ux, uy, uz, rx, ry, rz]. For the corotational theory the
rotational part of a displacement is the rotation vector of the finite nodal rotation; for
``linear`` and ``von_karman`` it is the small rotation.
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import corotational as cr
from . import theories
from .assembly import DOF_NAMES, ReducedAssembler
from .compiled_tangent import prepare_compiled_tangent
from .elements import check_element_shapes, local_stiffness, lumped_mass
from .errors import ConvergenceError, ShellInputError
from .loads import (prepare_compiled_pressure, pressure_forces, reference_pressure_forces,
                    reference_pressure_matrix)
from .parameters import parameter_error
from .rotations import rotation_matrix, rotation_vector
from .von_karman import VonKarmanElements

log = logging.getLogger(__name__)

THEORIES = ("corotational", "von_karman", "linear")
#: strain measure of the corotational local element: linear (small deformational
#: displacements), or with the von Karman (Green) terms of the local w (paper eq. 23-25, 27)
LOCAL_STRAINS = ("linear", "von_karman")


@dataclass(frozen=True)
class ShellState:
    """Everything a time step needs; a copy is an exact checkpoint.

    u, v, a: (n_nodes, 6) displacement (rotation vector for rotations), velocity (angular
    velocity, spatial) and acceleration. ``tangent_*`` record the configuration at which the
    iteration matrix of the modified Newton method was formed, so a restored state reuses
    (or rebuilds) exactly the same matrix and repeats a step bit for bit.
    """

    t: float
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tangent_u: np.ndarray
    tangent_v: np.ndarray
    tangent_p: np.ndarray
    tangent_dt: float = 0.0          # 0: no iteration matrix yet
    #: the generalized-alpha pseudo-acceleration (n_nodes, 6); None where it equals ``a``
    #: (Newmark's average acceleration, rho_infinity = 1, and every initial state)
    a_hat: np.ndarray | None = None


#: corrections below this many times eps times the element size are round-off
#: (:meth:`ShellModel._small_correction`)
ROUND_OFF_CORRECTION = 16.0

STATE_FIELDS = ("t", "u", "v", "a", "tangent_u", "tangent_v", "tangent_p", "tangent_dt")


def state_to_arrays(state: ShellState) -> dict[str, np.ndarray]:
    """Flat dict of numpy arrays (for np.savez without pickle); ``a_hat`` is ``a`` where
    unset, so that every state has the same entries."""
    arrays = {name: np.array(getattr(state, name), dtype=float) for name in STATE_FIELDS}
    arrays["a_hat"] = np.array(pseudo_acceleration(state), dtype=float)
    return arrays


def pseudo_acceleration(state: ShellState) -> np.ndarray:
    """The state's generalized-alpha pseudo-acceleration (its acceleration where unset)."""
    return state.a if state.a_hat is None else state.a_hat


def state_from_arrays(arrays, n_nodes: int | None = None) -> ShellState:
    """Inverse of :func:`state_to_arrays`, with shape checks (a state saved before
    ``a_hat`` existed, without it, is Newmark's, whose pseudo-acceleration is ``a``)."""
    missing = [k for k in STATE_FIELDS if k not in arrays]
    if missing:
        raise ShellInputError(f"shell state lacks {', '.join(missing)}")
    values = {k: np.array(arrays[k], dtype=float) for k in STATE_FIELDS}
    n = values["u"].shape[0] if n_nodes is None else n_nodes
    for k in ("u", "v", "a", "tangent_u", "tangent_v"):
        if values[k].shape != (n, 6):
            raise ShellInputError(f"shell state field {k} has shape {values[k].shape}, "
                                  f"expected ({n}, 6)")
    if values["tangent_p"].shape != (n,):
        raise ShellInputError(f"shell state field tangent_p has shape "
                              f"{values['tangent_p'].shape}, expected ({n},)")
    for k in ("t", "tangent_dt"):
        if values[k].shape != ():
            raise ShellInputError(f"shell state field {k} must be a scalar")
        values[k] = float(values[k])
    if "a_hat" in arrays:
        values["a_hat"] = np.array(arrays["a_hat"], dtype=float)
        if values["a_hat"].shape != (n, 6):
            raise ShellInputError(f"shell state field a_hat has shape "
                                  f"{values['a_hat'].shape}, expected ({n}, 6)")
    for k, val in values.items():
        if not np.all(np.isfinite(val)):
            raise ShellInputError(f"shell state field {k} holds NaN or infinity")
    return ShellState(**values)


@dataclass(frozen=True)
class StepInfo:
    newton_iterations: int
    converged: bool
    residual: float                 # relative residual at the last evaluation: the final
                                    # iterate's, or where a negligible correction ended the
                                    # iteration, the iterate's before that correction
    refactorizations: int


class _SinglePrecisionLU:
    """A float32 SuperLU factor that solves float64 right-hand sides (n,) -> (n,); with
    ``order`` the factor is of the symmetrically permuted K[order][:, order]."""

    def __init__(self, lu, order: np.ndarray | None = None):
        self.lu, self.order = lu, order

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        if self.order is None:
            return self.lu.solve(rhs.astype(np.float32)).astype(np.float64)
        x = np.empty(len(rhs))
        x[self.order] = self.lu.solve(rhs[self.order].astype(np.float32))
        return x


class _PatternOrdering:
    """The fill-reducing ordering of one sparsity pattern, found once.

    SuperLU computes its minimum-degree ordering on A + A^T at every factorization: about
    a sixth of the 12 ms a float32 factor of the paper's wing takes. The iteration matrix
    keeps one pattern for the whole run, so the ordering SuperLU chose the first time is
    kept, K is permuted with it (a gather of its data through a precomputed index) and
    factored in its natural order: the same fill, 2 ms less per factorization.
    """

    def __init__(self, K: sp.csc_matrix, lu) -> None:
        n = K.shape[0]
        self.order = np.argsort(lu.perm_c)
        # where each entry of the permuted matrix comes from in K.data
        tagged = sp.csc_matrix((np.arange(1, K.nnz + 1, dtype=np.float64), K.indices,
                                K.indptr), shape=(n, n))
        permuted = tagged[self.order][:, self.order].tocsc()
        permuted.sort_indices()
        self.indices, self.indptr = permuted.indices, permuted.indptr
        self.source = permuted.data.astype(np.int64) - 1

    def permute(self, K: sp.csc_matrix) -> sp.csc_matrix:
        n = K.shape[0]
        return sp.csc_matrix((K.data[self.source].astype(np.float32), self.indices,
                              self.indptr), shape=(n, n))


#: orderings of the patterns seen (a model's iteration matrices share one): key -> ordering
_ORDERINGS: OrderedDict = OrderedDict()


def _pattern_key(K: sp.csc_matrix) -> tuple:
    return (K.shape, K.nnz, hash(K.indptr.tobytes()), hash(K.indices.tobytes()))


#: largest relative error (max norm) of a single-precision solve, estimated by one step of
#: iterative refinement, for which the float32 factor is kept
SINGLE_PRECISION_ERROR = 1e-4


def _single_precision_factor(K: sp.csc_matrix) -> _SinglePrecisionLU | None:
    """Float32 LU of K (symmetric mode), or None where it is too inaccurate or fails."""
    probe = np.cos(0.7 * np.arange(K.shape[0])) + 1.5     # deterministic, of one sign
    options = dict(diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    key = _pattern_key(K) if K.has_sorted_indices else None
    ordering = _ORDERINGS.get(key) if key is not None else None
    try:
        if ordering is None:
            lu = _SinglePrecisionLU(spla.splu(K.astype(np.float32),
                                              permc_spec="MMD_AT_PLUS_A", **options))
            if key is not None:
                # the first factor of a pattern only finds its ordering: every factor is
                # then formed alike, so a step gives the same bits whether or not the
                # process has factored this pattern before (a resumed run repeats)
                ordering = _ORDERINGS[key] = _PatternOrdering(K, lu.lu)
                while len(_ORDERINGS) > 4:
                    _ORDERINGS.popitem(last=False)
        if ordering is not None:
            lu = _SinglePrecisionLU(spla.splu(ordering.permute(K), permc_spec="NATURAL",
                                              **options), ordering.order)
    except RuntimeError:
        return None
    x = lu.solve(probe)
    error = np.abs(lu.solve(probe - K @ x)).max() / np.abs(x).max()
    return lu if np.isfinite(error) and error < SINGLE_PRECISION_ERROR else None


#: largest error of the symmetric-mode factor's solve of a probe of ones (K x = 1) that
#: is taken for round-off rather than a breakdown of its diagonal pivots
SYMMETRIC_MODE_ERROR = 1e-6


def factorize(K: sp.csc_matrix, single: bool = False):
    """LU of an iteration matrix; with ``single``, in single precision where that is
    accurate enough.

    The Newmark iteration matrix is symmetric up to the small follower-load and
    geometric asymmetries and has a strong diagonal, so SuperLU's symmetric mode (minimum
    degree on A + A^T, diagonal pivots) is tried first: about half the fill of the default
    COLAMD ordering and a 40 % faster solve on the wing. A factor that breaks down
    (its solve of a probe errs by more than SYMMETRIC_MODE_ERROR, or SuperLU fails)
    falls back to the default, pivoting factorization. That bound catches a failed
    diagonal pivot, not round-off: on the static tangent of the wing at 4 deg and 25 m/s
    (no mass term, condition number of order 1e9) the symmetric factor errs by 4.5e-8
    and the pivoting one by 9.0e-8, with 70 % more fill (a bound of 1e-8 used to reject
    the better factor there).

    The factor only drives the modified Newton iteration (convergence is judged on the
    float64 residual), and a stale matrix already errs by far more than single precision
    does on a well-conditioned Newmark matrix (K + 4/dt^2 M). So with ``single`` the float32
    factor, about 40 % cheaper to form and 25 % cheaper to apply (half the memory
    traffic), is used where one step of iterative refinement estimates its solve error
    below SINGLE_PRECISION_ERROR; otherwise (ill-conditioned matrices, e.g. a long dt)
    float64. Not for a linear theory, whose exact matrix ends a step in one solve.
    """
    if single:
        lu = _single_precision_factor(K)
        if lu is not None:
            return lu
    try:
        lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options=dict(SymmetricMode=True))
        probe = np.ones(K.shape[0])
        error = np.abs(K @ lu.solve(probe) - probe).max()
        if np.isfinite(error) and error < SYMMETRIC_MODE_ERROR:
            return lu
    except RuntimeError:
        pass
    return spla.splu(K, permc_spec="COLAMD")


class _AndersonMixing:
    """Anderson acceleration of the modified Newton iteration (Walker & Ni 2011, SINUM 49).

    With a stale iteration matrix K_s the correction g = -K_s^{-1} r is a fixed-point map
    whose contraction is poor where the tangent has changed since K_s was formed (at large
    amplitude the membrane-bending coupling turns with the slope). Anderson mixing applies
    the combination of the last corrections that minimises the weighted norm of g; on a
    linear map that is GMRES preconditioned by K_s, for a few vector operations per
    iteration. Convergence is still judged on the true residual.

    weights (n_free,) scale the dofs in the least-squares norm (rotations against
    translations); depth is the number of correction differences kept.
    """

    def __init__(self, weights: np.ndarray, depth: int = 5):
        self.weights, self.depth = weights, depth
        # ring buffers of the last differences; their order does not matter to the fit
        self._dg = np.empty((depth, len(weights)))
        self._dx = np.empty((depth, len(weights)))
        self.reset()

    def reset(self) -> None:
        """Forget the history (the fixed-point map changes with a new matrix)."""
        self.mixed = 0              # number of correction differences the last step combined
        self._next = 0
        self._g = None
        self._step = None

    def step(self, g: np.ndarray) -> np.ndarray:
        """Modified-Newton correction g (n_free,) at the current iterate -> the correction
        to apply (g itself on the first call after a reset)."""
        step = g
        if self._g is not None:
            np.subtract(g, self._g, out=self._dg[self._next])
            self._dx[self._next] = self._step
            self._next = (self._next + 1) % self.depth
            self.mixed = min(self.mixed + 1, self.depth)
            dg, dx = self._dg[:self.mixed], self._dx[:self.mixed]
            wdg = dg * self.weights
            # least squares min |w (g - dg^T gamma)| through its small normal equations
            gram = wdg @ wdg.T
            gamma = np.linalg.lstsq(gram, wdg @ (self.weights * g), rcond=1e-12)[0]
            step = g - gamma @ (dx + dg)
        self._g, self._step = g, step
        return step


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
                 local_strains: str = "linear", rho_infinity: float = 1.0):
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
                            ("beta", beta), ("rho_infinity", rho_infinity)):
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
        self.rho_infinity = float(rho_infinity)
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
        self._factor_cache: OrderedDict = OrderedDict()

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
        asm = self.assembler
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
                R = rotation_matrix(correction[:, 3:]) @ R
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

    @property
    def integrator(self) -> tuple[float, float, float, float]:
        """(alpha_m, alpha_f, beta, gamma) of the generalized-alpha method for
        ``rho_infinity`` (Chung & Hulbert, J. Appl. Mech. 60, 1993): second-order accurate,
        with spectral radius rho_infinity at infinite frequency. rho_infinity = 1 is
        Newmark's average acceleration (alpha_m = alpha_f = 1/2, beta = 1/4, gamma = 1/2).
        """
        r = self.rho_infinity
        alpha_m, alpha_f = (2.0 * r - 1.0) / (r + 1.0), r / (r + 1.0)
        gamma = 0.5 + alpha_f - alpha_m
        return alpha_m, alpha_f, 0.25 * (gamma + 0.5) ** 2, gamma

    def _newmark_coefficients(self, dt: float) -> tuple[float, float]:
        """(d a/d u, d v/d u) of the step's end state: the mass and damping coefficients of
        the iteration matrix; (4/dt^2, 2/dt) for the average acceleration."""
        if self.rho_infinity == 1.0:
            return 4.0 / dt**2, 2.0 / dt
        alpha_m, alpha_f, beta_n, gamma = self.integrator
        return (1.0 - alpha_m) / ((1.0 - alpha_f) * beta_n * dt**2), gamma / (beta_n * dt)

    def _iteration_matrix(self, u, v, p, dt):
        """LU of K_t + c_v C + c_a M at (u, v, p), c_a and c_v of
        :meth:`_newmark_coefficients`; cached by the exact arguments."""
        key = (u.tobytes(), v.tobytes(), p.tobytes(), float(dt))
        lu = self._factor_cache.get(key)
        if lu is not None:
            self._factor_cache.move_to_end(key)
            return lu
        mass_coef, damping_coef = self._newmark_coefficients(dt)
        K = self.tangent_matrix(u, v, p, mass_coef=mass_coef, damping_coef=damping_coef)
        # single precision where Newton iterates anyway: the nonlinear theories
        lu = factorize(K, single=self.theory != "linear")
        self._factor_cache[key] = lu
        while len(self._factor_cache) > 4:
            self._factor_cache.popitem(last=False)
        return lu

    def step(self, state: ShellState, pressure, dt: float, tol: float = 1e-6,
             max_iterations: int = 25, guess: ShellState | None = None):
        """One time step (:attr:`integrator`; Newmark beta = 1/4, gamma = 1/2 by default)
        -> (new_state, StepInfo).

        Newton starts from the unchanged-(pseudo-)acceleration predictor, or, where that
        predictor's relative residual exceeds 1, from the unchanged velocity or the
        unchanged position if either has a smaller residual (see the predictor below).
        Modified Newton with Anderson mixing of the corrections (:class:`_AndersonMixing`):
        the iteration matrix of the state is reused while the residual contracts by at least
        0.3 per iteration once three corrections are mixed, and rebuilt at the current
        iterate where it does not (or where the residual grows). Convergence:
        max |residual| <= tol * max(|load|, |inertia|, floor), or the last correction, mixed
        and unmixed, below tol of the step's increment.

        ``guess``: the new state of an earlier attempt of this step (same start state and
        dt, another pressure), as the coupling's subiterations produce after a rollback.
        Newton then starts from its displacement instead of the predictor, with the
        iteration matrix it ended with (recorded in its ``tangent_*``, normally still in the
        LU cache) instead of the start state's; see :meth:`_check_guess` for what is
        checked. Where Newton fails from the guess, the step is solved again without it
        (StepInfo's newton_iterations then counts both attempts). The result is
        a pure function of (state, pressure, dt, tol, guess); without a guess it is the
        cold step, bit for bit.
        Raises ConvergenceError; never returns NaN. ``state`` and ``guess`` are not modified.
        """
        if not (np.isfinite(dt) and dt > 0):
            raise ShellInputError(f"dt = {dt!r}: must be finite and > 0")
        p = self._check_pressure(pressure)
        if guess is None:
            return self._newmark_step(state, p, dt, tol, max_iterations, None)
        self._check_guess(guess, state, dt)
        try:
            return self._newmark_step(state, p, dt, tol, max_iterations, guess)
        except ConvergenceError as err:
            log.info("step at t = %.6g s: warm start failed (%s); solving from the predictor",
                     state.t, err)
            failed_iterations = err.iterations or 0
        new_state, info = self._newmark_step(state, p, dt, tol, max_iterations, None)
        return new_state, replace(info,
                                  newton_iterations=info.newton_iterations + failed_iterations)

    def _newmark_step(self, state: ShellState, p: np.ndarray, dt: float, tol: float,
                      max_iterations: int, guess: ShellState | None):
        """:meth:`step` with checked inputs; p (n_nodes,) Pa."""
        asm = self.assembler
        free = asm.free_ids
        u_n, v_n, a_n = state.u, state.v, state.a
        if self.theory == "corotational":
            R_n = rotation_matrix(u_n[:, 3:])
            R_n_t = np.ascontiguousarray(R_n.transpose(0, 2, 1))   # a transposed view
                                                                  # would slow each product
        c_a = 4.0 / dt**2
        average = self.rho_infinity == 1.0          # Newmark's average acceleration
        if not average:
            # generalized alpha in the form of Arnold & Bruls (Multibody Syst. Dyn. 18, 2007),
            # valid on the rotation group: equilibrium at the step's end, the update
            # through the pseudo-acceleration a_hat,
            #   delta = dt v_n + dt^2 ((1/2 - beta) a_hat_n + beta a_hat),
            #   v = v_n + dt ((1 - gamma) a_hat_n + gamma a_hat),
            #   (1 - alpha_m) a_hat + alpha_m a_hat_n = (1 - alpha_f) a + alpha_f a_n
            alpha_m, alpha_f, beta_n, gamma = self.integrator
            ah_n = pseudo_acceleration(state)
            ah_known = dt * v_n + (0.5 - beta_n) * dt**2 * ah_n
            v_known = v_n + (1.0 - gamma) * dt * ah_n

        corotational = self.theory == "corotational"

        def end_state(delta):
            """(a, v, u, a_hat) at the step's end for the increment delta (the
            integrator's update; u's rotation vectors are left at u_n's for the
            corotational theory, which carries the rotations in R; a_hat None for the
            average acceleration)."""
            a_hat = None
            if average:
                a = c_a * (delta - dt * v_n) - a_n
                v = v_n + 0.5 * dt * (a_n + a)
            else:
                a_hat = (delta - ah_known) / (beta_n * dt**2)
                a = ((1.0 - alpha_m) * a_hat + alpha_m * ah_n - alpha_f * a_n) / (1.0 - alpha_f)
                v = v_known + gamma * dt * a_hat
            if corotational:
                u = np.concatenate([u_n[:, :3] + delta[:, :3], u_n[:, 3:]], axis=1)
            else:
                u = u_n + delta
            return a, v, u, a_hat

        def residual(a, v, u, R):
            """(free-dof residual, its norm relative to max(|load|, |inertia|, floor))."""
            if corotational:
                f_int, _, _ = self.internal_forces(u, v, R=R)
            else:
                f_int, _, _ = self.internal_forces(u, v)
            f_p, _ = self.pressure_forces(u, p)
            inertia = self.mass * a.ravel()
            r = (inertia + f_int - f_p)[free]
            scale = max(np.abs(f_p[free]).max(), np.abs(inertia[free]).max(), self._force_scale())
            return r, np.abs(r).max() / scale

        first = None                    # the first iterate's residual, where already known
        if guess is None:
            # predictor: unchanged (pseudo-)acceleration
            delta = dt * v_n + 0.5 * dt**2 * (a_n if average else ah_n)
            delta.reshape(-1)[self.fixed] = 0.0
            if corotational:
                # rotations are updated multiplicatively, R <- exp(spin(d)) R, the
                # parametrisation of the tangent; delta[:, 3:] is then the rotation vector
                # of the step's incremental rotation R R_n^T
                R = rotation_matrix(delta[:, 3:]) @ R_n
            first = residual(*end_state(delta)[:3], R if corotational else None)
            if first[1] > 1.0:
                # the predictor's residual exceeds the load and inertia themselves: the
                # unchanged acceleration carries the undamped high-frequency content the
                # average acceleration keeps (membrane and drilling modes far above 1/dt,
                # in a large LCO). Also try the unchanged velocity and the unchanged
                # position, and start from the smallest residual of the three (on the
                # 16-element wing in its LCO at 28 m/s: 3e3, then about 1; the first
                # Newton pass's iterations 13.7 -> 7.2, refactorizations 3.7 -> 1.3, no
                # discarded steps instead of one in 18)
                for candidate in (dt * v_n, np.zeros_like(v_n)):
                    candidate.reshape(-1)[self.fixed] = 0.0
                    R_c = rotation_matrix(candidate[:, 3:]) @ R_n if corotational else None
                    trial = residual(*end_state(candidate)[:3], R_c)
                    if trial[1] < first[1]:
                        delta, R, first = candidate, R_c, trial
            if state.tangent_dt == dt:
                ref = (state.tangent_u, state.tangent_v, state.tangent_p)
            else:
                ref = (u_n, v_n, p)
        else:
            delta = guess.u - u_n
            if corotational:
                R = rotation_matrix(guess.u[:, 3:])
                delta[:, 3:] = rotation_vector(R @ R_n_t)
            delta.reshape(-1)[self.fixed] = 0.0
            ref = (guess.tangent_u, guess.tangent_v, guess.tangent_p)
        lu = self._iteration_matrix(*ref, dt)
        refactorizations = 0
        prev_norm = np.inf
        iterations = 0
        last_correction = last_newton_correction = None
        anderson = _AndersonMixing(self._correction_weights())
        while True:
            a, v, u, a_hat = end_state(delta)
            if (self._small_correction(last_correction, delta, tol)
                    and self._small_correction(last_newton_correction, delta, tol)):
                # accepted whatever its residual, so that residual is not evaluated
                break
            if first is not None:
                (r, norm), first = first, None
            else:
                r, norm = residual(a, v, u, R if corotational else None)
            if not np.isfinite(norm):
                raise ConvergenceError(f"step at t = {state.t:.6g} s: residual is not finite",
                                       iterations=iterations)
            log.debug("t = %.6g s, Newton %d: relative residual %.3e", state.t, iterations, norm)
            if norm <= tol:
                break
            if iterations >= max_iterations:
                raise ConvergenceError(f"step at t = {state.t:.6g} s, dt = {dt:.3g} s: Newton did "
                                       f"not converge in {iterations} iterations (relative "
                                       f"residual {norm:.3g} > {tol:.3g})", iterations=iterations)
            # a stale matrix is kept while the residual contracts by 0.3 per iteration, or
            # worse only until Anderson mixing has three corrections to combine: one slow
            # iteration is typical after the first correction, and mixing mends it at a
            # fraction of the cost of a new matrix
            if iterations > 0 and (norm > prev_norm or (norm > 0.3 * prev_norm
                                                        and anderson.mixed >= 2)):
                u_here = u.copy()
                if corotational:
                    u_here[:, 3:] = rotation_vector(R)
                ref = (u_here, v, p)
                lu = self._iteration_matrix(u_here, v, p, dt)
                refactorizations += 1
                anderson.reset()
            newton_correction = lu.solve(-r)
            # the displacement criterion asks both the applied (mixed) correction and the
            # plain modified-Newton one to be negligible
            last_newton_correction = np.zeros(self.n_dof)
            last_newton_correction[free] = newton_correction
            last_newton_correction = last_newton_correction.reshape(self.n_nodes, 6)
            correction = np.zeros(self.n_dof)
            correction[free] = anderson.step(newton_correction)
            correction = correction.reshape(self.n_nodes, 6)
            last_correction = correction
            if corotational:
                delta[:, :3] += correction[:, :3]
                R = rotation_matrix(correction[:, 3:]) @ R
                delta[:, 3:] = rotation_vector(R @ R_n_t)
            else:
                delta = delta + correction
            prev_norm = norm
            iterations += 1
        if corotational:
            u[:, 3:] = rotation_vector(R)
        new_state = ShellState(state.t + dt, u, v, a, ref[0], ref[1], ref[2], float(dt),
                               None if average else a_hat)
        return new_state, StepInfo(iterations, True, float(norm), refactorizations)

    def _check_guess(self, guess, state: ShellState, dt: float) -> None:
        """Refuse a warm start that cannot be an earlier attempt of this step.

        Checked: the type, the shapes, finite values, the end time state.t + dt (bitwise,
        as a step computes it) and the iteration matrix's dt. Not checked (it would need the
        start state inside the guess): that the attempt started from this very state; a
        guess from another start state is still a valid first iterate, only a worse one.
        """
        if not isinstance(guess, ShellState):
            raise ShellInputError(f"guess is a {type(guess).__name__}: expected the "
                                  f"ShellState an earlier attempt of this step returned")
        for name in ("u", "v", "a", "tangent_u", "tangent_v"):
            shape = np.shape(getattr(guess, name))
            if shape != (self.n_nodes, 6):
                raise ShellInputError(f"guess.{name} has shape {shape}: expected "
                                      f"({self.n_nodes}, 6)")
        if np.shape(guess.tangent_p) != (self.n_nodes,):
            raise ShellInputError(f"guess.tangent_p has shape {np.shape(guess.tangent_p)}: "
                                  f"expected ({self.n_nodes},)")
        if guess.t != state.t + dt:
            raise ShellInputError(f"guess.t = {guess.t!r} s: a guess must end where this step "
                                  f"ends, state.t + dt = {state.t + dt!r} s (an attempt of "
                                  f"another step, or of another dt)")
        if guess.tangent_dt != dt:
            raise ShellInputError(f"guess.tangent_dt = {guess.tangent_dt!r} s: its iteration "
                                  f"matrix must be for this step's dt = {dt!r} s")
        if not (np.all(np.isfinite(guess.u)) and np.all(np.isfinite(guess.tangent_u))
                and np.all(np.isfinite(guess.tangent_v))
                and np.all(np.isfinite(guess.tangent_p))):
            raise ShellInputError("guess holds NaN or infinity")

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
