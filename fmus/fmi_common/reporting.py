"""Messages of an adapter to the host (part of :mod:`fmi_common`).

:class:`HostLogger` and :class:`ReportingMixin` -- warnings and errors reach the host's
logger whatever its debug-logging setting, and a refused value or a failed set-up never
raises into pythonfmu (which would make the call fmi2Fatal, see below).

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
import sys
import traceback

from pythonfmu.enums import Fmi2Status

from .ports import PortError
from .threads import BlasThreads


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
