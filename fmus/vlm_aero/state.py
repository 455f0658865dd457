"""Unsteady state, step inputs and step outputs, and the state's flat-array form.

The state holds everything the next step needs, so ``copy.deepcopy(state)`` is an exact
checkpoint; :func:`state_to_arrays` gives the same content as a flat dict of numpy arrays
for ``np.savez`` (no pickle), and :func:`state_from_arrays` checks it on the way back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import VlmInputError, VlmStateError

STATE_FORMAT_VERSION = 1


@dataclass(frozen=True)
class AeroState:
    """State after a step (or the initial state).

    Shapes: n_p panels, n_s spanwise strips, n_w wake rows (newest, at the trailing edge,
    first). Arrays are never modified in place by the core.
    """

    gamma: np.ndarray          # (n_p,) bound ring circulation Γ^n, m²/s
    gamma_prev: np.ndarray     # (n_p,) Γ^(n−1), m²/s (∂Γ/∂t of the last step)
    wake_gamma: np.ndarray     # (n_w, n_s) wake ring circulation, m²/s
    wake_edges: np.ndarray     # (n_w+1,) row edges: streamwise offsets behind the
                               # shedding line, m; wake_edges[0] = 0, increasing
    U_inf: float               # m/s, speed of the last step (0.0 before the first)
    time: float                # s
    step_count: int            # steps taken since the initial state

    @property
    def n_wake_rows(self) -> int:
        return self.wake_gamma.shape[0]


@dataclass(frozen=True)
class StepInputs:
    """Inputs of one step, all at the end of the step (t_(n+1)).

    slope and vz are ∂u_z/∂x (rad) and ∂u_z/∂t (m/s) at the collocation points (n_p,);
    None means zero (rigid, undeformed wing). :meth:`Interface.step_inputs` builds them
    from structural nodal u_z and v_z.
    """

    U_inf: float               # m/s, > 0
    rho: float                 # kg/m³, > 0
    alpha: float = 0.0         # rad, positive gives positive lift
    slope: np.ndarray | None = None
    vz: np.ndarray | None = None


@dataclass(frozen=True)
class StepOutputs:
    """Loads at the end of the step. Moments as in :class:`loads.Loads`."""

    dp: np.ndarray             # (n_p,) Pa, p_lower − p_upper
    lift: float                # N
    CL: float                  # on the lattice's planform area
    pitching_moment: float     # N·m
    rolling_moment: float      # N·m


def finite_positive(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise VlmInputError(f"{name} = {value!r}: must be a number") from None
    if not (math.isfinite(value) and value > 0.0):
        raise VlmInputError(f"{name} = {value!r}: must be finite and > 0")
    return value


def finite(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise VlmInputError(f"{name} = {value!r}: must be a number") from None
    if not math.isfinite(value):
        raise VlmInputError(f"{name} = {value!r}: must be finite")
    return value


def finite_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise VlmInputError(f"{name} has shape {arr.shape}: expected {shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr.reshape(-1)))
        raise VlmInputError(f"{name} has {len(bad)} NaN or infinite value(s) "
                            f"(first at index {bad[0]})")
    return arr


_ARRAY_FIELDS = ("gamma", "gamma_prev", "wake_gamma", "wake_edges")


def state_to_arrays(state: AeroState) -> dict[str, np.ndarray]:
    """The state as a flat dict of numpy arrays (copies), loadable by :func:`state_from_arrays`."""
    out = {name: np.array(getattr(state, name), dtype=np.float64) for name in _ARRAY_FIELDS}
    out["U_inf"] = np.array(state.U_inf, dtype=np.float64)
    out["time"] = np.array(state.time, dtype=np.float64)
    out["step_count"] = np.array(state.step_count, dtype=np.int64)
    out["format_version"] = np.array(STATE_FORMAT_VERSION, dtype=np.int64)
    return out


def state_from_arrays(arrays, n_panels: int | None = None,
                      n_span: int | None = None) -> AeroState:
    """Rebuild and validate a state from :func:`state_to_arrays` output (or an NpzFile).

    With ``n_panels`` / ``n_span`` the sizes are checked against a lattice. Raises
    :class:`VlmStateError` naming the first problem found.
    """
    required = _ARRAY_FIELDS + ("U_inf", "time", "step_count", "format_version")
    missing = [k for k in required if k not in arrays]
    if missing:
        raise VlmStateError(f"state arrays lack {', '.join(missing)}")
    version = int(np.asarray(arrays["format_version"]))
    if version != STATE_FORMAT_VERSION:
        raise VlmStateError(f"state format_version {version}: this core reads "
                            f"{STATE_FORMAT_VERSION}")
    a = {k: np.array(arrays[k]) for k in required}
    for k in _ARRAY_FIELDS + ("U_inf", "time"):
        if a[k].dtype.kind != "f":
            raise VlmStateError(f"state {k} has dtype {a[k].dtype}: expected float")
        if not np.all(np.isfinite(a[k])):
            raise VlmStateError(f"state {k} contains NaN or infinite values")
    if a["step_count"].dtype.kind not in "iu" or a["step_count"].shape != ():
        raise VlmStateError("state step_count must be an integer scalar")
    gamma, prev, wg, edges = a["gamma"], a["gamma_prev"], a["wake_gamma"], a["wake_edges"]
    if gamma.ndim != 1 or prev.shape != gamma.shape:
        raise VlmStateError(f"state gamma {gamma.shape} and gamma_prev {prev.shape} must be "
                            f"equal 1-D shapes")
    if n_panels is not None and gamma.shape != (n_panels,):
        raise VlmStateError(f"state gamma has {gamma.shape[0]} panels: this lattice has "
                            f"{n_panels}")
    if wg.ndim != 2:
        raise VlmStateError(f"state wake_gamma has shape {wg.shape}: expected (n_rows, n_span)")
    if n_span is not None and wg.shape[1] != n_span:
        raise VlmStateError(f"state wake_gamma has {wg.shape[1]} strips: this lattice has "
                            f"{n_span}")
    if edges.shape != (wg.shape[0] + 1,):
        raise VlmStateError(f"state wake_edges has shape {edges.shape}: expected "
                            f"({wg.shape[0] + 1},) for {wg.shape[0]} wake rows")
    if edges[0] != 0.0 or np.any(np.diff(edges) <= 0.0):
        raise VlmStateError("state wake_edges must start at 0 and increase strictly")
    if a["U_inf"].shape != () or a["time"].shape != () or a["U_inf"] < 0.0:
        raise VlmStateError("state U_inf and time must be scalars, U_inf >= 0")
    return AeroState(gamma=gamma.astype(np.float64), gamma_prev=prev.astype(np.float64),
                     wake_gamma=wg.astype(np.float64), wake_edges=edges.astype(np.float64),
                     U_inf=float(a["U_inf"]), time=float(a["time"]),
                     step_count=int(a["step_count"]))
