"""Advancing the shell over one communication step of a co-simulation.

A communication step h is split into ``ceil(h / max_substep)`` equal time steps
(:func:`substeps`), the pressure held constant over it. :class:`Stepper` takes them and
keeps the last attempt: a retry from a bitwise equal start state (an FMU set back with
fmi2SetFMUstate and stepped again, as a coupling's subiterations do) returns that attempt
outright where the pressure and the tolerance are identical too (a bitwise repeat), and
otherwise starts each substep's Newton iteration from the attempt's result for it (the
warm start of :meth:`ShellModel.step <fmus.shell_structure.model.ShellModel.step>`'s
``guess``), which agrees with the cold step to the Newton tolerance.

The last attempt only speeds up a retry; it is not part of a state: a state restored
elsewhere (another instance, another process) steps cold, to the Newton tolerance of the
warm result. The shell FMU's adapter (``fmu_slave.py``) holds one :class:`Stepper` per
instance.

Each time step's result is checked by an optional guard (the core's
:class:`StateGuard <fmus.shell_structure.guard.StateGuard>`: anything with
``check(before, after, dt) -> margins`` that raises the core's error for a runaway);
:attr:`Stepper.margins` holds the largest margins of the last communication step's time
steps.

This module uses nothing of the core but its errors: the model is anything with the
core's ``step(state, pressure, dt, tol=, guess=) -> (state, info)``, and two start
states are the same when their arrays (the core's ``state_to_arrays``, what an FMU state
saves) are bitwise equal. The FMU tests' stand-in core reuses it that way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from .errors import ShellError


def substeps(step_size: float, max_substep: float) -> tuple[int, float]:
    """(n, dt): the number of equal time steps of a communication step ``step_size`` (s)
    none longer than ``max_substep`` (s, to 1e-9 of it), and their length."""
    n_sub = max(1, math.ceil(step_size / max_substep - 1e-9))
    return n_sub, step_size / n_sub


@dataclass(frozen=True)
class Attempt:
    """One communication step as taken: its start state, substep length, pressure
    (n_nodes,) Pa and Newton tolerance; the state after each substep; the Newton
    iterations of them all."""

    start: Any
    dt: float
    pressure: np.ndarray
    tol: float
    results: tuple
    iterations: int
    margins: tuple = ()


class Stepper:
    """The communication steps of one model, with the warm start of a retry.

    ``state_to_arrays(state) -> {name: array}`` decides when two start states are the
    same (every array bitwise equal).
    """

    def __init__(self, model, state_to_arrays: Callable[[Any], Mapping[str, np.ndarray]],
                 guard=None):
        self.model = model
        self._state_to_arrays = state_to_arrays
        self.guard = guard
        #: the largest of each guard margin over the last communication step's time steps
        #: (empty without a guard)
        self.margins: tuple[float, ...] = ()
        #: iteration matrices factorised in the last communication step (0 for a repeat)
        self.refactorizations = 0
        #: the last communication step taken (None before the first, after a failed one
        #: and after :meth:`forget`)
        self.last: Attempt | None = None

    def forget(self) -> None:
        """Drop the last attempt: the next step is cold whatever it starts from."""
        self.last = None

    def advance(self, state, pressure, step_size: float, max_substep: float,
                tol: float) -> tuple[Any, int]:
        """The state after the communication step ``step_size`` (s) from ``state`` under
        the pressure (n_nodes,) Pa, in substeps of at most ``max_substep`` (s) solved to
        the Newton tolerance ``tol``; with the Newton iterations of all substeps.

        Raises the core's errors (ShellError, its ConvergenceError, the guard's
        RunawayError), and ShellError where the result is not finite; the last attempt is
        then forgotten, except where only the result was not finite (a repeat fails the
        same way). ``state`` and
        ``pressure`` are not modified.
        """
        pressure = np.array(pressure, dtype=float)
        n_sub, dt = substeps(step_size, max_substep)
        guesses, repeat = self._warm_start(state, dt, n_sub, pressure, tol)
        self.last = None
        if repeat is not None:
            results, iterations, margins = repeat.results, repeat.iterations, repeat.margins
            factorizations = 0
        else:
            current, iterations, results, margins = state, 0, [], ()
            factorizations = 0
            for k in range(n_sub):
                current, info = self.model.step(
                    current, pressure, dt, tol=tol,
                    guess=None if guesses is None else guesses[k])
                iterations += int(info.newton_iterations)
                factorizations += int(getattr(info, "refactorizations", 0))
                if not info.converged:
                    raise ShellError(f"Newton did not converge in a substep of {dt:.3g} s")
                if self.guard is not None:
                    step_margins = self.guard.check(results[-1] if results else state,
                                                    current, dt)
                    margins = tuple(max(a, b) for a, b in zip(margins, step_margins)
                                    ) if margins else tuple(step_margins)
                results.append(current)
            results = tuple(results)
        self.last = Attempt(state, dt, pressure, tol, results, iterations, margins)
        self.margins, self.refactorizations = margins, factorizations
        new_state = results[-1]
        if not (np.isfinite(new_state.u).all() and np.isfinite(new_state.v).all()
                and np.isfinite(new_state.a).all()):
            raise ShellError("the step produced NaN or inf displacements")
        return new_state, iterations

    def _warm_start(self, start, dt: float, n_sub: int, pressure: np.ndarray, tol: float):
        """(guesses, repeat) from the last attempt if it started from a bitwise equal state
        with the same substeps (a retry after fmi2SetFMUstate): ``repeat`` = that attempt
        when the pressure and tolerance are identical too, else ``guesses`` = its substep
        results as Newton starting points; (None, None) otherwise."""
        last = self.last
        if last is None or not (last.dt == dt and len(last.results) == n_sub
                                and last.start.t == start.t):
            return None, None
        before, now = self._state_to_arrays(last.start), self._state_to_arrays(start)
        if before.keys() != now.keys() or not all(np.array_equal(before[name], now[name])
                                                  for name in before):
            return None, None
        if last.tol == tol and np.array_equal(last.pressure, pressure):
            return None, last
        return last.results, None
