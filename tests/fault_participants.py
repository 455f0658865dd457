"""Stand-in participants that fail on purpose, and a tiny synthetic wing to wrap, shared
by the fault tests (tests/coupling/test_faults.py).

The synthetic wing (:func:`synthetic_case`) is a pair of
:class:`~master.fmi.participants.FunctionParticipant` with the FMUs' ports: a "structure"
of ``N`` nodes, each a mass-spring with Newmark's average-acceleration rule (as the
stand-in shell core of tests/fmu_standins), and an "aero" whose pressure is quasi-steady,
p = q (a0 − s u_z − d v_z / U) with q = ½ ρ U². The aero stiffness is a fifth of the
structure's, so that the coupling takes a few subiterations a step and the master
restores the participants on every one of them. A ramp of three 20 ms holds takes a
fraction of a second.

The wrappers take any participant (a synthetic one or an
:class:`~master.fmi.participants.FmuParticipant`) and change one thing:

* :class:`DiscardEvery` — every ``k``-th call of ``advance`` is discarded (fmi2Discard);
* :class:`NanOutput` — after a step from ``after`` on, one output reads NaN;
* :class:`RaiseInStep` — ``advance`` from ``at`` on raises;
* :class:`CorruptState` — a state blob is truncated or has a byte flipped before the
  participant reads it: on ``deserialize`` (a checkpoint read back), or on ``restore`` of
  an in-memory token from ``at`` on (the token goes through serialize, the damage and
  deserialize, as a participant whose saved state went bad would).

:func:`patched_open_case` puts the synthetic wing, wrapped, where
:mod:`master.experiments.ramp` opens its FMUs, so that a whole ramp runs on it.
"""

from __future__ import annotations

import contextlib
import math
from unittest import mock

import numpy as np

from master.experiments.case import OpenCase
from master.fmi.participants import FunctionParticipant

N = 4
THICKNESS = 1.0e-3                   # m
RHO_AIR = 1.2                        # kg/m^3
AERO_DT = 1.0e-3                     # s, the coupling's base step
MASS = 1.3                           # kg/m^2 per node
FREQUENCIES_HZ = np.array([9.0, 14.0, 23.0, 37.0])
STIFFNESS = MASS * (2 * math.pi * FREQUENCIES_HZ) ** 2    # Pa/m per node
A0, SLOPE, DAMPING = 0.05, 5.0, 0.5  # the aero's incidence, stiffness (1/m), damping
AREA = 0.01                          # m^2 per node, for the lift
TIPS = ("tip_ux", "tip_uy", "tip_uz", "tip_vz", "tip_az")


def aero_step(state, inputs, t, h):
    U = float(inputs["U_inf"])
    q = 0.5 * RHO_AIR * U ** 2
    p = q * (A0 - SLOPE * inputs["uz"] - DAMPING * inputs["vz"] / U)
    lift = float(p.sum() * AREA)
    return dict(state), {"p": p, "lift": lift, "CL": lift / (q * AREA * N)}


def structure_step(state, inputs, t, h):
    u, v, a = state["u"], state["v"], state["a"]
    k_eff = STIFFNESS + 4.0 * MASS / h ** 2
    u1 = (inputs["p"] + MASS * (4.0 / h ** 2 * u + 4.0 / h * v + a)) / k_eff
    v1 = 2.0 / h * (u1 - u) - v
    a1 = 4.0 / h ** 2 * (u1 - u) - 4.0 / h * v - a
    return {"u": u1, "v": v1, "a": a1}, structure_outputs(u1, v1, a1)


def structure_outputs(u, v, a) -> dict:
    return {"uz": u, "vz": v, "az": a, "tip_ux": 0.0, "tip_uy": 0.0,
            "tip_uz": float(u[-1]), "tip_vz": float(v[-1]), "tip_az": float(a[-1])}


def synthetic_pair(U0: float = 20.0) -> tuple[FunctionParticipant, FunctionParticipant]:
    """(aero, structure) of the synthetic wing at rest at speed ``U0``."""
    zero = np.zeros(N)
    q = 0.5 * RHO_AIR * U0 ** 2
    aero = FunctionParticipant("aero", aero_step, {},
                               {"p": np.full(N, q * A0), "lift": q * A0 * AREA * N,
                                "CL": A0}, inputs={"U_inf": U0, "uz": zero, "vz": zero})
    structure = FunctionParticipant("structure", structure_step,
                                    {"u": zero, "v": zero, "a": zero},
                                    structure_outputs(zero, zero, zero),
                                    inputs={"p": zero})
    return aero, structure


def synthetic_case(U0: float = 20.0, aero=None, structure=None) -> OpenCase:
    """The synthetic wing as :func:`master.experiments.case.open_case` returns a case;
    ``aero``/``structure``: ``f(participant) -> participant`` wrapping either."""
    a, s = synthetic_pair(U0)
    return OpenCase(aero=aero(a) if aero else a, structure=structure(s) if structure else s,
                    n_nodes=N, aero_dt=AERO_DT, thickness=THICKNESS, rho_air=RHO_AIR,
                    paths={})


@contextlib.contextmanager
def patched_open_case(aero=None, structure=None):
    """Within the block a :class:`~master.experiments.ramp.Ramp` runs on the synthetic
    wing (``aero``/``structure`` wrap its participants, as in :func:`synthetic_case`);
    yields the list of the cases opened."""
    opened = []

    def open_case(config, case, U0, *, fmus=None, start=None, newton_tol=None):
        oc = synthetic_case(U0, aero, structure)
        opened.append(oc)
        return oc

    with mock.patch("master.experiments.ramp.open_case", open_case):
        yield opened


