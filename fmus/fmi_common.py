"""FMI helpers shared by the two FMU adapters (pythonfmu 0.7.0 slaves).

This module is copied into every FMU under a unique per-FMU name (``aefmu_shell_fmi``,
``aefmu_vlm_fmi``) because pythonfmu imports bundled modules by file name and caches them
per interpreter (docs/architecture.md). It therefore imports nothing from this project:
only numpy and pythonfmu.

Six jobs:

* :class:`PortTable` -- every Real variable of a slave lives in one flat float64 buffer;
  arrays are registered as FMI structured scalars ``name[k]``, k = 1..N, and the slave's
  ``get_real``/``set_real`` become one numpy fancy-index each.
* :func:`state_to_bytes` / :func:`state_from_bytes` -- a dict of numpy arrays to a
  self-checking byte blob (magic, kind, length, SHA-256, ``np.savez`` payload) and back,
  never pickle (``allow_pickle=False``), so restoring a blob cannot execute anything.
* :func:`complete_model_structure` -- adds ``<InitialUnknowns>`` (and ``<Outputs>`` if
  missing), unit definitions and a reproducible header to pythonfmu's XML so that
  ``fmpy validate`` is clean and builds are deterministic.
* :class:`HostLogger` and :class:`ReportingMixin` -- warnings and errors reach the host's
  logger whatever its debug-logging setting, and a refused value or a failed set-up never
  raises into pythonfmu (which would make the call fmi2Fatal, see below).
* :class:`StepGuardMixin` -- fmi2DoStep's guard, once for both adapters: refuse a step
  the instance must not take, snapshot, step, and on any exception roll back and report
  fmi2Discard with the reason.
* :class:`BlasThreads` -- the BLAS thread count of the FMU's numerical work (threadpoolctl).

Status codes under pythonfmu 0.7.0 (its C++ wrapper, ``fmi2.cpp`` and
``PySlaveInstance.cpp``): every Python exception, in any FMI function (fmi2SetReal and
fmi2SetString setters included), is turned into ``pythonfmu::fatal_error`` and returned
as **fmi2Fatal**; only a ``do_step`` that returns False gives fmi2Discard. No path from
Python returns fmi2Error. The wrapper's logger forwards the slave's messages only while
debug logging is on (``loggingOn`` of fmi2Instantiate / fmi2SetDebugLogging), errors
included. And libcosim (libcosimpy 0.0.6) aborts the whole process on fmi2Error as on
fmi2Fatal from fmi2SetReal or fmi2ExitInitializationMode: it throws from a thread-pool
worker. So the adapters never raise for bad input: a refused value is logged as an error
straight to the host's callback and the value is not taken; an instance whose set-up
failed reports the reason and returns fmi2Discard (with fmi2Terminated true) from every
fmi2DoStep.
"""

from __future__ import annotations

import ctypes
import hashlib
import io
import math
import struct
import sys
import traceback
import zipfile
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

# ----------------------------------------------------------------------------- ports


class PortError(ValueError):
    """A variable was set that may not be set now, or a port is unknown."""


@dataclass(frozen=True)
class _Port:
    name: str
    offset: int            # first slot in the flat buffer
    size: int              # 1 for a scalar
    is_array: bool
    causality: Fmi2Causality
    variability: Fmi2Variability
    unit: str | None


_SETTABLE = (Fmi2Causality.parameter, Fmi2Causality.input)


