"""The state of the shell's time integration and its serialisation.

:class:`ShellState` is everything a time step needs (a copy is an exact checkpoint),
:class:`StepInfo` what a step reports; :func:`state_to_arrays` and
:func:`state_from_arrays` turn a state into a flat dict of numpy arrays and back (for
np.savez without pickle: the FMU state, the master's checkpoints).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ShellInputError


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
    """What a time step reports: its Newton iterations, convergence, the final relative
    residual and how often it rebuilt the iteration matrix."""

    newton_iterations: int
    converged: bool
    residual: float                 # relative residual at the last evaluation: the final
                                    # iterate's, or where a negligible correction ended the
                                    # iteration, the iterate's before that correction
    refactorizations: int