# -- the faults ------------------------------------------------------------------------------
class Wrapped:
    """A participant that passes every call on to ``inner`` (anything else it has, such
    as an FMU participant's ``handle``, is read from it); the faults below override one
    call each. ``steps`` counts the calls of :meth:`advance`, ``t`` is the start of the
    last one."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.name = inner.name
        self.steps = 0
        self.t = math.nan

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def save(self):
        return self.inner.save()

    def restore(self, token) -> None:
        self.inner.restore(token)

    def free(self, token) -> None:
        self.inner.free(token)

    def serialize(self, token) -> bytes:
        return self.inner.serialize(token)

    def deserialize(self, blob: bytes):
        return self.inner.deserialize(blob)

    def set_inputs(self, inputs) -> None:
        self.inner.set_inputs(inputs)

    def advance(self, t: float, h: float) -> bool:
        self.steps += 1
        self.t = t
        return self.inner.advance(t, h)

    def get(self, name: str):
        return self.inner.get(name)

    def last_message(self) -> str:
        return self.inner.last_message()

    def close(self) -> None:
        self.inner.close()


def due(t: float, at: float | None) -> bool:
    """Whether a step starting at ``t`` is at or after ``at`` (None: never), on the
    master's grid (to a millionth of the base step)."""
    return at is not None and t >= at - 1e-6 * AERO_DT


class DiscardEvery(Wrapped):
    """Every ``k``-th call of :meth:`advance` is discarded (the participant stays at
    ``t``, as fmi2Discard requires); ``discarded`` counts them."""

    def __init__(self, inner, k: int) -> None:
        super().__init__(inner)
        self.k = k
        self.discarded = 0
        self._refused = False

    def advance(self, t: float, h: float) -> bool:
        self.steps += 1
        self.t = t
        self._refused = self.steps % self.k == 0
        if self._refused:
            self.discarded += 1
            return False
        return self.inner.advance(t, h)

    def last_message(self) -> str:
        if self._refused:
            return f"stand-in: every {self.k}th step is discarded (step {self.steps})"
        return self.inner.last_message()


class NanOutput(Wrapped):
    """After a step starting at or after ``after``, ``output`` reads NaN (all of it, or
    element ``index`` of an array) until the participant is restored or steps again;
    ``times``: that many such steps, then healthy again (None: every one)."""

    def __init__(self, inner, output: str, after: float = 0.0, index: int | None = None,
                 times: int | None = None) -> None:
        super().__init__(inner)
        self.output, self.after, self.index, self.times = output, after, index, times
        self.poisoned_steps = 0
        self._poisoned = False

    def advance(self, t: float, h: float) -> bool:
        ok = super().advance(t, h)
        self._poisoned = ok and due(t, self.after) and (
            self.times is None or self.poisoned_steps < self.times)
        self.poisoned_steps += self._poisoned
        return ok

    def restore(self, token) -> None:
        self.inner.restore(token)
        self._poisoned = False

    def get(self, name: str):
        value = self.inner.get(name)
        if not (self._poisoned and name == self.output):
            return value
        if np.ndim(value) == 0:
            return math.nan
        value = np.array(value, dtype=float)
        value[slice(None) if self.index is None else self.index] = math.nan
        return value


class RaiseInStep(Wrapped):
    """:meth:`advance` of a step starting at or after ``at`` raises ``error`` (default a
    RuntimeError), before the inner participant is touched."""

    def __init__(self, inner, at: float, error: Exception | None = None) -> None:
        super().__init__(inner)
        self.at = at
        self.error = error if error is not None else RuntimeError(
            "stand-in: the solver blew up")
        self.raised = 0

    def advance(self, t: float, h: float) -> bool:
        if due(t, self.at):
            self.steps += 1
            self.t = t
            self.raised += 1
            raise self.error
        return super().advance(t, h)


def damage(blob: bytes, how: str) -> bytes:
    """``blob`` cut to half its length (``truncate``) or with a byte in its middle
    inverted (``flip``)."""
    if how == "truncate":
        return blob[:len(blob) // 2]
    if how == "flip":
        middle = len(blob) // 2
        return blob[:middle] + bytes([blob[middle] ^ 0xFF]) + blob[middle + 1:]
    raise ValueError(f"damage {how!r}: truncate or flip")


class CorruptState(Wrapped):
    """A state blob damaged (:func:`damage`) before the inner participant reads it: on
    :meth:`deserialize` (``on="deserialize"``), or on :meth:`restore` once a step from
    ``at`` on was taken (``on="restore"``: the token goes through serialize, damage and
    deserialize). ``damaged`` counts the blobs damaged."""

    def __init__(self, inner, on: str = "restore", at: float = 0.0,
                 how: str = "truncate") -> None:
        super().__init__(inner)
        if on not in ("restore", "deserialize"):
            raise ValueError(f"on {on!r}: restore or deserialize")
        self.on, self.at, self.how = on, at, how
        self.damaged = 0

    def deserialize(self, blob: bytes):
        if self.on == "deserialize":
            self.damaged += 1
            blob = damage(blob, self.how)
        return self.inner.deserialize(blob)

    def restore(self, token) -> None:
        if self.on == "restore" and due(self.t, self.at):
            self.damaged += 1
            copy = self.inner.deserialize(damage(self.inner.serialize(token), self.how))
            try:
                self.inner.restore(copy)
            finally:
                self.inner.free(copy)
            return
        self.inner.restore(token)