class PortTable:
    """Storage and value-reference bookkeeping for the Real variables of one slave.

    Register every variable first (:meth:`scalar`, :meth:`array`), then call
    :meth:`finalize`; after that ``table[name]`` is a float64 view of the port (shape
    ``(N,)`` for an array, ``(1,)`` for a scalar) and :meth:`get_real`/:meth:`set_real`
    serve the FMI calls with one fancy-index each. Integer and String variables stay
    ordinary pythonfmu variables with getters; their value references are interleaved with
    the Real ones, so the table keeps a map over all references.
    """

    def __init__(self, slave) -> None:
        self._slave = slave            # a ReportingMixin: _refuse(name, message), _accept(name)
        self._checks: dict[int, Callable[[float], str | None]] = {}
        self._ports: dict[str, _Port] = {}
        self._n_slots = 0
        self._vr_slots: list[int] = []
        self.values = np.zeros(0)
        self._slot_of_vr = np.zeros(0, dtype=np.intp)
        self._settable = np.zeros(0, dtype=bool)
        self._tunable = np.zeros(0, dtype=bool)
        self._checked = np.zeros(0, dtype=bool)
        self.initialized = False           # set by the slave after exitInitializationMode
        self.units: dict[str, str | None] = {}
        self._starts: dict[str, np.ndarray] = {}

    # registration ---------------------------------------------------------------------
    def _register_real(self, name: str, slot: int, causality, variability, start,
                       description, initial=None) -> None:
        table = self

        def getter() -> float:
            return float(table.values[slot])

        def setter(value: float) -> None:
            table.values[slot] = value

        kwargs = dict(causality=causality, variability=variability, description=description,
                      getter=getter, setter=setter if causality in _SETTABLE else None)
        if initial is not None:
            kwargs["initial"] = initial
        var = Real(name, start=start, **kwargs)
        self._slave.register_variable(var, nested=False)
        self._sync_vr(var.value_reference, slot)

    def _sync_vr(self, vr: int, slot: int) -> None:
        while len(self._vr_slots) < vr:
            self._vr_slots.append(-1)       # a non-Real variable registered in between
        self._vr_slots.append(slot)

    def scalar(self, name: str, causality: Fmi2Causality, variability: Fmi2Variability,
               start: float = 0.0, unit: str | None = None, description: str | None = None,
               initial: Fmi2Initial | None = None,
               check: Callable[[float], str | None] | None = None) -> None:
        """Register a scalar; ``check(value)`` returns None for an acceptable value, else
        the message that refuses it (validated at set time, see :meth:`set_real`)."""
        self._add(name, 1, False, causality, variability, unit)
        self._register_real(name, self._ports[name].offset, causality, variability,
                            None, description, initial)
        self._starts[name] = np.array([start], float)
        if check is not None:
            self._checks[self._ports[name].offset] = check

    def array(self, name: str, size: int, causality: Fmi2Causality,
              variability: Fmi2Variability, start: np.ndarray | float = 0.0,
              unit: str | None = None, description: str | None = None,
              initial: Fmi2Initial | None = None) -> None:
        """Register ``name[1] .. name[size]`` (FMI structured naming, 1-based)."""
        self._add(name, size, True, causality, variability, unit)
        offset = self._ports[name].offset
        for k in range(size):
            self._register_real(f"{name}[{k + 1}]", offset + k, causality, variability,
                                None, description, initial)
        self._starts[name] = np.broadcast_to(np.asarray(start, float), (size,)).copy()

    def _add(self, name, size, is_array, causality, variability, unit) -> None:
        if self._slot_of_vr.size:
            raise PortError(f"port {name!r} registered after finalize()")
        if name in self._ports:
            raise PortError(f"port {name!r} registered twice")
        self._ports[name] = _Port(name, self._n_slots, size, is_array, causality,
                                  variability, unit)
        self.units[name] = unit
        self._n_slots += size

    def finalize(self, n_variables: int) -> None:
        """Allocate the buffer; ``n_variables`` is ``len(slave.vars)`` (all types)."""
        self.values = np.zeros(self._n_slots)
        for name, start in self._starts.items():
            self[name][:] = start
        slots = self._vr_slots + [-1] * (n_variables - len(self._vr_slots))
        self._slot_of_vr = np.asarray(slots, dtype=np.intp)
        self._settable = np.zeros(self._n_slots, dtype=bool)
        self._tunable = np.zeros(self._n_slots, dtype=bool)
        self._checked = np.zeros(self._n_slots, dtype=bool)
        self._checked[list(self._checks)] = True
        for port in self._ports.values():
            sl = slice(port.offset, port.offset + port.size)
            if port.causality == Fmi2Causality.input or (
                    port.causality == Fmi2Causality.parameter
                    and port.variability == Fmi2Variability.tunable):
                self._tunable[sl] = True
            self._settable[sl] = port.causality in _SETTABLE

    # access ---------------------------------------------------------------------------
    def __getitem__(self, name: str) -> np.ndarray:
        port = self._ports[name]
        return self.values[port.offset:port.offset + port.size]

    def get(self, name: str) -> float:
        """Value of a scalar port."""
        return float(self.values[self._ports[name].offset])

    def names(self) -> Iterable[str]:
        return self._ports.keys()

    def port(self, name: str) -> _Port:
        return self._ports[name]

    def _slots(self, vrs) -> np.ndarray:
        vr = np.asarray(vrs, dtype=np.intp)
        if vr.size and (vr.min() < 0 or vr.max() >= self._slot_of_vr.size):
            raise PortError(f"unknown value reference in {vr.tolist()}")
        slots = self._slot_of_vr[vr]
        if (slots < 0).any():
            bad = vr[slots < 0].tolist()
            raise TypeError(f"value reference(s) {bad} are not of type Real")
        return slots

    def get_real(self, vrs) -> list[float]:
        return self.values[self._slots(vrs)].tolist()

    def set_real(self, vrs, values) -> None:
        """Store ``values`` at the value references ``vrs`` (one fancy-index when all are
        acceptable). A value that may not be set now (an output, a calculated parameter,
        a fixed parameter after initialization) or that its check refuses is not stored;
        each refusal goes to the slave's ``_refuse(name, message)``, never an exception
        (pythonfmu would make that fmi2Fatal)."""
        slots = self._slots(vrs)
        values = np.asarray(values, dtype=float)
        allowed = self._tunable[slots] if self.initialized else self._settable[slots]
        checked = allowed & self._checked[slots]
        if allowed.all() and not checked.any():
            self.values[slots] = values
            return
        keep = allowed.copy()
        vrs = np.asarray(vrs, dtype=np.intp)
        for i in np.flatnonzero(~allowed):
            name = self._slave.vars[int(vrs[i])].name
            self._slave._refuse(name, not_settable_message(
                name, float(values[i]), self.initialized,
                self._settable[slots[i]], float(self.values[slots[i]])))
        for i in np.flatnonzero(checked):
            name = self._slave.vars[int(vrs[i])].name
            message = self._checks[int(slots[i])](float(values[i]))
            if message:
                keep[i] = False
                self._slave._refuse(name, f"{message}; the value is refused and {name} "
                                          f"stays {float(self.values[slots[i]])!r}")
            else:
                self._slave._accept(name)
        self.values[slots[keep]] = values[keep]


