"""Stand-in shell core with the real core's API: one linear oscillator per node in z.

The FMU tests copy this file as ``__init__.py`` of a package next to the real
``mesh.py`` and ``errors.py`` and build ``shell_structure.fmu`` around it, so that the FMI
machinery is tested independently of the physics. Per node (per unit area):
``m uz'' + beta k uz' + k uz = p`` with ``m = rho h`` and ``k = E h^3 / (12 (1-nu^2) L^4)``
(a plate-like stiffness for a length L = 0.1 m); Newmark constant average acceleration.
A pressure above ``FAIL_PRESSURE`` raises ConvergenceError (to exercise fmi2Discard).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import ConvergenceError, ShellError, ShellInputError  # noqa: F401 (API)
from .mesh import delta_wing_mesh

FAIL_PRESSURE = 1.0e6
THEORIES = ("corotational", "von_karman", "linear")
ROOT_BCS = ("fixed", "springs")


@dataclass(frozen=True)
class ShellState:
    t: float
    u: np.ndarray        # (n, 6)
    v: np.ndarray        # (n, 6)
    a: np.ndarray        # (n, 6)


@dataclass(frozen=True)
class StepInfo:
    newton_iterations: int
    converged: bool


def state_to_arrays(state: ShellState) -> dict:
    return {"t": np.array(state.t), "u": state.u, "v": state.v, "a": state.a}


def pseudo_acceleration(state: ShellState) -> np.ndarray:
    return state.a


def state_from_arrays(arrays: dict, n_nodes: int | None = None) -> ShellState:
    return ShellState(float(arrays["t"]), arrays["u"], arrays["v"], arrays["a"])


class ShellModel:
    def __init__(self, n_nodes, mass, stiffness, beta):
        self.n, self.m, self.k, self.beta = n_nodes, mass, stiffness, beta

    def initial_state(self) -> ShellState:
        n = self.n
        return ShellState(0.0, np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6)))

    def step(self, state, pressure, dt, tol=1e-6, guess=None):
        p = np.asarray(pressure, float)
        if np.abs(p).max() > FAIL_PRESSURE:
            raise ConvergenceError("stand-in: pressure too large", load_level=0.0,
                                   iterations=20)
        m, k, c = self.m, self.k, self.beta * self.k
        u, v, a = state.u[:, 2], state.v[:, 2], state.a[:, 2]
        # Newmark average acceleration, effective stiffness form
        k_eff = k + 2.0 * c / dt + 4.0 * m / dt**2
        rhs = p + m * (4.0 / dt**2 * u + 4.0 / dt * v + a) + c * (2.0 / dt * u + v)
        u1 = rhs / k_eff
        v1 = 2.0 / dt * (u1 - u) - v
        a1 = 4.0 / dt**2 * (u1 - u) - 4.0 / dt * v - a
        U, V, A = state.u.copy(), state.v.copy(), state.a.copy()
        U[:, 2], V[:, 2], A[:, 2] = u1, v1, a1
        return replace(state, t=state.t + dt, u=U, v=V, a=A), StepInfo(1, True)

    def static(self, pressure=None, forces=None, steps=10):
        out = np.zeros((self.n, 6))
        out[:, 2] = np.asarray(pressure, float) / self.k
        return out

    def natural_frequency_hz(self) -> float:
        return float(np.sqrt(self.k / self.m) / (2 * np.pi))

    def displacements(self, state):
        return state.u


def delta_wing_model(root_chord=0.381, span=0.381, n_chord_elements=33, clamp_start=0.2,
                     clamp_end=0.8, thickness=1.6e-3, E=3.3e9, nu=0.35, rho=1299.0,
                     theory="corotational", beta=0.0, root_bc="fixed", k_translation=1e6,
                     k_rotation=1e3, rho_infinity=1.0, amplitude_decay=0.0):
    # the integrator's parameters are accepted (the FMU passes the product's default) and
    # not used: the stand-in integrates with Newmark's average acceleration, whatever they
    # say; it tests the FMI machinery, not the physics
    mesh = delta_wing_mesh(root_chord, span, n_chord_elements, clamp_start, clamp_end)
    stiffness = E * thickness**3 / (12.0 * (1.0 - nu**2) * 0.1**4)
    return mesh, ShellModel(len(mesh.nodes), rho * thickness, stiffness, beta)
