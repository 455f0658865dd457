"""The Real, Integer and String variables of a slave (part of :mod:`fmi_common`).

:class:`PortTable` -- every Real variable of a slave lives in one flat float64 buffer;
arrays are registered as FMI structured scalars ``name[k]``, k = 1..N, and the slave's
``get_real``/``set_real`` become one numpy fancy-index each. The ``register_*`` functions
add the fixed String and Integer parameters and the read-only Integers, checked at set
time. A refused value never raises: it goes to the slave's ``_refuse`` (see
:mod:`.reporting`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial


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