def not_settable_message(name: str, value, initialized: bool, settable: bool,
                         current) -> str:
    """Why ``name = value`` is refused: not an input/parameter, or fixed after init."""
    if not settable:
        return (f"{name} = {value!r} refused: {name} is computed by the FMU and cannot be "
                f"set")
    return (f"{name} = {value!r} refused: {name} is a fixed parameter and cannot be set "
            f"after fmi2ExitInitializationMode (it stays {current!r})")


def register_string_parameter(slave, name: str, allowed: tuple[str, ...], default: str,
                              description: str) -> None:
    """A fixed String parameter stored as ``slave.<name>``, checked at set time: a value
    outside ``allowed``, or any value after initialization, is refused (see
    :meth:`PortTable.set_real`)."""
    setattr(slave, name, default)

    def setter(value: str) -> None:
        value = str(value)
        if slave.ports.initialized:
            slave._refuse(name, not_settable_message(name, value, True, True,
                                                     getattr(slave, name)))
        elif value not in allowed:
            slave._refuse(name, f"{name} = {value!r}: must be one of {', '.join(allowed)}; "
                                f"the value is refused and {name} stays "
                                f"{getattr(slave, name)!r}")
        else:
            slave._accept(name)
            setattr(slave, name, value)

    slave.register_variable(String(name, causality=Fmi2Causality.parameter,
                                   variability=Fmi2Variability.fixed,
                                   description=f"{description} (one of {', '.join(allowed)})",
                                   getter=lambda: getattr(slave, name), setter=setter),
                            nested=False)


def register_integer(slave, name: str, causality: Fmi2Causality,
                     variability: Fmi2Variability, getter: Callable[[], int],
                     description: str) -> None:
    """A read-only Integer (calculated parameter or output)."""
    slave.register_variable(Integer(name, causality=causality, variability=variability,
                                    description=description, getter=getter), nested=False)


def register_integer_parameter(slave, name: str, lo: int, hi: int, default: int,
                               description: str) -> None:
    """A fixed Integer parameter in [lo, hi] stored as ``slave.<name>``, checked at set
    time like :func:`register_string_parameter`."""
    setattr(slave, name, int(default))

    def setter(value: int) -> None:
        if slave.ports.initialized:
            slave._refuse(name, not_settable_message(name, value, True, True,
                                                     getattr(slave, name)))
        elif not lo <= int(value) <= hi:
            slave._refuse(name, f"{name} = {value!r}: must lie in [{lo}, {hi}]; the value "
                                f"is refused and {name} stays {getattr(slave, name)!r}")
        else:
            slave._accept(name)
            setattr(slave, name, int(value))

    slave.register_variable(Integer(name, causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    description=description, start=int(default),
                                    getter=lambda: getattr(slave, name), setter=setter),
                            nested=False)


