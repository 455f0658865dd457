"""FMI helpers shared by the two FMU adapters (pythonfmu 0.7.0 slaves).

This module is copied into every FMU under a unique per-FMU name (``aefmu_shell_fmi``,
``aefmu_vlm_fmi``) because pythonfmu imports bundled modules by file name and caches them
per interpreter (DESIGN.md section 5). It therefore imports nothing from this project:
only numpy and pythonfmu.

Three jobs:

* :class:`PortTable` -- every Real variable of a slave lives in one flat float64 buffer;
  arrays are registered as FMI structured scalars ``name[k]``, k = 1..N, and the slave's
  ``get_real``/``set_real`` become one numpy fancy-index each.
* :func:`state_to_bytes` / :func:`state_from_bytes` -- a dict of numpy arrays to a
  self-checking byte blob (magic, kind, length, SHA-256, ``np.savez`` payload) and back,
  never pickle (``allow_pickle=False``), so restoring a blob cannot execute anything.
* :func:`complete_model_structure` -- adds ``<InitialUnknowns>`` (and ``<Outputs>`` if
  missing), unit definitions and a reproducible header to pythonfmu's XML so that
  ``fmpy validate`` is clean and builds are deterministic.
"""

from __future__ import annotations

import hashlib
import io
import math
import struct
import zipfile
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial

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
        self._slave = slave
        self._ports: dict[str, _Port] = {}
        self._n_slots = 0
        self._vr_slots: list[int] = []
        self.values = np.zeros(0)
        self._slot_of_vr = np.zeros(0, dtype=np.intp)
        self._settable = np.zeros(0, dtype=bool)
        self._tunable = np.zeros(0, dtype=bool)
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
               initial: Fmi2Initial | None = None) -> None:
        self._add(name, 1, False, causality, variability, unit)
        self._register_real(name, self._ports[name].offset, causality, variability,
                            None, description, initial)
        self._starts[name] = np.array([start], float)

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
        slots = self._slots(vrs)
        allowed = self._tunable[slots] if self.initialized else self._settable[slots]
        if not allowed.all():
            vr = np.asarray(vrs, dtype=np.intp)[~allowed][0]
            name = self._slave.vars[int(vr)].name
            when = "after initialization" if self.initialized else "at all"
            raise PortError(f"variable {name!r} cannot be set {when}")
        self.values[slots] = np.asarray(values, dtype=float)


def register_string_parameter(slave, name: str, allowed: tuple[str, ...], default: str,
                              description: str | None = None) -> None:
    """A fixed String parameter stored as ``slave.<name>`` (validated at initialization)."""
    setattr(slave, name, default)

    def setter(value: str) -> None:
        setattr(slave, name, str(value))

    slave.register_variable(String(name, causality=Fmi2Causality.parameter,
                                   variability=Fmi2Variability.fixed,
                                   description=description or f"one of {', '.join(allowed)}",
                                   getter=lambda: getattr(slave, name), setter=setter),
                            nested=False)


def register_integer(slave, name: str, causality: Fmi2Causality,
                     variability: Fmi2Variability, getter: Callable[[], int],
                     description: str | None = None) -> None:
    slave.register_variable(Integer(name, causality=causality, variability=variability,
                                    description=description, getter=getter), nested=False)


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
                       expected: Mapping[str, np.ndarray]) -> None:
    """Raise :class:`StateBlobError` unless ``state`` has exactly the keys and dtype kinds
    of ``expected`` (a state of this very instance) and the same shapes for the adapter's
    own ``fmu.*`` entries; the core checks the shapes of its ``core.*`` entries (a wake,
    for one, grows)."""
    if not isinstance(state, Mapping):
        raise StateBlobError(f"{kind}: an FMU state must be a mapping of arrays, got "
                             f"{type(state).__name__}")
    missing = sorted(set(expected) - set(state))
    extra = sorted(set(state) - set(expected))
    if missing or extra:
        raise StateBlobError(f"{kind}: state does not fit this FMU (missing {missing}, "
                             f"unexpected {extra})")
    for key, ref in expected.items():
        got = np.asarray(state[key])
        if key.startswith("fmu.") and got.shape != np.shape(ref):
            raise StateBlobError(f"{kind}: state entry {key!r} has shape {got.shape}, this "
                                 f"FMU needs {np.shape(ref)} (built for another mesh?)")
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

    def _require_ready(self, call: str) -> None:
        if not self._core_ready():
            raise StateBlobError(f"{self.KIND}: {call} before exitInitializationMode")

    def _get_fmu_state(self):
        self._require_ready("fmi2GetFMUstate")
        return copy_arrays(self._state_arrays())

    def _set_fmu_state(self, state):
        self._require_ready("fmi2SetFMUstate")
        check_state_arrays(self.KIND, state, self._state_arrays())
        self._restore_state(state)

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


def finite_in_range(name: str, value: float, lo: float, hi: float,
                    closed: bool = False) -> str | None:
    """Return an error message if ``value`` is not finite inside (lo, hi) / [lo, hi]."""
    ok = math.isfinite(value) and ((lo <= value <= hi) if closed else (lo < value < hi))
    if ok:
        return None
    brackets = "[]" if closed else "()"
    return f"{name} = {value!r}: must lie in {brackets[0]}{lo}, {hi}{brackets[1]}"
