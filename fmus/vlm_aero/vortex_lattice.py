"""The vortex-lattice model: steady solution and the pure unsteady step (paper eq. 37).

Each step, at t_(n+1) = t_n + dt with speed U:

1. shed and convect — every wake row moves U·dt downstream (its length is kept, so rows
   shed at another speed keep their geometry), a new row of length U·dt carrying the
   trailing-edge circulation Γ_TE^n is put behind the trailing edge, and rows whose leading
   side is ``wake_chords`` root chords or more behind the shedding line are dropped;
2. solve A_b Γ^(n+1) = w_required − A_w Γ_w with the factored A_b, where the boundary
   condition (eq. 36) asks the rings to induce at each collocation point

       w_required = −U (α − ∂u_z/∂x) + ∂u_z/∂t,

   i.e. no flow through the surface z = u_z(x, y, t) of a wing in the free stream
   (U, 0, Uα). (Eq. 36 of the paper writes the same condition for ∂Φ/∂z with the opposite
   sign convention for α and Φ; with ours, α > 0 gives lift > 0.)
3. loads from the linearised unsteady Bernoulli equation (:mod:`loads`), with
   ∂Γ/∂t = (Γ^(n+1) − Γ^n)/dt.

Γ_TE^n convected at the start of the next step makes the trailing-edge segment carry
Γ_TE^(n+1) − Γ_TE^n: the shed starting vorticity of Katz & Plotkin (2001) §13.8.

The wake term A_w Γ_w (``wake_model``):

- ``"table"`` (default): the planar wake is a sum of semi-infinite horseshoes, one per
  spanwise row edge, whose influence R(s) depends on the edge's offset s only; R is
  tabulated once per lattice (about 100 offsets, 23 MB and 1 s for the paper's 30 x 30
  lattice) and interpolated (:mod:`wake`). The cost per step is the same for any history
  of step sizes and speeds (speed changes, odd or halved steps) and no more than the
  product with a regular-pattern A_w. R is interpolated within TABLE_TOL (checked when
  the table is built; 9e-9 measured on the paper's lattice), and CL over speed changes,
  odd and halved steps agrees with the exact rebuild to about 1e-11 (tests/test_vlm_wake.py,
  benchmarks/vlm_step.py).
- ``"exact"``: A_w assembled from the row edges, cached keyed on their exact bytes. While
  U and dt are constant the offsets repeat bit for bit and A_w is built once; any other
  history rebuilds it every step until the irregular rows have left. The reference.

Within one step the wake term depends on the state and U·dt only, not on the inputs
slope, vz, alpha: it is kept for the latest (state, U·dt), so a master repeating a step
from the same state with other inputs (coupling subiterations) skips it.

Sizes are bounded: a speed and step whose rows U·dt would fill the wake with more than
:data:`MAX_WAKE_ROWS` rows are refused with :class:`VlmInputError`.
"""

from __future__ import annotations

import logging
import math
import time as _time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .errors import VlmInputError
from .influence import bound_influence, steady_influence, wake_influence
from .lattice import Lattice, build_lattice, delta_wing_corners, trapezoidal_wing_corners
from .loads import integrate_loads, pressure_jump
from .state import (AeroState, StepInputs, StepOutputs, finite, finite_array,
                    finite_positive, state_from_arrays, state_to_arrays)
from .wake import WakeTable, edge_strengths, shedding_distance

logger = logging.getLogger(__name__)

#: default vortex core radius as a fraction of the reference chord (see :mod:`biot_savart`)
CORE_FRACTION = 1e-6
#: "infinite" steady wake length as a multiple of the planform size
_INFINITE_WAKE = 1e6
#: most wake rows a speed and step may imply (wake length / (U·dt)); beyond, the state,
#: its copies and the shedding would grow without useful accuracy (rows far shorter than
#: a panel), so :meth:`VortexLattice.initial_state` and :meth:`VortexLattice.step` refuse
MAX_WAKE_ROWS = 10000
#: wake models of :class:`VortexLattice` (see the module docstring)
WAKE_MODELS = ("table", "exact")
#: wake table: node spacing in ln(1 + s/s_ref), Lagrange degree, and the interpolation
#: error (relative, per offset) checked when the table is built; du is halved (at most
#: twice) until the check passes
TABLE_DU = 0.1
TABLE_ORDER = 7
TABLE_TOL = 1e-7
#: the table covers offsets up to this many wake lengths (rows of a longer U·dt are
#: evaluated directly, so the table stays below about 40 MB for the paper's lattice)
TABLE_WAKE_LENGTHS = 100.0
#: largest exact A_w (wake_model "exact") assembled, bytes
MAX_EXACT_WAKE_BYTES = 1 << 30
_WAKE_TERMS_KEPT = 2
#: factored steady systems kept (one per wake length, most recently used)
STEADY_CACHE_SIZE = 4