# ----------------------------------------------------------------------------- logging


class _CallbackFunctions(ctypes.Structure):
    """fmi2CallbackFunctions (FMI 2.0 fmi2FunctionTypes.h)."""
    _fields_ = [("logger", ctypes.c_void_p), ("allocateMemory", ctypes.c_void_p),
                ("freeMemory", ctypes.c_void_p), ("stepFinished", ctypes.c_void_p),
                ("componentEnvironment", ctypes.c_void_p)]


# void logger(fmi2ComponentEnvironment, fmi2String instanceName, fmi2Status,
#             fmi2String category, fmi2String message, ...): called with no variadic
# arguments (libffi sets %al = 0 for the variadic callee on x86-64)
_LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                           ctypes.c_char_p, ctypes.c_char_p)


class HostLogger:
    """The host's fmi2CallbackLogger, called directly, whatever ``loggingOn`` is.

    pythonfmu 0.7.0 passes its C++ logger object to the slave as the integer keyword
    ``logger`` (a ``Fmi2Logger*``). That object (linux64, libstdc++) holds, after its
    vtable pointer and the ``debugLogging_`` flag, the instance name as a
    ``std::string`` at byte 16, the category vector at 48 and the host's
    ``const fmi2CallbackFunctions*`` at 72. The layout is verified before use: the flag
    must be 0 or 1 and the string must hold exactly this instance's name; otherwise (another
    platform or pythonfmu, or the adapter imported outside an FMU) :attr:`available` is
    False and messages go through pythonfmu's queue as before (shown with debug logging
    only).
    """

    def __init__(self, pointer, instance_name: str) -> None:
        self.available = False
        self._fn = self._env = None
        self._name = str(instance_name).encode("utf-8", errors="replace")
        try:
            self._bind(pointer)
        except (ValueError, TypeError, OverflowError, OSError):   # pragma: no cover
            self.available = False

    def _bind(self, pointer) -> None:
        if not sys.platform.startswith("linux") or isinstance(pointer, bool) or not (
                isinstance(pointer, int) and pointer > 4096):
            return
        word = ctypes.c_uint64
        if ctypes.c_uint8.from_address(pointer + 8).value not in (0, 1):
            return
        data, length = word.from_address(pointer + 16).value, word.from_address(pointer + 24).value
        if length != len(self._name) or data == 0:
            return
        if ctypes.string_at(data, length) != self._name:
            return
        callbacks = word.from_address(pointer + 72).value
        if callbacks == 0:
            return
        table = _CallbackFunctions.from_address(callbacks)
        if not table.logger:
            return
        self._fn = _LOGGER(table.logger)
        self._env = table.componentEnvironment
        self.available = True

    def send(self, status: Fmi2Status, category: str, message: str) -> bool:
        """Call the host's logger; False if it is not available. ``%`` is doubled: hosts
        treat the message as a printf format (FMI 2.0 section 2.1.5)."""
        if not self.available:
            return False
        text = message.replace("%", "%%").encode("utf-8", errors="replace")
        self._fn(self._env, self._name, int(status), category.encode(), text)
        return True


