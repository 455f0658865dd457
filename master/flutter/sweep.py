"""Linearised flutter analysis about the static aeroelastic equilibrium (``aefmu flutter``):
the sweep over the speeds, the flutter speed and its defaults.

At each speed U, :class:`FlutterAnalysis` solves the static aeroelastic equilibrium
(:mod:`master.flutter.equilibrium`), reduces the structure to a basis of the deformed state's
modes that follows the last speed's (:mod:`master.flutter.structure`), builds the coupled
discrete-time system (:mod:`master.flutter.system`) and follows every eigenvalue branch from
the last point (:mod:`master.flutter.tracking`), halving the speed step where a branch would
jump. The flutter speed is where the largest ln|z| crosses 0, interpolated and then refined
by regula falsi in U; the primary instability is the branch that becomes the most unstable
over the grid.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from master.config import Config
from master.flutter.equilibrium import CorePieces, StaticSolution, static_aeroelastic
from master.flutter.shapes import describe_mode
from master.flutter.structure import (TRACKING_EXTRA, DeformedState, FlutterError,
                                      ModalStructure, deformed_state, wing_structure)
from master.flutter.system import AeroelasticSystem, LatticeOperators
from master.flutter.tracking import (SpeedPoint, _solve_branches, all_crossings,
                                     initial_branches, primary_branch)
from master.inputs import check_alpha, check_speeds

log = logging.getLogger(__name__)

#: deformed-state modes kept in the basis (``aefmu flutter --modes``, the study's ``modes``)
DEFAULT_MODES = 16
#: speeds of the analysis, m/s (``aefmu flutter --speeds``)
DEFAULT_SPEEDS = "10:40:2.5"


class _StepTooLarge(Exception):
    """A branch could not be followed from the last point to this speed (the message says
    why): the speed step is halved."""


@dataclass
class FlutterResult:
    """The analysis over the speeds: every point, the first crossing (the contract's flutter
    speed, its frequency, branch and the modes that coalesce), every crossing and the
    primary instability."""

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
                 theory: str | None = None, n_modes: int = DEFAULT_MODES) -> None:
        check_alpha(alpha_deg)
        if isinstance(n_modes, bool) or int(n_modes) != n_modes or n_modes < 1:
            raise FlutterError(f"modes = {n_modes!r}: must be an integer >= 1")
        self.config, self.alpha_deg, self.n_modes = config, float(alpha_deg), int(n_modes)
        self.cores = CorePieces(config, root_bc, theory)
        self.ops = LatticeOperators(self.cores.vl)
        self.n_sub = max(1, math.ceil(config.aero.dt / config.structure.max_substep - 1e-9))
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
        return AeroelasticSystem(structure, self.ops, U, c.rho, c.dt, self.n_sub,
                                 c.model.integrator), static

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


def flutter(config: Config, alpha_deg: float = 0.0, root_bc: str | None = None,
            theory: str | None = None, speeds=None, n_modes: int = DEFAULT_MODES,
            refine: bool = True) -> FlutterResult:
    """Linearised flutter analysis; see :class:`FlutterAnalysis`. ``speeds`` m/s (a list or
    ``"A:B:S"``; default :data:`DEFAULT_SPEEDS`), refused before the cores are built."""
    speeds = check_speeds(DEFAULT_SPEEDS if speeds is None else speeds)
    analysis = FlutterAnalysis(config, alpha_deg, root_bc, theory, n_modes)
    return analysis.run(speeds, refine=refine)


def deformed_frequencies(config: Config, alphas, U: float, root_bc: str | None = None,
                         theory: str | None = None, n: int = 6) -> list[dict]:
    """Natural frequencies (Hz) of the deformed state at the static aeroelastic
    equilibrium at speed U for each alpha (deg): the paper's mechanism."""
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

