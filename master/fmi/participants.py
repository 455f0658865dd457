"""Participants of a coupled simulation: what the coupling loop may do with a solver.

The loop knows a participant only through this small interface (the shape of a preCICE or
Kratos CoSimulation solver wrapper):

* ``save() -> token``, ``restore(token)``, ``free(token)``: checkpoints of everything a
  step depends on; ``restore`` followed by the same inputs repeats a step bit for bit;
* ``serialize(token) -> bytes`` / ``deserialize(bytes) -> token``: checkpoints on disk;
* ``set_inputs(mapping)``, ``advance(t, h) -> bool`` (False: the step was discarded and the
  participant is still at ``t``), ``get(name)``.

:class:`FmuParticipant` wraps an FMU through :class:`master.fmi.fmu_handle.FmuHandle`, the one
place where FMI is called. :class:`FunctionParticipant` wraps a pure Python step function
``step(state, inputs, t, h) -> (state, outputs) | None`` — the stand-ins of the tests, whose
answers are known.
"""

from __future__ import annotations

import copy
import io
import zipfile
from typing import Callable, Mapping, Sequence

import numpy as np

from master.errors import FmuError
from master.fmi.fmu_handle import FmuHandle


class FmuParticipant:
    """An FMU instance as a participant; ``outputs`` lists the variables :meth:`get` may
    read (array base names like ``uz`` or scalar names like ``tip_uz``)."""

    def __init__(self, handle: FmuHandle, outputs: Sequence[str]) -> None:
        self.handle = handle
        self.name = handle.name
        self._arrays = {n for n in outputs if n in handle._arrays}
        missing = [n for n in outputs if n not in self._arrays and n not in handle.vr]
        if missing:
            raise FmuError(f"{handle.path}: no output(s) {', '.join(missing)}: is this the "
                           f"right FMU, built by this version of aefmu?")
        self.output_names = tuple(outputs)

    # checkpoints ------------------------------------------------------------------------
    def save(self):
        return self.handle.get_state()

    def restore(self, token) -> None:
        self.handle.set_state(token)

    def free(self, token) -> None:
        self.handle.free_state(token)

    def serialize(self, token) -> bytes:
        return self.handle.serialize_state(token)

    def deserialize(self, blob: bytes):
        return self.handle.deserialize_state(blob)

    # stepping ---------------------------------------------------------------------------
    def set_inputs(self, inputs: Mapping[str, object]) -> None:
        for name, value in inputs.items():
            if name in self.handle._arrays:
                self.handle.set_array(name, value)
            else:
                self.handle.set_real(name, float(value))

    def advance(self, t: float, h: float) -> bool:
        return self.handle.do_step(t, h)

    def get(self, name: str):
        if name in self._arrays:
            return self.handle.get_array(name)
        return self.handle.get_real(name)

    def last_message(self) -> str:
        return self.handle.last_step_message()

    def close(self) -> None:
        self.handle.free()


class FunctionParticipant:
    """A pure Python step function as a participant.

    ``step(state, inputs, t, h)`` returns ``(new_state, outputs)`` or ``None`` to discard the
    step; it must not modify ``state`` or ``inputs``. ``outputs`` is a mapping of names to
    arrays or floats. The state must be copyable with :func:`copy.deepcopy` and, for
    :meth:`serialize`, a mapping of numpy arrays.
    """

    def __init__(self, name: str, step: Callable, state, outputs: Mapping[str, object],
                 inputs: Mapping[str, object] | None = None) -> None:
        self.name = name
        self._step = step
        self._state = state
        self._outputs = {k: copy.deepcopy(v) for k, v in outputs.items()}
        self._inputs = {k: copy.deepcopy(v) for k, v in (inputs or {}).items()}
        self.steps_taken = 0            # diagnostics: every call of the step function

    def save(self):
        return copy.deepcopy((self._state, self._outputs))

    def restore(self, token) -> None:
        self._state, self._outputs = copy.deepcopy(token)

    def free(self, token) -> None:
        pass

    def serialize(self, token) -> bytes:
        state, outputs = token
        buffer = io.BytesIO()
        arrays = {f"s.{k}": np.asarray(v) for k, v in state.items()}
        arrays.update({f"o.{k}": np.asarray(v) for k, v in outputs.items()})
        np.savez(buffer, **arrays)
        return buffer.getvalue()

    def deserialize(self, blob: bytes):
        """The token of a :meth:`serialize` blob; :class:`FmuError` naming this
        participant where the blob is truncated or corrupt."""
        try:
            with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
                state = {k[2:]: np.array(npz[k]) for k in npz.files if k.startswith("s.")}
                outputs = {k[2:]: np.array(npz[k]) for k in npz.files if k.startswith("o.")}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as err:
            raise FmuError(f"{self.name}: cannot restore a state of {len(blob)} bytes: it is "
                           f"truncated or corrupt ({type(err).__name__}: {err})") from None
        for k, v in outputs.items():
            if v.shape == ():
                outputs[k] = float(v)
        return state, outputs

    def set_inputs(self, inputs: Mapping[str, object]) -> None:
        for name, value in inputs.items():
            self._inputs[name] = np.array(value, dtype=float, copy=True) if np.ndim(
                value) else float(value)

    def advance(self, t: float, h: float) -> bool:
        self.steps_taken += 1
        result = self._step(self._state, dict(self._inputs), t, h)
        if result is None:
            return False
        self._state, outputs = result
        self._outputs.update(outputs)
        return True

    def get(self, name: str):
        value = self._outputs[name]
        return np.array(value, copy=True) if np.ndim(value) else float(value)

    def last_message(self) -> str:
        return "the step function discarded the step"

    def close(self) -> None:
        pass