class ReportingMixin:
    """Messages, refused values and failed set-ups of an adapter, never raising.

    Call :meth:`_init_reporting` in ``__init__`` (after ``Fmi2Slave.__init__``) with its
    keyword arguments. Warnings and errors go to the host's logger directly
    (:class:`HostLogger`); OK-status (debug) messages through pythonfmu's queue, which
    the host sees with debug logging on. A refused value before initialization is kept
    in :attr:`_invalid` (a later acceptable value of the same variable clears it) and
    fails the set-up; a refused value after initialization, or a failed set-up, makes
    :attr:`_failure` the reason every later ``do_step`` reports with fmi2Discard.
    """

    KIND = "aefmu"

    def _init_reporting(self, kwargs) -> None:
        self._host_log = HostLogger(kwargs.get("logger"), kwargs.get("instance_name", ""))
        self._invalid: dict[str, str] = {}
        self._failure: str | None = None

    def report(self, message: str, status: Fmi2Status = Fmi2Status.ok) -> None:
        text = f"{self.KIND}: {message}"
        category = f"logStatus{status.name.capitalize()}"
        if category not in self.log_categories:
            category = "logAll"
        if status == Fmi2Status.ok or not self._host_log.send(status, category, text):
            self.log(text, status, category)

    def _refuse(self, name: str, message: str) -> None:
        if self.ports.initialized:
            self._failure = self._failure or message
            self.report(f"{message}; the FMU will discard every further step",
                        Fmi2Status.error)
        else:
            self._invalid[name] = message
            self.report(message, Fmi2Status.error)

    def _accept(self, name: str) -> None:
        if not self.ports.initialized:
            self._invalid.pop(name, None)

    #: exceptions of the adapter's set-up whose message says it all (others are
    #: reported with a traceback); the adapter adds its core's error class
    SETUP_ERRORS: tuple = (PortError,)

    def exit_initialization_mode(self):
        """Refuse to set up with invalid parameters; else the adapter's ``_set_up()``
        under its BLAS thread limit, any exception turned into a failed set-up (never
        into pythonfmu: that is fmi2Fatal), with ``_clear_core()`` undoing a partial one."""
        self.ports.initialized = True        # from now on fixed parameters are refused
        if self._invalid:
            self._fail_setup("invalid parameter(s): " + "; ".join(self._invalid.values()))
            return
        self._blas = BlasThreads(self.blas_threads)
        if self._blas.warning:
            self.report(self._blas.warning, Fmi2Status.warning)
        try:
            with self._blas:
                self._set_up()
        except Exception as err:  # noqa: BLE001 - the FMI boundary
            self._clear_core()
            self._fail_setup(str(err) if isinstance(err, self.SETUP_ERRORS) else (
                f"{type(err).__name__}: {err}\n{traceback.format_exc(limit=6)}"))

    def _fail_setup(self, reason: str) -> None:
        """Set-up failed: the instance stays uninitialized and every step is discarded."""
        self._failure = f"set-up failed: {reason}"
        self.report(f"fmi2ExitInitializationMode: {reason}; every fmi2DoStep will return "
                    f"fmi2Discard", Fmi2Status.error)

    def _refuse_step(self, current_time: float) -> bool:
        """True (and the reason reported) if this instance must not step."""
        if self._failure is None:
            return False
        self.report(f"step at t = {current_time:.9g} s refused: {self._failure}",
                    Fmi2Status.discard)
        return True


# ----------------------------------------------------------------------------- step guard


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


# ----------------------------------------------------------------------------- threads

#: allowed range of the ``blas_threads`` parameter of both FMUs (the FMU's own parameter:
#: this module is its one home)
BLAS_THREADS_RANGE = (1, 256)
BLAS_THREADS_DESCRIPTION = (
    "BLAS threads used by this FMU's numerical work (threadpoolctl limit applied during "
    "set-up and every step, the host's setting restored after); 1 is fastest for these "
    "small matrices and when several simulations share the cores")


class BlasThreads:
    """Limit BLAS threads to ``n`` around the FMU's work: ``with limiter: ...``.

    Uses threadpoolctl (a dependency of the project). If the host's Python lacks it,
    :attr:`warning` says so and the limiter does nothing.
    """

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self.warning: str | None = None
        self._controller = None
        self._active = None
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:
            self.warning = (f"blas_threads = {self.n} not applied: threadpoolctl is not "
                            f"installed in the host's Python ({sys.executable}); BLAS keeps "
                            f"its default thread count")
            return
        self._controller = ThreadpoolController()

    def __enter__(self):
        if self._controller is not None:
            self._active = self._controller.limit(limits=self.n, user_api="blas")
        return self

    def __exit__(self, *exc) -> None:
        if self._active is not None:
            self._active.restore_original_limits()
            self._active = None


# ----------------------------------------------------------------------------- state

MAGIC = b"AEFMU-STATE\x00"
FORMAT_VERSION = 1
_HEADER = struct.Struct("<12sHH Q 32s")      # magic, version, kind length, payload, sha256


class StateBlobError(ValueError):
    """A serialized FMU state is corrupt, truncated or belongs to another FMU."""


