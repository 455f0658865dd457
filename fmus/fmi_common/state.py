"""FMU states (part of :mod:`fmi_common`).

:func:`state_to_bytes` / :func:`state_from_bytes` -- a dict of numpy arrays to a
self-checking byte blob (magic, kind, length, SHA-256, ``np.savez`` payload) and back,
never pickle (``allow_pickle=False``), so restoring a blob cannot execute anything.
:class:`FmuStateMixin` -- pythonfmu's FMU-state hooks of an adapter, built on them.
"""

from __future__ import annotations

import hashlib
import io
import struct
import zipfile
from typing import Mapping

import numpy as np
from pythonfmu.enums import Fmi2Status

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
