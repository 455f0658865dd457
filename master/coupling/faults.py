"""A participant's failure during a coupled step, as the coupling loop reports it.

:func:`call` runs one call of a participant and turns whatever it raises (an FMU call
returning fmi2Error or fmi2Fatal: :class:`~master.errors.FmuError`; a stand-in's
exception), except a KeyboardInterrupt, into :class:`ParticipantError`, which names the
participant, what the master asked of it and the error in one line.
:func:`non_finite` says why an output is not accepted (NaN or infinite values).
:mod:`master.coupling.engine` decides what follows: a rejected step, or the end of the
run.
"""

from __future__ import annotations

import math

import numpy as np

from master.errors import AefmuError, CouplingError


class ParticipantError(CouplingError):
    """A participant raised during a coupled step: an FMU call returned fmi2Error or
    fmi2Fatal, or a stand-in's step function raised. ``participant`` is its name,
    ``action`` what the master asked of it (one of :data:`ACTIONS`), ``reason`` the
    error in one line; :meth:`Coupling.try_step` sets ``t`` and ``h`` (the step) and
    ``restored`` (both participants are back at the start of the step: a state saved
    then is the last accepted one). Such a step is not retried: FMI keeps fmi2Discard
    for "try a smaller step"."""

    def __init__(self, participant: str, action: str, reason: str) -> None:
        self.participant, self.action, self.reason = participant, action, reason
        self.t = self.h = math.nan
        self.restored = False
        super().__init__(f"{participant} failed {ACTIONS[action]}: {reason}")


#: what the master asks of a participant -> how a failure of it reads
ACTIONS = {"save": "to save its state", "restore": "to restore the state of the step's start",
           "inputs": "to take its inputs", "step": "in its step",
           "outputs": "to give its outputs"}


def call(participant, action: str, fn, *args):
    """``fn(*args)``, a call of ``participant``; an exception (not a KeyboardInterrupt)
    becomes :class:`ParticipantError` naming the participant, the action and the error."""
    try:
        return fn(*args)
    except Exception as err:  # noqa: BLE001 - whatever a participant raises is reported
        text = one_line(str(err)) or type(err).__name__
        prefix = f"{participant.name}: "
        if text.startswith(prefix):           # FmuError names the instance already
            text = text[len(prefix):]
        elif not isinstance(err, AefmuError):
            text = f"{type(err).__name__}: {text}"
        raise ParticipantError(participant.name, action, text) from err


def non_finite(participant, name: str, value) -> str | None:
    """Why ``value``, the output ``name`` of ``participant``, is not accepted (NaN or
    infinite values), or None."""
    a = np.asarray(value, dtype=float)
    finite = np.isfinite(a)
    if finite.all():
        return None
    nan = int(np.isnan(a).sum())
    infinite = a.size - int(finite.sum()) - nan
    count = " and ".join(([f"{nan} NaN"] if nan else []) +
                         ([f"{infinite} infinite"] if infinite else []))
    return (f"{participant.name} returned a non-finite {name} ({count} of {a.size} "
            f"value{'s' if a.size > 1 else ''})")


def one_line(text: str) -> str:
    """The first non-empty line of ``text``, stripped (an FMU's message may go on with a
    traceback, which its log keeps)."""
    return next((line.strip() for line in str(text).splitlines() if line.strip()), "")