def state_to_bytes(kind: str, arrays: Mapping[str, np.ndarray]) -> bytes:
    """Serialize ``arrays`` (numeric or bool numpy arrays) into a checked blob.

    ``kind`` names the producer (e.g. ``"shell_structure"``) so that a state of one FMU
    is never mistaken for one of another.
    """
    buffer = io.BytesIO()
    clean = {}
    for key, value in arrays.items():
        arr = np.asarray(value)
        if arr.dtype.kind not in "biufc":
            raise StateBlobError(f"state entry {key!r} has dtype {arr.dtype}: only numeric "
                                 f"arrays are serialized")
        clean[key] = arr
    np.savez(buffer, **clean)
    payload = buffer.getvalue()
    kind_bytes = kind.encode("utf-8")
    header = _HEADER.pack(MAGIC, FORMAT_VERSION, len(kind_bytes), len(payload),
                          hashlib.sha256(payload).digest())
    return header + kind_bytes + payload


def state_from_bytes(blob: bytes, kind: str) -> dict[str, np.ndarray]:
    """Inverse of :func:`state_to_bytes`; raises :class:`StateBlobError` with the reason."""
    blob = bytes(blob)
    if len(blob) < _HEADER.size:
        raise StateBlobError(f"{kind}: serialized state of {len(blob)} bytes is too short "
                             f"to be an aefmu state")
    magic, version, kind_len, payload_len, digest = _HEADER.unpack_from(blob)
    if magic != MAGIC:
        raise StateBlobError(f"{kind}: not an aefmu FMU state (bad magic {magic[:12]!r})")
    if version != FORMAT_VERSION:
        raise StateBlobError(f"{kind}: state format version {version}, expected "
                             f"{FORMAT_VERSION}")
    start = _HEADER.size
    found_kind = blob[start:start + kind_len].decode("utf-8", errors="replace")
    if found_kind != kind:
        raise StateBlobError(f"{kind}: the state was saved by {found_kind!r}, not {kind!r}")
    payload = blob[start + kind_len:]
    if len(payload) != payload_len:
        raise StateBlobError(f"{kind}: state payload has {len(payload)} bytes, header says "
                             f"{payload_len} (truncated or padded)")
    if hashlib.sha256(payload).digest() != digest:
        raise StateBlobError(f"{kind}: state checksum mismatch (corrupt blob)")
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as npz:
            return {key: np.array(npz[key]) for key in npz.files}
    except (ValueError, OSError, zipfile.BadZipFile, KeyError) as err:
        raise StateBlobError(f"{kind}: state payload is not a valid array archive: "
                             f"{err}") from None


def check_state_arrays(kind: str, state: Mapping[str, np.ndarray],
                       expected: Mapping[str, np.ndarray],
                       optional: frozenset[str] = frozenset()) -> None:
    """Raise :class:`StateBlobError` unless ``state`` has exactly the keys and dtype kinds
    of ``expected`` (a state of this very instance) and the same shapes for the adapter's
    own ``fmu.*`` entries; the core checks the shapes of its ``core.*`` entries (a wake,
    for one, grows). Keys in ``optional`` may be absent: entries added by a later
    version whose default the core supplies (a state saved before them still restores)."""
    if not isinstance(state, Mapping):
        raise StateBlobError(f"{kind}: an FMU state must be a mapping of arrays, got "
                             f"{type(state).__name__}")
    missing = sorted(set(expected) - set(state) - optional)
    extra = sorted(set(state) - set(expected))
    if missing or extra:
        raise StateBlobError(f"{kind}: state does not fit this FMU (missing {missing}, "
                             f"unexpected {extra}): saved for another mesh or theory, or "
                             f"by another version of aefmu")
    for key, ref in expected.items():
        if key not in state:
            continue
        got = np.asarray(state[key])
        if key.startswith("fmu.") and got.shape != np.shape(ref):
            raise StateBlobError(f"{kind}: state entry {key!r} has shape {got.shape}, this "
                                 f"FMU needs {np.shape(ref)} (built for another mesh, or by "
                                 f"another version of aefmu?)")
        if got.dtype.kind != np.asarray(ref).dtype.kind:
            raise StateBlobError(f"{kind}: state entry {key!r} has dtype {got.dtype}, "
                                 f"expected {np.asarray(ref).dtype}")


