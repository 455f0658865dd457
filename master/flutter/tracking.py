"""The eigenvalue branches of the aeroelastic system followed in speed, and where they
cross the unit circle.

The branches start from the in-vacuo (Newmark) eigenvalues, the aero turned on by homotopy
at the first speed (:func:`initial_branches`), and each is followed in U from the last
point's eigenvalue (:func:`_solve_branches`; eigenvector continuity checked by the MAC of
the nodal mode shape). s = ln(z)/dt gives growth rate, damping ratio and frequency
(:func:`continuous`); a branch is unstable where ln|z| > 0, and :func:`all_crossings` and
:func:`primary_branch` read the crossings of 0 off the speed points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from master.flutter.equilibrium import StaticSolution
from master.flutter.structure import FlutterError, ModalStructure
from master.flutter.system import AeroelasticSystem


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
    #: the analysis's aero step (s), which maps z to continuous time: given by every caller
    dt: float = field(kw_only=True)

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


# -- crossings of the unit circle ---------------------------------------------------------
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

