"""FMU state blobs: data, never code; clear errors; no memory growth over 10,000 cycles."""

from __future__ import annotations

import gc
import io
import pickle
import resource
import tracemalloc

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmus import fmi_common
from fmu_fixtures import aero_fmu, shell_fmu, standin_shell  # noqa: F401
from master.errors import FmuError
from master.fmi.fmu_handle import FmuHandle


def sample_state():
    return {"core.u": np.arange(12.0).reshape(4, 3), "core.n": np.array(3, dtype=np.int64),
            "fmu.flag": np.array(True)}


def test_round_trip_is_exact():
    blob = fmi_common.state_to_bytes("shell_structure", sample_state())
    back = fmi_common.state_from_bytes(blob, "shell_structure")
    assert sorted(back) == sorted(sample_state())
    for key, value in sample_state().items():
        np.testing.assert_array_equal(back[key], value)
        assert back[key].dtype == value.dtype


def _with_payload(payload: bytes, kind: str = "shell_structure") -> bytes:
    """A blob with a valid header around an arbitrary payload (an attacker's view)."""
    import hashlib
    header = fmi_common._HEADER.pack(fmi_common.MAGIC, fmi_common.FORMAT_VERSION,
                                     len(kind), len(payload), hashlib.sha256(payload).digest())
    return header + kind.encode() + payload


class _Boom:
    def __reduce__(self):
        return (print, ("pickle executed",))


@pytest.mark.parametrize("make, message", [
    (lambda b: b[:10], "too short"),
    (lambda b: b"X" + b[1:], "bad magic"),
    (lambda b: b[:-1], "truncated"),
    (lambda b: b[:-5] + bytes([b[-5] ^ 1]) + b[-4:], "checksum"),
    (lambda b: fmi_common.state_to_bytes("vlm_aero", sample_state()), "saved by 'vlm_aero'"),
    (lambda b: pickle.dumps(sample_state()), "bad magic"),
    (lambda b: _with_payload(pickle.dumps(_Boom())), "not a valid array archive"),
])
def test_corrupt_or_foreign_blob_is_rejected(make, message, capsys):
    good = fmi_common.state_to_bytes("shell_structure", sample_state())
    with pytest.raises(fmi_common.StateBlobError, match=message):
        fmi_common.state_from_bytes(make(good), "shell_structure")
    assert "pickle executed" not in capsys.readouterr().out


def test_object_arrays_are_never_loaded(capsys):
    buffer = io.BytesIO()
    np.savez(buffer, evil=np.array([_Boom()], dtype=object))       # pickled inside the npz
    with pytest.raises(fmi_common.StateBlobError, match="not a valid array archive"):
        fmi_common.state_from_bytes(_with_payload(buffer.getvalue()), "shell_structure")
    assert "pickle executed" not in capsys.readouterr().out
    with pytest.raises(fmi_common.StateBlobError, match="only numeric"):
        fmi_common.state_to_bytes("x", {"evil": np.array([object()], dtype=object)})


@pytest.mark.parametrize("which, other", [("shell_fmu", "aero_fmu"), ("aero_fmu", "shell_fmu")])
def test_a_foreign_state_gets_an_error_status_and_the_instance_lives_on(which, other, request):
    paths = {name: request.getfixturevalue(name) for name in (which, other)}
    with FmuHandle(paths[other], "other") as donor:
        donor.initialize(start_values={"U_inf": 20.0} if other == "aero_fmu" else None)
        foreign = donor.serialize_state(donor.get_state())
    with FmuHandle(paths[which], "victim") as fmu:
        fmu.initialize(start_values={"U_inf": 20.0} if which == "aero_fmu" else None)
        with pytest.raises(FmuError, match="saved by"):
            fmu.deserialize_state(foreign)
        with pytest.raises(FmuError, match="not an aefmu FMU state"):
            fmu.deserialize_state(b"\0" * 64)
        assert fmu.do_step(0.0, 1e-3)                   # the instance is still usable
        fmu.get_state()
    gc.collect()                                        # no double release (see build.py)


def _rss_kib() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() // 1024


def test_memory_does_not_grow_over_10000_state_cycles(standin_shell, tmp_path):
    md = read_model_description(str(standin_shell))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(standin_shell), str(tmp_path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="memory")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 1e-3)

    def cycles(n):
        for _ in range(n):
            state = fmu.getFMUstate()
            fmu.setFMUstate(state)
            fmu.freeFMUstate(state)

    cycles(1000)                                         # warm-up: caches, allocator pools
    gc.collect()
    tracemalloc.start()
    rss_before = _rss_kib()
    snapshot_before = tracemalloc.take_snapshot()
    cycles(10_000)
    gc.collect()
    grown = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(snapshot_before,
                                                                            "filename"))
    rss_grown = _rss_kib() - rss_before
    tracemalloc.stop()
    state_bytes = len(fmu.serializeFMUstate(fmu.getFMUstate()))
    fmu.terminate()
    fmu.freeInstance()
    # one leaked state per cycle would be 10,000 x its size (about 80 MB here)
    print(f"tracemalloc growth {grown} B, RSS growth {rss_grown} KiB, state {state_bytes} B")
    assert grown < 64 * 1024, grown
    assert rss_grown < 4 * 1024, (rss_grown, state_bytes)


def _blob_without(handle: FmuHandle, key: str) -> bytes:
    """This instance's state re-packed without one entry (as an older version saved it)."""
    state = handle.get_state()
    arrays = fmi_common.state_from_bytes(handle.serialize_state(state), "shell_structure")
    handle.free_state(state)
    del arrays[key]
    return fmi_common.state_to_bytes("shell_structure", arrays)


def test_a_shell_state_saved_before_generalized_alpha_restores_exactly(shell_fmu):
    """A state of the builds before generalized alpha (no a_hat) was stepped with the
    average acceleration, where a_hat is a: it restores exactly under that integrator."""
    with FmuHandle(shell_fmu, "old") as fmu:
        fmu.initialize(parameters={"rho_infinity": 1.0})
        fmu.set_array("p", np.full(fmu.array_size("p"), 30.0))
        fmu.do_step(0.0, 1e-3)
        full = fmu.get_state()
        old = fmu.deserialize_state(_blob_without(fmu, "core.a_hat"))
        results = []
        for state in (full, old):
            fmu.set_state(state)
            fmu.do_step(1e-3, 1e-3)
            results.append((fmu.get_array("uz").copy(), fmu.get_array("vz").copy()))
        np.testing.assert_array_equal(results[0][0], results[1][0])
        np.testing.assert_array_equal(results[0][1], results[1][1])
        assert np.abs(results[0][1]).max() > 0                # the step did move the plate


def test_a_state_missing_an_entry_is_refused_with_the_reason(shell_fmu):
    with FmuHandle(shell_fmu, "victim") as fmu:
        fmu.initialize()
        fmu.do_step(0.0, 1e-3)
        token = fmu.deserialize_state(_blob_without(fmu, "core.u"))
        with pytest.raises(FmuError, match=r"missing \['core.u'\].*another version"):
            fmu.set_state(token)