def copy_arrays(arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Deep copy of a dict of arrays (the in-memory FMU state)."""
    return {key: np.array(value, copy=True) for key, value in arrays.items()}


class FmuStateMixin:
    """pythonfmu's FMU-state hooks (fmi2Get/Set/Serialize/DeSerializeFMUstate) for an
    adapter, put before ``Fmi2Slave`` in its bases.

    The adapter sets ``KIND`` and implements ``_core_ready()`` (set-up done),
    ``_state_arrays()`` (everything a step depends on, as named arrays: ``core.*`` from the
    core's own state_to_arrays, ``fmu.*`` the adapter's) and ``_restore_state(state)``
    (called with a mapping already checked against ``_state_arrays()``).
    """

    KIND = "aefmu"
    #: state entries a state saved by an earlier version may lack (see check_state_arrays)
    OPTIONAL_STATE_KEYS: frozenset[str] = frozenset()

    def _require_ready(self, call: str) -> None:
        if not self._core_ready():
            raise StateBlobError(f"{self.KIND}: {call} before exitInitializationMode")

    def _state_call(self, call: str, fn):
        """Run a state hook; an exception is reported to the host's logger before it
        reaches pythonfmu (which returns fmi2Fatal without a message)."""
        try:
            return fn()
        except Exception as err:  # noqa: BLE001 - the FMI boundary: say why, then fail
            reason = str(err) if isinstance(err, StateBlobError) else (
                f"{type(err).__name__}: {err}")
            self.report(f"{call} failed: {reason}", Fmi2Status.error)
            raise

    def _get_fmu_state(self):
        def get():
            self._require_ready("fmi2GetFMUstate")
            return copy_arrays(self._state_arrays())
        return self._state_call("fmi2GetFMUstate", get)

    def _set_fmu_state(self, state):
        def set_():
            self._require_ready("fmi2SetFMUstate")
            check_state_arrays(self.KIND, state, self._state_arrays(),
                               self.OPTIONAL_STATE_KEYS)
            self._restore_state(state)
        self._state_call("fmi2SetFMUstate", set_)

    @classmethod
    def _fmu_state_to_bytes(cls, state) -> bytes:
        return state_to_bytes(cls.KIND, state)

    @classmethod
    def _fmu_state_from_bytes(cls, blob) -> dict:
        return state_from_bytes(blob, cls.KIND)


def core_arrays(state: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The ``core.*`` entries of an FMU state, prefix removed, copied."""
    return {key[5:]: np.array(value, copy=True) for key, value in state.items()
            if key.startswith("core.")}


# ----------------------------------------------------------------------------- XML

FIXED_GENERATION_DATE = "2024-01-01T00:00:00+00:00"


def complete_model_structure(root: Element, ports: PortTable, guid: str) -> Element:
    """Make pythonfmu's model description complete and reproducible (in place).

    * ``guid`` replaces the random ``uuid1`` and the generation date is fixed, so that two
      builds of the same sources are byte-identical (the build derives the GUID from a
      hash of the FMU's contents).
    * ``unit`` attributes on Real variables and a matching ``<UnitDefinitions>``.
    * ``<ModelStructure>`` gets ``<Outputs>`` (one entry per output) and
      ``<InitialUnknowns>`` (outputs with initial calculated/approx, all calculated
      parameters), both in ascending index order as FMI 2.0 requires.
    """
    root.set("guid", guid)
    root.set("generationDateAndTime", FIXED_GENERATION_DATE)

    variables = root.find("ModelVariables")
    units_used: list[str] = []
    for sv in variables.findall("ScalarVariable"):
        real = sv.find("Real")
        if real is None:
            continue
        base = sv.get("name").split("[", 1)[0]
        unit = ports.units.get(base)
        if unit:
            real.set("unit", unit)
            if unit not in units_used:
                units_used.append(unit)
    if units_used:
        unit_defs = Element("UnitDefinitions")
        for unit in units_used:
            SubElement(unit_defs, "Unit", name=unit)
        # schema order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, unit_defs)

    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs, initial_unknowns = [], []
    for index, sv in enumerate(variables.findall("ScalarVariable"), start=1):
        causality, initial = sv.get("causality"), sv.get("initial")
        if causality == "output":
            outputs.append(index)
            if initial in (None, "calculated", "approx"):
                initial_unknowns.append(index)
        elif causality == "calculatedParameter":
            initial_unknowns.append(index)
    if outputs:
        node = SubElement(structure, "Outputs")
        for index in outputs:
            SubElement(node, "Unknown", index=str(index))
    if initial_unknowns:
        node = SubElement(structure, "InitialUnknowns")
        for index in initial_unknowns:
            SubElement(node, "Unknown", index=str(index))
    return root

