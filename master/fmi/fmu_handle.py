"""One handle per FMU instance: the master's single choke point for FMI calls.

Value references are looked up once when the handle is created; array ports ``name[k]``
are read and written with ``fmi2GetReal``/``fmi2SetReal`` through ctypes buffers allocated
once per port; every status above fmi2Warning becomes :class:`FmuError`, except
fmi2Discard from ``fmi2DoStep``, which :meth:`FmuHandle.do_step` reports as ``False`` so
the caller can roll back and retry.

    with FmuHandle("build/vlm_aero.fmu", "aero") as aero:
        aero.initialize(parameters={"alpha_deg": 2.0}, start_values={"U_inf": 20.0})
        aero.set_array("uz", uz)
        ok = aero.do_step(t, dt)
        p = aero.get_array("p")
"""

from __future__ import annotations

import ctypes
import logging
import re
import shutil
import signal
import tempfile
import threading
from pathlib import Path
from typing import Mapping

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2FMUstate

from master.errors import FmuError

logger = logging.getLogger(__name__)

_OK, _WARNING, _DISCARD = 0, 1, 2
_STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}
_ARRAY_ELEMENT = re.compile(r"^(?P<base>[A-Za-z_][\w.]*)\[(?P<k>\d+)\]$")


# -- Ctrl-C ----------------------------------------------------------------------------------
# Python's SIGINT handler raises KeyboardInterrupt wherever Python runs when the signal
# arrives. During a co-simulation that is most often inside an FMU's own Python code
# (pythonfmu runs it in this interpreter), which turns the exception into a failed FMI
# call that the master then retries with a smaller step: Ctrl-C would go unnoticed. The
# handler below raises as Python's does and also records the interrupt; an FMI call
# through a handle during which it arrived then raises KeyboardInterrupt in the master.
_interrupt_pending = False


def _on_sigint(signum, frame) -> None:
    global _interrupt_pending
    _interrupt_pending = True
    raise KeyboardInterrupt


