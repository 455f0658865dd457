"""Faults in CI: the coupling master against participants that fail on purpose
(tests/fault_participants.py) — one that discards every k-th step, one that returns NaN
in an output, one that raises inside a step, one whose state blob is truncated or
corrupt when it is read back.

Each time the master retries, halves or stops with one error in one line naming the
participant, the simulated time and the reason; a non-finite output is never accepted;
no file of the run folder is left half-written; the checkpoint before the fault is kept,
and a resume from it with a healthy participant gives bitwise the numbers of an
uninterrupted healthy run. The ramps run on the synthetic wing (three 20 ms holds, a
fraction of a second each; the plots, which take seconds, are switched off); the last
tests use the coarse real FMUs of the other FMU tests.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import re
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from fmu_fixtures import TEST_CONFIG, aero_fmu, shell_fmu  # noqa: F401
from fault_participants import (AERO_DT, N, RHO_AIR, THICKNESS, CorruptState, DiscardEvery,
                                NanOutput, RaiseInStep, damage, patched_open_case,
                                synthetic_case, synthetic_pair)
from master.config import Config
from master.coupling.engine import CoupledRun, Coupling, CouplingSettings, reference_scales
from master.coupling.faults import ParticipantError, call, non_finite
from master.errors import AefmuError, CouplingError, FmuError
from master.experiments.case import Case, open_case
from master.experiments.folder import RunFolder
from master.experiments.ramp import Ramp, RampOptions
from master.files import read_json

U = 20.0
SPEEDS = (16.0, 20.0, 24.0)
HOLD = 0.02                                   # s, each speed's fixed-time hold
T_FAULT = 0.031                               # s, in the second hold
SETTINGS = CouplingSettings()


# -- how a participant's failure reads ---------------------------------------------------
def test_a_participants_exception_becomes_one_line_naming_it_and_the_action():
    _, structure = synthetic_pair()

    def fmu_error():
        raise FmuError("structure: fmi2DoStep returned error: diverged\n  more detail")

    with pytest.raises(ParticipantError, match=r"^structure failed in its step: fmi2DoStep "
                                               r"returned error: diverged$") as info:
        call(structure, "step", fmu_error)
    assert (info.value.participant, info.value.action) == ("structure", "step")
    with pytest.raises(ParticipantError, match=r"^structure failed to take its inputs: "
                                               r"KeyError: 'p'$"):
        call(structure, "inputs", lambda: {}["p"])
    with pytest.raises(KeyboardInterrupt):             # Ctrl-C is never a participant's fault
        call(structure, "step", lambda: (_ for _ in ()).throw(KeyboardInterrupt()))
    assert call(structure, "outputs", structure.get, "tip_uz") == 0.0


def test_a_non_finite_output_is_counted():
    _, structure = synthetic_pair()
    assert non_finite(structure, "uz", np.zeros(3)) is None
    assert non_finite(structure, "uz", [np.nan, np.inf, -np.inf, 1.0]) == \
        "structure returned a non-finite uz (1 NaN and 2 infinite of 4 values)"
    assert non_finite(structure, "tip_uz", math.inf) == \
        "structure returned a non-finite tip_uz (1 infinite of 1 value)"


# -- the coupling loop alone -------------------------------------------------------------
def loop_on(aero=None, structure=None, settings=SETTINGS, on_failure=None):
    """(coupling, run) on the synthetic wing, ``aero``/``structure`` wrapping it."""
    oc = synthetic_case(U, aero, structure)
    coupling = Coupling(oc.aero, oc.structure, N, settings,
                        scales=reference_scales(THICKNESS, U, RHO_AIR))
    coupling.start()
    return coupling, CoupledRun(coupling, h0=AERO_DT, on_failure=on_failure)


def healthy_records(steps: int):
    _, run = loop_on()
    return [run.step(U) for _ in range(steps)]


def one_line_error(info) -> str:
    message = str(info.value)
    assert "\n" not in message and "Traceback" not in message, message
    return message


def test_every_kth_discarded_step_is_retried_at_half_size_and_the_run_goes_on():
    wrapped = []
    coupling, run = loop_on(structure=lambda s: wrapped.append(DiscardEvery(s, 25)) or
                            wrapped[-1])
    records = [run.step(U) for _ in range(60)]
    stand_in = wrapped[0]
    assert stand_in.discarded >= 4
    assert sum(r.rejections for r in records) == stand_in.discarded == coupling.stats.rejections
    steps = np.array([r.h for r in records])
    assert steps.min() == AERO_DT / 2 and steps.max() == AERO_DT       # halved, grew back
    assert all(math.isfinite(v) for r in records for v in (*r.tips.values(), r.lift))
    # the time grid stays exact: every step ends on a multiple of the smallest step
    ticks = np.array([r.t for r in records]) / (AERO_DT / 2)
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-9)


def test_a_participant_that_discards_every_step_stops_the_run_naming_it_and_the_time():
    saved = []
    _, run = loop_on(structure=lambda s: DiscardEvery(s, 1),
                     on_failure=lambda t, norms: saved.append(t) or "the/failure_state")
    with pytest.raises(CouplingError) as info:
        run.step(U)
    message = one_line_error(info)
    assert re.search(r"^coupled step at t = 0 s cannot be completed: the step was halved 6 "
                     r"times to 1\.56e-05 s and still structure discarded the step: stand-in: "
                     r"every 1th step is discarded", message), message
    assert message.endswith("last accepted state saved in the/failure_state")
    assert saved == [0.0]


@pytest.mark.parametrize("who, output", [
    ("structure", "uz"), ("structure", "vz"), ("structure", "az"), ("structure", "tip_uz"),
    ("structure", "tip_ux"), ("aero", "p"), ("aero", "lift")])
@pytest.mark.parametrize("method", ["iqn-ils", "explicit"])
def test_a_nan_in_any_output_is_never_accepted(who, output, method):
    """NaN from the first step on in an interface field (u_z, v_z, p) or in an output the
    master only records (a_z for the predictor, a tip channel, the lift), also with the
    explicit scheme that takes one pass: every attempt is rejected, halved, and the run
    stops naming the participant, the output and the time."""
    wrap = {who: lambda p: NanOutput(p, output, index=1 if np.ndim(p.get(output)) else None)}
    settings = dataclasses.replace(SETTINGS, method=method, max_halvings=2)
    _, run = loop_on(**wrap, settings=settings)
    with pytest.raises(CouplingError) as info:
        run.step(U)
    message = one_line_error(info)
    size = N if output in ("uz", "vz", "az", "p") else 1
    assert re.search(rf"^coupled step at t = 0 s cannot be completed: the step was halved 2 "
                     rf"times to 0\.00025 s and still {who} returned a non-finite {output} "
                     rf"\(1 NaN of {size} values?\)", message), message
    assert run.take_records() == []


def test_a_nan_in_one_step_is_retried_at_half_size_and_leaves_no_trace():
    wrapped = []
    _, run = loop_on(structure=lambda s: wrapped.append(
        NanOutput(s, "uz", after=5 * AERO_DT, index=0, times=1)) or wrapped[-1])
    records = [run.step(U) for _ in range(12)]
    assert wrapped[0].poisoned_steps == 1
    assert [r.rejections for r in records][5] == 1 and records[5].h == AERO_DT / 2
    assert all(math.isfinite(r.tips["tip_uz"]) for r in records)
    assert all(np.isfinite(list(r.residuals.values())).all() for r in records)
    # up to the fault, the numbers are the healthy run's
    assert records[:5] == healthy_records(5)


@pytest.mark.parametrize("error, reason", [
    (RuntimeError("stand-in: the solver blew up"),
     "RuntimeError: stand-in: the solver blew up"),
    (FmuError("structure: fmi2DoStep returned error: Newton diverged\nTraceback (most recent "
              "call last):\n  File ..."), "fmi2DoStep returned error: Newton diverged")])
def test_a_participant_that_raises_stops_the_run_at_once_with_the_state_saved(error, reason):
    """No retry (FMI keeps fmi2Discard for that): one line naming the participant, the
    time and the error (the first line of an FMU's message, without its traceback), and
    the last accepted state saved, with both participants back at it."""
    wrapped, saved = [], []
    coupling, run = loop_on(structure=lambda s: wrapped.append(
        RaiseInStep(s, at=5 * AERO_DT, error=error)) or wrapped[-1],
        on_failure=lambda t, norms: saved.append(
            (t, coupling.structure.get("uz"), coupling.aero.get("p"))) or "fs")
    for _ in range(5):
        run.step(U)
    before = coupling.structure.get("uz"), coupling.aero.get("p")
    with pytest.raises(CouplingError) as info:
        run.step(U)
    message = one_line_error(info)
    assert message == (f"coupled step at t = 0.005 s (h = 0.001 s) failed: structure failed "
                       f"in its step: {reason}; last accepted state saved in fs")
    assert isinstance(info.value.__cause__, ParticipantError)
    assert wrapped[0].raised == 1 and coupling.stats.rejections == 0
    assert saved[0][0] == pytest.approx(5 * AERO_DT)
    np.testing.assert_array_equal(saved[0][1], before[0])
    np.testing.assert_array_equal(saved[0][2], before[1])          # the aero had stepped


def test_an_aero_that_raises_is_named_and_the_structure_is_not_stepped():
    wrapped = []
    _, run = loop_on(aero=lambda a: RaiseInStep(a, at=0.0, error=ValueError("bad lattice")),
                     structure=lambda s: wrapped.append(DiscardEvery(s, 10 ** 9)) or
                     wrapped[-1])
    with pytest.raises(CouplingError, match=r"^coupled step at t = 0 s \(h = 0\.001 s\) "
                                            r"failed: aero failed in its step: ValueError: "
                                            r"bad lattice; last accepted state saved in "
                                            r"\(not saved\)$"):
        run.step(U)
    assert wrapped[0].steps == 0


@pytest.mark.parametrize("how", ["truncate", "flip"])
def test_a_state_that_cannot_be_restored_stops_the_run_without_saving_it(how):
    """The structure's token goes bad from 3 ms on: the master, restoring it for the
    next subiteration, stops with one line naming the participant, the time and the
    reason; the last accepted state is not saved from participants it could not bring
    back."""
    saved = []
    _, run = loop_on(structure=lambda s: CorruptState(s, on="restore", at=3 * AERO_DT,
                                                      how=how),
                     on_failure=lambda t, norms: saved.append(t) or "fs")
    for _ in range(3):
        run.step(U)
    with pytest.raises(CouplingError) as info:
        run.step(U)
    message = one_line_error(info)
    assert re.search(r"^coupled step at t = 0\.003 s \(h = 0\.001 s\) failed: structure failed "
                     r"to restore the state of the step's start: cannot restore a state of "
                     r"\d+ bytes: it is truncated or corrupt \(\w+: .*\); last accepted state "
                     r"not saved \(the participants could not be brought back to it\)$",
                     message), message
    assert saved == []


@pytest.mark.parametrize("how", ["truncate", "flip"])
def test_a_damaged_blob_is_refused_naming_the_participant_and_its_size(how):
    aero, structure = synthetic_pair()
    token = structure.save()
    blob = structure.serialize(token)
    bad = damage(blob, how)
    with pytest.raises(FmuError, match=rf"^structure: cannot restore a state of {len(bad)} "
                                       rf"bytes: it is truncated or corrupt \("):
        structure.deserialize(bad)
    copy = structure.deserialize(blob)                   # the intact blob still reads
    structure.restore(copy)


# -- a ramp on the synthetic wing ----------------------------------------------------------
OPTIONS = RampOptions(speeds=SPEEDS, dwell=HOLD, min_dwell=HOLD)


def ramp(out: Path, aero=None, structure=None, resume: bool = False) -> dict:
    """A ramp of the synthetic wing into ``out`` (``aero``/``structure`` wrap it)."""
    with patched_open_case(aero, structure), mock.patch.object(Ramp, "_plots",
                                                               lambda self: None):
        return Ramp(Config(), Case(), OPTIONS, SETTINGS, out,
                    start_equilibrium=False).run(resume=resume)


@pytest.fixture(scope="module")
def healthy(tmp_path_factory):
    """The uninterrupted healthy ramp: (summary, history, points)."""
    out = tmp_path_factory.mktemp("healthy") / "run"
    summary = ramp(out)
    folder = RunFolder(out)
    return summary, folder.history(), folder.points()


def assert_intact(out: Path) -> list[str]:
    """Every file of the folder complete: JSON and npz files read back, CSV files have
    rows as long as their header, no temporary file is left; the relative paths."""
    names = []
    for path in sorted(p for p in out.rglob("*") if p.is_file()):
        name = str(path.relative_to(out))
        names.append(name)
        assert not re.search(r"\.(part|tmp)$|~$", path.name), f"{name}: left half-written"
        assert path.stat().st_size > 0, f"{name}: empty"
        if path.suffix == ".json":
            read_json(path)
        elif path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as npz:
                for key in npz.files:
                    npz[key]
        elif path.suffix == ".csv":
            rows = list(csv.reader(path.read_text().splitlines()))
            assert rows and all(len(r) == len(rows[0]) for r in rows), f"{name}: ragged"
    return names


def assert_same_as_healthy(out: Path, healthy) -> None:
    summary, history, points = healthy
    folder = RunFolder(out)
    resumed = folder.history()
    assert set(resumed) == set(history)
    for key in history:
        np.testing.assert_array_equal(resumed[key], history[key], err_msg=key)
    assert [{k: v for k, v in p.items() if k != "wall_seconds"} for p in folder.points()] == \
        [{k: v for k, v in p.items() if k != "wall_seconds"} for p in points]
    assert {k: v for k, v in folder.summary().items() if k not in ("wall_seconds", "out")} == \
        {k: v for k, v in summary.items() if k not in ("wall_seconds", "out")}


def test_the_synthetic_ramp_resumes_bitwise(healthy, tmp_path):
    """The reference of the resume tests below: interrupted after its first speed (Ctrl-C
    in the second hold), the ramp resumed gives the uninterrupted one's numbers."""
    with pytest.raises(KeyboardInterrupt):
        ramp(tmp_path / "run", structure=lambda s: RaiseInStep(s, T_FAULT, KeyboardInterrupt()))
    ramp(tmp_path / "run", resume=True)
    assert_same_as_healthy(tmp_path / "run", healthy)


STOPPING_FAULTS = {
    "nan-in-uz": (lambda s: NanOutput(s, "uz", after=T_FAULT, index=2),
                  r"cannot be completed: the step was halved 6 times to 1\.56e-05 s and still "
                  r"structure returned a non-finite uz \(1 NaN of 4 values\)", True),
    "nan-in-tip": (lambda s: NanOutput(s, "tip_vz", after=T_FAULT),
                   r"cannot be completed: .* and still structure returned a non-finite "
                   r"tip_vz \(1 NaN of 1 value\)", True),
    "raises": (lambda s: RaiseInStep(s, T_FAULT),
               r"\(h = 0\.001 s\) failed: structure failed in its step: RuntimeError: "
               r"stand-in: the solver blew up", True),
    "corrupt-restore": (lambda s: CorruptState(s, on="restore", at=T_FAULT),
                        r"\(h = 0\.001 s\) failed: structure failed to restore the state of "
                        r"the step's start: cannot restore a state of \d+ bytes", False),
}


@pytest.mark.parametrize("fault", sorted(STOPPING_FAULTS))
def test_a_fault_stops_the_ramp_in_one_line_and_its_checkpoint_resumes(fault, healthy,
                                                                       tmp_path):
    """The ramp stops in its second hold with one line naming the participant, the time
    of the step and the reason; every file of its folder reads back; the last accepted
    state is saved where the participants could be brought back to it; the checkpoint
    of the first speed is kept, and a resume from it with a healthy structure gives the
    healthy ramp's numbers bitwise."""
    wrap, reason, state_saved = STOPPING_FAULTS[fault]
    out = tmp_path / "run"
    with pytest.raises(CouplingError) as info:
        ramp(out, structure=wrap)
    message = one_line_error(info)
    assert re.search(r"^coupled step at t = 0\.031 s " + reason, message), message
    names = assert_intact(out)
    assert "checkpoint/meta.json" in names
    meta = read_json(out / "checkpoint" / "meta.json")
    assert meta["index"] == 1 and meta["t"] == pytest.approx(HOLD)
    failure = RunFolder(out).failure_folder
    kept = f"; the checkpoint of the last completed speed is kept: aefmu ramp --resume {out}"
    assert message.endswith(kept)
    message = message[:-len(kept)]
    if state_saved:
        assert message.endswith(f"last accepted state saved in {failure}")
        assert read_json(failure / "meta.json")["t"] == pytest.approx(T_FAULT)
    else:
        assert message.endswith("last accepted state not saved (the participants could not "
                                "be brought back to it)")
        assert not failure.exists()
    # the history written at the failure holds every accepted step, all of them finite
    history = RunFolder(out).history()
    assert history["t"][-1] == pytest.approx(T_FAULT)
    assert all(np.isfinite(history[k]).all() for k in history)

    ramp(out, resume=True)
    assert_same_as_healthy(out, healthy)


def test_a_ramp_through_discarded_steps_finishes_and_counts_them(tmp_path):
    wrapped = []
    summary = ramp(tmp_path / "run", structure=lambda s: wrapped.append(
        DiscardEvery(s, 30)) or wrapped[-1])
    assert [p["U"] for p in summary["points"]] == list(SPEEDS)
    assert sum(p["rejected_steps"] for p in summary["points"]) == wrapped[0].discarded > 3
    history = RunFolder(tmp_path / "run").history()
    assert history["rejections"].sum() == wrapped[0].discarded
    assert history["h"].min() == AERO_DT / 2
    assert_intact(tmp_path / "run")


@pytest.mark.parametrize("how", ["truncate", "flip"])
def test_a_checkpoint_blob_the_participant_cannot_read_is_refused_and_kept(how, healthy,
                                                                          tmp_path):
    """The structure refuses its checkpoint's blob (read back damaged): the resume stops
    with an error naming it, writes nothing, and a resume with a healthy structure
    afterwards gives the healthy numbers."""
    out = tmp_path / "run"
    with pytest.raises(CouplingError):
        ramp(out, structure=lambda s: RaiseInStep(s, T_FAULT))
    before = {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with pytest.raises(AefmuError, match="structure") as info:
        ramp(out, structure=lambda s: CorruptState(s, on="deserialize", how=how),
             resume=True)
    assert "\n" not in str(info.value)
    after = {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    ramp(out, resume=True)
    assert_same_as_healthy(out, healthy)


def test_the_command_line_reports_a_fault_in_one_line(tmp_path, capsys):
    """``aefmu ramp --resume`` into a fault: exit status 2 and one line on stderr."""
    from master.cli.main import main

    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        ramp(out, structure=lambda s: RaiseInStep(s, T_FAULT, KeyboardInterrupt()))
    capsys.readouterr()
    with patched_open_case(structure=lambda s: RaiseInStep(s, T_FAULT)):
        assert main(["ramp", "--resume", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert [line for line in err if not line.startswith("t = ")] == [
        f"aefmu ramp: error: coupled step at t = 0.031 s (h = 0.001 s) failed: structure "
        f"failed in its step: RuntimeError: stand-in: the solver blew up; last accepted "
        f"state saved in {out / 'failure_state'}; the checkpoint of the last completed speed "
        f"is kept: aefmu ramp --resume {out}"]


# -- the coarse real FMUs ------------------------------------------------------------------
@pytest.fixture()
def real_case(shell_fmu, aero_fmu):  # noqa: F811
    oc = open_case(TEST_CONFIG, Case(alpha_deg=1.0), U,
                   fmus={"shell_structure": shell_fmu, "vlm_aero": aero_fmu})
    yield oc
    oc.close()


def real_loop(oc, aero=None, structure=None):
    coupling = Coupling(aero(oc.aero) if aero else oc.aero,
                        structure(oc.structure) if structure else oc.structure, oc.n_nodes,
                        CouplingSettings(max_halvings=2),
                        scales=reference_scales(oc.thickness, U, oc.rho_air))
    coupling.start()
    return CoupledRun(coupling, h0=oc.aero_dt)


def test_an_fmu_refuses_a_damaged_state_naming_itself_and_the_blob(real_case):
    """A damaged blob of the shell FMU is refused (pythonfmu answers fmi2Fatal without a
    message) with the instance and the blob's size, not an earlier call's message; in a
    coupled step the run stops at that step's time."""
    structure = real_case.structure
    token = structure.save()
    blob = structure.serialize(token)
    structure.free(token)
    for how in ("truncate", "flip"):
        bad = damage(blob, how)
        with pytest.raises(FmuError, match=rf"^structure: fmi2DeSerializeFMUstate of a state "
                                           rf"of {len(bad)} bytes failed \(status fatal\): no "
                                           rf"message from the FMU$"):
            structure.deserialize(bad)
    run = real_loop(real_case, structure=lambda s: CorruptState(s, on="restore",
                                                                at=2 * real_case.aero_dt))
    run.step(U)
    run.step(U)
    with pytest.raises(CouplingError) as info:
        run.step(U)
    assert re.search(r"^coupled step at t = 0\.001 s \(h = 0\.0005 s\) failed: structure "
                     r"failed to restore the state of the step's start: fmi2DeSerializeFMUstate "
                     r"of a state of \d+ bytes failed \(status fatal\)", one_line_error(info))


@pytest.mark.parametrize("who, output", [("structure", "tip_uz"), ("aero", "lift")])
def test_a_nan_from_an_fmu_is_never_accepted(real_case, who, output):
    run = real_loop(real_case, **{who: lambda p: NanOutput(p, output, after=real_case.aero_dt)})
    record = run.step(U)
    assert math.isfinite(record.tips["tip_uz"]) and math.isfinite(record.lift)
    with pytest.raises(CouplingError, match=rf"^coupled step at t = 0\.0005 s cannot be "
                                            rf"completed: the step was halved 2 times to "
                                            rf"0\.000125 s and still {who} returned a "
                                            rf"non-finite {output} \(1 NaN of 1 value\)"):
        run.step(U)
