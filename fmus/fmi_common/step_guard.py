"""fmi2DoStep's guard, once for both adapters (part of :mod:`fmi_common`).

:class:`StepGuardMixin` -- refuse a step the instance must not take, snapshot, step, and
on any exception roll back and report fmi2Discard with the reason.
"""

from __future__ import annotations

import math
import traceback

from pythonfmu.enums import Fmi2Status

from .ports import PortError


class StepGuardMixin:
    """``do_step`` of an adapter: the FMI boundary of fmi2DoStep, put before ``Fmi2Slave``
    in its bases (with :class:`ReportingMixin`, whose ``report`` and ``_refuse_step`` it
    uses, and :class:`FmuStateMixin`, whose ``_core_ready`` contract it shares).

    A step is refused (fmi2Discard, the reason reported) by an instance whose set-up
    failed or that a refused value stopped; before exitInitializationMode it is an error
    (fmi2Discard). Otherwise the guard snapshots the port buffer and the adapter's
    ``_core_snapshot()``, checks the communication step (finite, > 0) and calls the
    adapter's ``_advance(step_size)`` (read the inputs, step the core, write the outputs).
    Whatever that raises becomes fmi2Discard with the snapshot restored
    (``_core_rollback(snapshot)`` and the ports), never an exception escaping into
    pythonfmu (that is fmi2Fatal); the message names the step, the error and, for an
    error not in ``STEP_ERRORS`` (the adapter adds its core's error class), a traceback.
    """

    #: exceptions of a step whose message says it all (others are reported with a
    #: traceback)
    STEP_ERRORS: tuple = (PortError,)

    def do_step(self, current_time, step_size):
        if self._refuse_step(current_time):
            return False
        if not self._core_ready():
            self.report("do_step before exitInitializationMode", Fmi2Status.error)
            return False
        start_core, start_values = self._core_snapshot(), self.ports.values.copy()
        try:
            if not (math.isfinite(step_size) and step_size > 0.0):
                raise PortError(f"communication step {step_size!r} must be > 0")
            self._advance(step_size)
            return True
        # The FMI boundary: whatever the core raises must become fmi2Discard with the
        # state untouched, never an exception escaping into pythonfmu (that is fmi2Fatal).
        except Exception as err:  # noqa: BLE001
            self._core_rollback(start_core)
            self.ports.values[:] = start_values
            detail = "" if isinstance(err, self.STEP_ERRORS) else (
                "\n" + traceback.format_exc(limit=STEP_TRACEBACK_FRAMES))
            self.report(f"step t = {current_time:.9g} s, h = {step_size:.3g} s discarded, "
                        f"state rolled back: {type(err).__name__}: {err}{detail}",
                        Fmi2Status.discard)
            return False


#: frames of the traceback of an unexpected step error, from ``do_step`` down: 6 when each
#: adapter had its own do_step; the guard, the adapter's ``_advance`` and, in the shell,
#: its stepper and ShellModel.step's delegation add up to 3 more, so that the trace
#: reaches into the core at least as deep as it did
STEP_TRACEBACK_FRAMES = 9