def watch_interrupts() -> None:
    """Install the SIGINT handler above, where Python's default one is in place and this
    is the main thread (signal handlers can be set only there); otherwise nothing."""
    if (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
        signal.signal(signal.SIGINT, _on_sigint)


def _raise_pending_interrupt() -> None:
    global _interrupt_pending
    if _interrupt_pending:
        _interrupt_pending = False
        raise KeyboardInterrupt("interrupted (SIGINT) during an FMU call")


class _ArrayPort:
    """Value references of ``name[1..N]`` and the buffers to move them in one FMI call."""

    def __init__(self, vrs: list[int]):
        n = len(vrs)
        self.n = n
        self.vr = (ctypes.c_uint * n)(*vrs)
        self.values = np.zeros(n)                       # owns the memory of the buffer
        self.buffer = self.values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class FmuHandle:
    """A co-simulation FMU instance (FMI 2.0) driven through fmpy's ctypes bindings.

    ``unzip_dir`` may be shared by several instances of the same FMU (pass the folder of
    a previous ``extract``); otherwise the handle extracts into a temporary folder it
    removes on :meth:`free`.
    """

    def __init__(self, fmu_path: str | Path, instance_name: str,
                 unzip_dir: str | Path | None = None, log_fmi: bool = True):
        self.path = Path(fmu_path)
        try:
            self.model_description = read_model_description(str(self.path))
        except Exception as err:  # noqa: BLE001 - fmpy raises plain Exception subclasses
            raise FmuError(f"{self.path}: cannot read modelDescription.xml: {err}") from err
        md = self.model_description
        if md.coSimulation is None:
            raise FmuError(f"{self.path}: not a co-simulation FMU")
        self._own_dir = unzip_dir is None
        self.unzip_dir = Path(unzip_dir) if unzip_dir else Path(
            extract(str(self.path), tempfile.mkdtemp(prefix=f"{md.coSimulation.modelIdentifier}_")))
        self.name = instance_name
        watch_interrupts()
        self.messages: list[tuple[int, str]] = []       # (status, message) from the FMU
        self.errors_logged = 0                          # messages of status error or fatal
        self.logged = 0                                 # every message so far
        self._step_since = 0                            # self.logged when do_step began

        self.variables = {v.name: v for v in md.modelVariables}
        self.vr = {name: v.valueReference for name, v in self.variables.items()}
        self.types = {name: v.type for name, v in self.variables.items()}
        groups: dict[str, dict[int, int]] = {}
        for v in md.modelVariables:
            match = _ARRAY_ELEMENT.match(v.name)
            if match and v.type == "Real":
                groups.setdefault(match["base"], {})[int(match["k"])] = v.valueReference
        self._arrays: dict[str, _ArrayPort] = {}
        for base, elements in groups.items():
            if sorted(elements) != list(range(1, len(elements) + 1)):
                raise FmuError(f"{self.path}: array {base}[k] is not numbered 1..N")
            self._arrays[base] = _ArrayPort([elements[k] for k in range(1, len(elements) + 1)])
        self._scalar_vr = (ctypes.c_uint * 1)()
        self._scalar_value = (ctypes.c_double * 1)()

        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(self.unzip_dir),
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=instance_name)
        self._get_real = self._fmu._functions["fmi2GetReal"]
        self._set_real = self._fmu._functions["fmi2SetReal"]
        self._do_step = self._fmu._functions["fmi2DoStep"]
        self._states: set[int] = set()
        self._instantiated = False
        try:
            self._fmu.instantiate(loggingOn=log_fmi, callbacks=self._callbacks())
        except Exception as err:  # noqa: BLE001
            raise FmuError(f"{self.name}: fmi2Instantiate failed: {err}; "
                           f"{self._last_messages()}") from err
        self._instantiated = True

    # ------------------------------------------------------------------ housekeeping
    def _callbacks(self):
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, \
            fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy import calloc, free

        def log_message(env, instance, status, category, message):
            text = message.decode("utf-8", errors="replace") if message else ""
            self.messages.append((status, text))
            del self.messages[:-200]
            self.logged += 1
            if status > _DISCARD:
                self.errors_logged += 1
            level = logging.DEBUG if status <= _OK else (
                logging.WARNING if status <= _DISCARD else logging.ERROR)
            logger.log(level, "%s [%s]: %s", self.name, _STATUS.get(status, status), text)

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(log_message)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callback_refs = callbacks                 # keep the thunks alive
        return callbacks

    def _last_messages(self, n: int = 3, since: int | None = None) -> str:
        """The last ``n`` messages, or fewer: those logged after ``since`` (a value of
        :attr:`logged`), so that an earlier call's message is not given as the reason."""
        if since is not None:
            n = min(n, self.logged - since)
        found = " | ".join(m for _, m in self.messages[-n:]) if n > 0 else ""
        return found or "no message from the FMU"

    def last_step_message(self) -> str:
        """The last message the FMU logged during the last :meth:`do_step`."""
        return self._last_messages(1, since=self._step_since)

    def _call(self, what: str, fn, *args):
        global _interrupt_pending
        _interrupt_pending = False         # an earlier one was delivered where it arrived
        since = self.logged
        try:
            return fn(*args)
        except Exception as err:  # noqa: BLE001 - fmpy's FMICallException is a bare Exception
            _raise_pending_interrupt()
            status = getattr(err, "status", None)
            raise FmuError(f"{self.name}: {what} failed (status "
                           f"{_STATUS.get(status, status)}): "
                           f"{self._last_messages(since=since)}") from err

    @staticmethod
    def _check(name: str, status: int, handle: "FmuHandle", since: int | None = None) -> None:
        if status > _WARNING:
            _raise_pending_interrupt()
            raise FmuError(f"{handle.name}: {name} returned {_STATUS.get(status, status)}: "
                           f"{handle._last_messages(since=since)}")

    # ------------------------------------------------------------------ life cycle
    def initialize(self, start_time: float = 0.0, parameters: Mapping | None = None,
                   start_values: Mapping | None = None, check_errors: bool = True) -> None:
        """setupExperiment, set parameters/start values (by name; arrays as arrays),
        enter and exit initialization mode (where the FMU does its heavy set-up).

        With ``check_errors`` an error message the FMU logs meanwhile (a refused value,
        a failed set-up) raises :class:`FmuError` with that message; without it the
        instance is left as the FMU leaves it (every step then discarded)."""
        errors_before = self.errors_logged
        self._call("fmi2SetupExperiment", self._fmu.setupExperiment, None, start_time)
        for values in (parameters or {}, start_values or {}):
            for name, value in values.items():
                self.set(name, value)
        self._call("fmi2EnterInitializationMode", self._fmu.enterInitializationMode)
        self._call("fmi2ExitInitializationMode", self._fmu.exitInitializationMode)
        # the aefmu FMUs refuse a bad value at set time with status OK and an error
        # message (pythonfmu 0.7.0 can return no fmi2Error, and libcosim aborts on
        # fmi2Fatal): an error logged while initialising fails the initialisation here
        if check_errors and self.errors_logged > errors_before:
            errors = [m for status, m in self.messages if status > _DISCARD]
            errors = errors[-(self.errors_logged - errors_before):]
            raise FmuError(f"{self.name}: initialization of {self.path.name} failed: "
                           f"{errors[0] if errors else 'see the FMU log'}")

    def do_step(self, t: float, h: float, no_rollback: bool = False) -> bool:
        """fmi2DoStep from ``t`` over ``h``; False on fmi2Discard (the FMU kept its state)."""
        global _interrupt_pending
        _interrupt_pending = False         # an earlier one was delivered where it arrived
        self._step_since = self.logged
        status = self._do_step(self._fmu.component, ctypes.c_double(t), ctypes.c_double(h),
                               ctypes.c_int(1 if no_rollback else 0))
        if _interrupt_pending:
            _raise_pending_interrupt()
        if status == _DISCARD:
            return False
        self._check("fmi2DoStep", status, self, since=self._step_since)
        return True

    def terminate(self) -> None:
        self._call("fmi2Terminate", self._fmu.terminate)

    def free(self) -> None:
        """Free all FMU states still held, the instance and the unzipped folder."""
        if self._instantiated:
            for address in list(self._states):
                self.free_state(fmi2FMUstate(address))
            self._fmu.fmi2FreeInstance(self._fmu.component)
            self._instantiated = False
            # the library stays loaded: pythonfmu keeps one interpreter per process and
            # unloading it while other instances live would finalize Python under them
        if self._own_dir:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)
            self._own_dir = False

    def __enter__(self) -> "FmuHandle":
        return self

    def __exit__(self, *exc) -> None:
        self.free()

    # ------------------------------------------------------------------ values
    def array_size(self, name: str) -> int:
        return self._arrays[name].n

    def get_array(self, name: str, out: np.ndarray | None = None) -> np.ndarray:
        """All elements of ``name[1..N]`` in one fmi2GetReal; a copy (or written to out)."""
        port = self._arrays[name]
        self._check("fmi2GetReal", self._get_real(self._fmu.component, port.vr, port.n,
                                                  port.buffer), self)
        if out is None:
            return port.values.copy()
        out[...] = port.values
        return out

    def set_array(self, name: str, values) -> None:
        port = self._arrays[name]
        port.values[:] = values
        self._check("fmi2SetReal", self._set_real(self._fmu.component, port.vr, port.n,
                                                  port.buffer), self)

    def get_real(self, name: str) -> float:
        self._scalar_vr[0] = self.vr[name]
        self._check("fmi2GetReal", self._get_real(self._fmu.component, self._scalar_vr, 1,
                                                  self._scalar_value), self)
        return float(self._scalar_value[0])

    def set_real(self, name: str, value: float) -> None:
        self._scalar_vr[0] = self.vr[name]
        self._scalar_value[0] = value
        self._check("fmi2SetReal", self._set_real(self._fmu.component, self._scalar_vr, 1,
                                                  self._scalar_value), self)

    def get(self, name: str):
        """Any variable by name (Real, Integer, Boolean, String); arrays by base name."""
        if name in self._arrays:
            return self.get_array(name)
        kind = self._type(name)
        if kind == "Real":
            return self.get_real(name)
        getter = {"Integer": self._fmu.getInteger, "Boolean": self._fmu.getBoolean,
                  "String": self._fmu.getString}[kind]
        value = self._call(f"fmi2Get{kind}({name})", getter, [self.vr[name]])[0]
        return value.decode() if isinstance(value, bytes) else value

    def set(self, name: str, value) -> None:
        if name in self._arrays:
            return self.set_array(name, value)
        kind = self._type(name)
        if kind == "Real":
            return self.set_real(name, float(value))
        setter = {"Integer": self._fmu.setInteger, "Boolean": self._fmu.setBoolean,
                  "String": self._fmu.setString}[kind]
        self._call(f"fmi2Set{kind}({name})", setter, [self.vr[name]], [value])

    def _type(self, name: str) -> str:
        try:
            return self.types[name]
        except KeyError:
            raise FmuError(f"{self.name}: no variable {name!r} in {self.path.name}") from None

    # ------------------------------------------------------------------ FMU state
    def get_state(self) -> fmi2FMUstate:
        """A new FMU state (free it with :meth:`free_state`; :meth:`free` frees the rest)."""
        state = self._call("fmi2GetFMUstate", self._fmu.getFMUstate)
        self._states.add(state.value)
        return state

    def set_state(self, state: fmi2FMUstate) -> None:
        self._call("fmi2SetFMUstate", self._fmu.setFMUstate, state)

    def free_state(self, state: fmi2FMUstate) -> None:
        self._states.discard(state.value)
        self._call("fmi2FreeFMUstate", self._fmu.freeFMUstate, state)

    def serialize_state(self, state: fmi2FMUstate) -> bytes:
        return self._call("fmi2SerializeFMUstate", self._fmu.serializeFMUstate, state)

    def deserialize_state(self, blob: bytes) -> fmi2FMUstate:
        """A new FMU state from a :meth:`serialize_state` blob; :class:`FmuError` naming
        the instance and the blob's size where the FMU refuses it (a pythonfmu FMU
        refuses a truncated or corrupt blob with fmi2Fatal and no message)."""
        state = self._call(f"fmi2DeSerializeFMUstate of a state of {len(blob)} bytes",
                           self._fmu.deSerializeFMUstate, blob)
        self._states.add(state.value)
        return state