@dataclass(frozen=True)
class SteadySolution:
    """Steady loads (moments as in :class:`loads.Loads`)."""

    CL: float                   # on the lattice area (for the delta wing: c·b/2)
    lift: float                 # N
    dp: np.ndarray              # (n_panels,) Pa, p_lower − p_upper
    gamma: np.ndarray           # (n_panels,) m²/s
    pitching_moment: float      # N·m
    rolling_moment: float       # N·m


class VortexLattice:
    """Planar vortex-ring lattice with a planar wake, stepped one step at a time.

    Build once (A_b assembled and LU-factored here), then call :meth:`steady`, or
    :meth:`initial_state` and :meth:`step`. ``corners`` (n_chord+1, n_span+1, 2 or 3), m,
    as in :func:`lattice.build_lattice`. ``symmetric`` mirrors the wing in y = 0 (the
    paper's wing is mounted on the tunnel wall at its root). ``wake_chords``: wake length
    in reference (root) chords. ``core_radius`` defaults to 1e-6 reference chords.
    ``wake_model`` is ``"table"`` or ``"exact"`` (module docstring); ``wake_cache_size``
    is the number of exact A_w patterns kept by :meth:`wake_matrix`.
    """

    def __init__(self, corners: np.ndarray, *, wake_chords: float = 4.0,
                 symmetric: bool = False, reference_chord: float | None = None,
                 moment_reference: tuple[float, float] = (0.0, 0.0),
                 core_radius: float | None = None, wake_cache_size: int = 4,
                 wake_model: str = "table") -> None:
        t0 = _time.perf_counter()
        self.lattice: Lattice = build_lattice(corners, symmetric=symmetric,
                                              reference_chord=reference_chord,
                                              moment_reference=moment_reference)
        self.wake_chords = finite_positive("wake_chords", wake_chords)
        self.wake_length = self.wake_chords * self.lattice.reference_chord
        self.core_radius = (CORE_FRACTION * self.lattice.reference_chord if core_radius is None
                            else finite_positive("core_radius", core_radius))
        if isinstance(wake_cache_size, bool) or int(wake_cache_size) < 1:
            raise VlmInputError(f"wake_cache_size = {wake_cache_size!r}: must be >= 1")
        self._wake_cache_size = int(wake_cache_size)
        if wake_model not in WAKE_MODELS:
            raise VlmInputError(f"wake_model = {wake_model!r}: must be one of {WAKE_MODELS}")
        self.wake_model = wake_model
        self._wake_table: WakeTable | None = None
        # latest wake terms: key bytes -> (edges, wake_gamma, upwash); two entries keep the
        # first substep's term when a master repeats a step of several substeps
        self._wake_terms: OrderedDict[bytes, tuple[np.ndarray, ...]] = OrderedDict()
        self.wake_term_reuses = 0       # steps that reused the wake term (diagnostic)
        self._wake_cache: OrderedDict[bytes, np.ndarray] = OrderedDict()
        # LU of the steady system per wake length, the latest STEADY_CACHE_SIZE (the
        # linearised flutter analysis asks for a new length at every speed)
        self._steady_lu: OrderedDict[float, tuple] = OrderedDict()
        self.wake_builds = 0            # number of A_w assemblies so far (diagnostic)
        self.last_wake_build_s = 0.0    # wall time of the latest A_w assembly, s
        a_b = bound_influence(self.lattice, self.core_radius)
        a_b.flags.writeable = False
        self._a_b = a_b             # kept for the steady systems (about 8 n_panels^2 bytes)
        self._lu_b = scipy.linalg.lu_factor(a_b, check_finite=True)
        pivots = np.abs(np.diag(self._lu_b[0]))
        if not pivots.min() > 1e-12 * pivots.max():
            raise VlmInputError("the bound influence matrix A_b is singular: the lattice is "
                                "degenerate (overlapping or collapsed panels)")
        self._te = np.arange(self.n_panels - self.n_span, self.n_panels)
        self.setup_s = _time.perf_counter() - t0

    # -- constructors -------------------------------------------------------------------
    @classmethod
    def delta_wing(cls, root_chord: float = 0.381, span: float = 0.381, n_chord: int = 30,
                   n_span: int = 30, wake_chords: float = 4.0, **kwargs) -> "VortexLattice":
        """The paper's 45° delta wing (apex (0,0), root TE (c,0), tip (c,b)), mirrored in
        the root wall; moments about the apex; CL on the half-wing area c·b/2."""
        kwargs.setdefault("symmetric", True)
        return cls(delta_wing_corners(root_chord, span, n_chord, n_span),
                   wake_chords=wake_chords, **kwargs)

    @classmethod
    def tapered_wing(cls, root_chord: float, tip_chord: float, semi_span: float,
                     le_sweep_rad: float = 0.0, n_chord: int = 10, n_span: int = 10,
                     wake_chords: float = 4.0, y_stations: np.ndarray | None = None,
                     **kwargs) -> "VortexLattice":
        """A straight-tapered swept half-wing mirrored in y = 0 (rectangular: equal chords,
        no sweep)."""
        kwargs.setdefault("symmetric", True)
        corners = trapezoidal_wing_corners(root_chord, tip_chord, semi_span, le_sweep_rad,
                                           n_chord, n_span, y_stations)
        return cls(corners, wake_chords=wake_chords, **kwargs)

    # -- geometry -----------------------------------------------------------------------
    @property
    def n_panels(self) -> int:
        return self.lattice.n_panels

    @property
    def n_chord(self) -> int:
        return self.lattice.n_chord

    @property
    def n_span(self) -> int:
        return self.lattice.n_span

    @property
    def collocation_points(self) -> np.ndarray:
        """(n_panels, 2) m, where the boundary condition (slope, v_z) is imposed."""
        return self.lattice.collocation

    @property
    def pressure_points(self) -> np.ndarray:
        """(n_panels, 2) m, where each panel's Δp and force act (ring leading-side midpoints)."""
        return self.lattice.force_points

    @property
    def panel_areas(self) -> np.ndarray:
        return self.lattice.area

    @property
    def area(self) -> float:
        return self.lattice.total_area

    # -- steady -------------------------------------------------------------------------
    def steady(self, alpha: float, U: float, rho: float, slope: np.ndarray | None = None,
               wake_length: float | None = None) -> SteadySolution:
        """Steady solution at angle of attack ``alpha`` (rad), speed U (m/s), density rho.

        ``slope`` (n_panels,) is a static ∂u_z/∂x at the collocation points. The wake is
        the unsteady model's: ``wake_chords`` root chords long (so a constant-input
        unsteady run converges to this), unless ``wake_length`` (m) is given;
        ``math.inf`` gives the classical semi-infinite trailing legs.
        """
        alpha = finite("alpha", alpha)
        U = finite_positive("U", U)
        rho = finite_positive("rho", rho)
        slope = self._collocation_array("slope", slope)
        length = self.wake_length if wake_length is None else float(wake_length)
        if math.isinf(length) and length > 0:
            size = float(np.ptp(self.lattice.corners.reshape(-1, 2), axis=0).max())
            length = _INFINITE_WAKE * size
        length = finite_positive("wake_length", length)
        lu = self._steady_lu.get(length)
        if lu is None:
            lu = self._steady_lu[length] = scipy.linalg.lu_factor(
                steady_influence(self.lattice, length, self.core_radius, bound=self._a_b))
            while len(self._steady_lu) > STEADY_CACHE_SIZE:
                self._steady_lu.popitem(last=False)
        else:
            self._steady_lu.move_to_end(length)
        gamma = scipy.linalg.lu_solve(lu, -U * (alpha - slope))
        dp = pressure_jump(self.lattice, gamma, np.zeros_like(gamma), U, rho)
        loads = integrate_loads(self.lattice, dp, U, rho)
        return SteadySolution(CL=loads.CL, lift=loads.lift, dp=dp, gamma=gamma,
                              pitching_moment=loads.pitching_moment,
                              rolling_moment=loads.rolling_moment)

    # -- unsteady -----------------------------------------------------------------------
    def initial_state(self, U_inf: float | None = None, dt: float | None = None, *,
                      steady_alpha: float | None = None,
                      slope: np.ndarray | None = None) -> AeroState:
        """State at t = 0.

        Without arguments: wing and wake at rest, no wake rows yet (the wake then grows one
        row per step until it reaches full length). With U_inf and dt: the full-length wake
        geometry of that speed and step (the offsets repeated shedding reaches, bit for
        bit), carrying zero circulation — physically the same impulsive start. With
        ``steady_alpha`` (rad, and optionally a static ``slope``) as well: the converged
        steady solution of the discrete unsteady system, an exact fixed point of
        :meth:`step` at those inputs.
        """
        empty = AeroState(gamma=np.zeros(self.n_panels), gamma_prev=np.zeros(self.n_panels),
                          wake_gamma=np.zeros((0, self.n_span)), wake_edges=np.zeros(1),
                          U_inf=0.0, time=0.0, step_count=0)
        if U_inf is None and dt is None:
            if steady_alpha is not None:
                raise VlmInputError("initial_state: steady_alpha needs U_inf and dt")
            return empty
        if U_inf is None or dt is None:
            raise VlmInputError("initial_state: give both U_inf and dt, or neither")
        U_inf = finite_positive("U_inf", U_inf)
        dt = finite_positive("dt", dt)
        row = self._row_length(U_inf, dt)
        # the offsets repeated shedding at this U·dt reaches: edge k is h added k times
        # (np.cumsum adds in sequence, so the values are bitwise those of the steps)
        n_max = int(math.ceil(self.wake_length / row)) + 2
        offsets = np.concatenate(([0.0], np.cumsum(np.full(n_max, row))))
        n_rows = int(np.count_nonzero(offsets[:-1] < self.wake_length))
        edges = offsets[:n_rows + 1]
        wake_gamma = np.zeros((n_rows, self.n_span))
        gamma = np.zeros(self.n_panels)
        if steady_alpha is not None:
            alpha = finite("steady_alpha", steady_alpha)
            slope = self._collocation_array("slope", slope)
            a_fixed = np.array(self._a_b)
            a_fixed[:, self._te] += self._uniform_wake_influence(edges)
            gamma = scipy.linalg.solve(a_fixed, -U_inf * (alpha - slope))
            wake_gamma = np.repeat(gamma[self._te][None, :], n_rows, axis=0)
        return AeroState(gamma=gamma, gamma_prev=gamma.copy(), wake_gamma=wake_gamma,
                         wake_edges=edges, U_inf=U_inf if steady_alpha is not None else 0.0,
                         time=0.0, step_count=0)

    def step(self, state: AeroState, inputs: StepInputs, dt: float
             ) -> tuple[AeroState, StepOutputs]:
        """Advance ``state`` by ``dt`` (s) with ``inputs`` at the end of the step.

        Pure: neither argument is modified; the returned state shares no arrays with
        ``state``, and the same state and inputs give bitwise the same result (the kept
        wake term is bitwise the one a new computation gives). Raises
        :class:`VlmInputError` for invalid inputs, a foreign state, or a U_inf·dt that
        implies more than MAX_WAKE_ROWS wake rows.
        """
        dt = finite_positive("dt", dt)
        U = finite_positive("U_inf", inputs.U_inf)
        rho = finite_positive("rho", inputs.rho)
        alpha = finite("alpha", inputs.alpha)
        slope = self._collocation_array("slope", inputs.slope)
        vz = self._collocation_array("vz", inputs.vz)
        self._check_state(state)
        row = self._row_length(U, dt)

        edges, wake_gamma, w_wake = self._shed_wake(state, row)
        rhs = -U * (alpha - slope) + vz - w_wake
        gamma = scipy.linalg.lu_solve(self._lu_b, rhs, check_finite=False)
        dp = pressure_jump(self.lattice, gamma, (gamma - state.gamma) / dt, U, rho)
        loads = integrate_loads(self.lattice, dp, U, rho)
        new_state = AeroState(gamma=gamma, gamma_prev=state.gamma.copy(),
                              wake_gamma=wake_gamma, wake_edges=edges, U_inf=U,
                              time=state.time + dt, step_count=state.step_count + 1)
        outputs = StepOutputs(dp=dp, lift=loads.lift, CL=loads.CL,
                              pitching_moment=loads.pitching_moment,
                              rolling_moment=loads.rolling_moment)
        return new_state, outputs

    def wake_upwash(self, wake_edges: np.ndarray, wake_gamma: np.ndarray) -> np.ndarray:
        """(n_panels,) m/s: A_w Γ_w, the wake's upwash at the collocation points for rows
        between ``wake_edges`` (n_rows+1,) m carrying ``wake_gamma`` (n_rows, n_span) m²/s,
        with this lattice's ``wake_model``."""
        wake_gamma = np.asarray(wake_gamma, dtype=np.float64)
        if wake_gamma.shape[0] == 0:
            return np.zeros(self.n_panels)
        if self.wake_model == "exact":
            return self.wake_matrix(wake_edges) @ wake_gamma.reshape(-1)
        return self.wake_table(float(wake_edges[-1])).upwash(wake_edges,
                                                              edge_strengths(wake_gamma))

    def wake_table(self, s_max: float = 0.0) -> WakeTable:
        """The lattice's table of R(s) (:mod:`wake`), built on first use and extended to
        offsets ``s_max`` (m) when needed. The first build checks the interpolation error
        at midpoints between nodes and refines the grid until it is below TABLE_TOL."""
        table = self._wake_table
        if table is None:
            s_ref = shedding_distance(self.lattice)
            if not s_ref > 0.0:
                raise VlmInputError("a collocation point lies on the shedding line: the "
                                    "lattice is degenerate")
            for refinement in range(3):
                table = WakeTable(self.lattice, self.core_radius, s_ref,
                                  TABLE_DU / 2 ** refinement, TABLE_ORDER,
                                  s_limit=TABLE_WAKE_LENGTHS * self.wake_length)
                table.reserve(1.25 * self.wake_length)
                sample = np.arange(0, table.n_nodes - table.order - 1, 4) + 0.5
                error = table.interpolation_error(sample)
                if error <= TABLE_TOL:
                    break
                logger.warning("wake table: interpolation error %.2g > %.2g with du = %g; "
                               "refining", error, TABLE_TOL, table.du)
            logger.debug("wake table: %d nodes, du = %g, error %.2g, %.1f MB, %.3f s",
                         table.n_nodes, table.du, error, table.nbytes / 1e6, table.build_s)
            self._wake_table = table
        table.reserve(s_max)
        return table

    def wake_matrix(self, wake_edges: np.ndarray) -> np.ndarray:
        """Exact A_w (n_panels, n_rows·n_span) for row edges ``wake_edges``, from the cache.

        The cache is keyed on the exact bytes of the edge offsets, so a constant U·dt (whose
        offsets repeat bit for bit) never rebuilds. Do not modify the returned array.
        """
        edges = np.ascontiguousarray(wake_edges, dtype=np.float64)
        key = edges.tobytes()
        cached = self._wake_cache.get(key)
        if cached is not None:
            self._wake_cache.move_to_end(key)
            return cached
        n_bytes = 8 * self.n_panels * self.n_span * (len(edges) - 1)
        if n_bytes > MAX_EXACT_WAKE_BYTES:
            raise VlmInputError(
                f"exact A_w for {len(edges) - 1} wake rows would take {n_bytes / 2**30:.3g} "
                f"GiB, more than MAX_EXACT_WAKE_BYTES = {MAX_EXACT_WAKE_BYTES / 2**30:g} GiB: "
                f"use wake_model='table'")
        t0 = _time.perf_counter()
        a_w = wake_influence(self.lattice, edges, self.core_radius)
        self.last_wake_build_s = _time.perf_counter() - t0
        self.wake_builds += 1
        logger.debug("built A_w for %d wake rows in %.3f s", len(edges) - 1,
                     self.last_wake_build_s)
        self._wake_cache[key] = a_w
        while len(self._wake_cache) > self._wake_cache_size:
            self._wake_cache.popitem(last=False)
        return a_w

    # -- state serialisation ------------------------------------------------------------
    def state_to_arrays(self, state: AeroState) -> dict[str, np.ndarray]:
        """See :func:`state.state_to_arrays`."""
        self._check_state(state)
        return state_to_arrays(state)

    def state_from_arrays(self, arrays) -> AeroState:
        """See :func:`state.state_from_arrays`; sizes are checked against this lattice."""
        return state_from_arrays(arrays, n_panels=self.n_panels, n_span=self.n_span)

    # -- helpers ------------------------------------------------------------------------
    def _row_length(self, U: float, dt: float) -> float:
        """U·dt (m), refused (VlmInputError) when the wake would need more than
        MAX_WAKE_ROWS rows of it."""
        row = U * dt
        if not math.isfinite(row):
            raise VlmInputError(f"U_inf = {U!r} m/s and dt = {dt!r} s: the wake row "
                                f"U_inf·dt overflows")
        rows = self.wake_length / row if row > 0.0 else math.inf
        if not rows <= MAX_WAKE_ROWS:
            raise VlmInputError(
                f"U_inf = {U!r} m/s and dt = {dt!r} s shed wake rows of U_inf·dt = "
                f"{row:.3g} m: the {self.wake_length:.4g} m wake ({self.wake_chords:g} "
                f"chords) would hold {rows:.3g} rows, more than MAX_WAKE_ROWS = "
                f"{MAX_WAKE_ROWS}; raise U_inf or dt (U_inf·dt >= "
                f"{self.wake_length / MAX_WAKE_ROWS:.3g} m) or shorten wake_chords")
        return row

    def _shed_wake(self, state: AeroState, row: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Shed and convect the wake of ``state`` by ``row`` (m); return the new edges,
        wake circulation and the wake's upwash at the collocation points. The result of
        the latest call is kept and returned (as copies) when state and row repeat
        bitwise, which is what the inputs-only changes of subiterations do."""
        gamma_te = state.gamma[self._te]
        key = b"".join((np.float64(row).tobytes(), state.wake_edges.tobytes(),
                        gamma_te.tobytes(), state.wake_gamma.tobytes()))
        cached = self._wake_terms.get(key)
        if cached is not None:
            self._wake_terms.move_to_end(key)
            self.wake_term_reuses += 1
            return cached[0].copy(), cached[1].copy(), cached[2]
        edges, wake_gamma = self._shed(state.wake_edges, state.wake_gamma, gamma_te, row)
        w_wake = self.wake_upwash(edges, wake_gamma)
        w_wake.setflags(write=False)
        self._wake_terms[key] = (edges.copy(), wake_gamma.copy(), w_wake)
        while len(self._wake_terms) > _WAKE_TERMS_KEPT:
            self._wake_terms.popitem(last=False)
        return edges, wake_gamma, w_wake

    def _uniform_wake_influence(self, edges: np.ndarray) -> np.ndarray:
        """(n_panels, n_span) upwash of the wake rows between ``edges`` when every row of
        strip j carries the unit circulation (the steady wake of strip j's TE ring)."""
        n_rows = len(edges) - 1
        if self.wake_model == "exact":
            a_w = self.wake_matrix(edges).reshape(self.n_panels, n_rows, self.n_span)
            return a_w.sum(axis=1)
        g = np.zeros((2, self.n_span, self.n_span))      # interior edges carry nothing
        g[0], g[1] = np.eye(self.n_span), -np.eye(self.n_span)
        return self.wake_table(float(edges[-1])).upwash(edges[[0, -1]], g)

    def _shed(self, edges: np.ndarray, wake_gamma: np.ndarray, gamma_te: np.ndarray,
              row_length: float) -> tuple[np.ndarray, np.ndarray]:
        """Convect the wake by ``row_length``, shed a new row with ``gamma_te``, truncate."""
        new_edges = np.concatenate(([0.0], edges + row_length))
        new_gamma = np.concatenate((gamma_te[None, :], wake_gamma), axis=0)
        n_keep = int(np.count_nonzero(new_edges[:-1] < self.wake_length))
        return new_edges[:n_keep + 1], new_gamma[:n_keep]

    def _collocation_array(self, name: str, value) -> np.ndarray:
        if value is None:
            return np.zeros(self.n_panels)
        return finite_array(name, value, (self.n_panels,))

    def _check_state(self, state: AeroState) -> None:
        if not isinstance(state, AeroState):
            raise VlmInputError(f"state is a {type(state).__name__}: expected AeroState")
        if state.gamma.shape != (self.n_panels,) or state.wake_gamma.ndim != 2 \
                or state.wake_gamma.shape[1] != self.n_span \
                or state.wake_edges.shape != (state.wake_gamma.shape[0] + 1,):
            raise VlmInputError(
                f"state (gamma {state.gamma.shape}, wake {state.wake_gamma.shape}) does not "
                f"belong to this lattice ({self.n_panels} panels, {self.n_span} strips)")
