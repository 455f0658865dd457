"""A linear plate started in one of its modes, stepped in time: its modal coordinate, for
the tests of the shell's integrators against their scalar recurrences."""

from __future__ import annotations

import numpy as np

from fmus.shell_structure import delta_wing_model


def modal_response(mode: int, dt: float, n_steps: int, q0: float = 1e-4, **integrator):
    """(omega rad/s, q (n_steps,)) of the coarse linear delta wing started at rest in mode
    ``mode`` (0-based) with amplitude q0, stepped n_steps of dt with ``integrator``
    (``rho_infinity=`` or ``amplitude_decay=``) to a Newton tolerance of 1e-12: the mode's
    coordinate after each step (mass-weighted projection)."""
    _, model = delta_wing_model(n_chord_elements=8, theory="linear", **integrator)
    f_hz, shapes = model.modes(mode + 1)
    omega, shape = 2 * np.pi * f_hz[mode], shapes[mode]
    m = model.mass.reshape(-1, 6)
    state = model.initial_state(u0=q0 * shape)
    p = np.zeros(model.n_nodes)
    q = []
    for _ in range(n_steps):
        state, _ = model.step(state, p, dt, tol=1e-12)
        q.append(np.sum(m * shape * state.u) / np.sum(m * shape * shape))
    return omega, np.array(q)
