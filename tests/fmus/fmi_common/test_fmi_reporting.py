"""Messages of the adapters reach the host (fmi_common.reporting, HostLogger and
ReportingMixin, issue 7 section 3): errors that reach the host without debug logging, no
fmi2Fatal and no host crash on a bad parameter, in the host each report was found in: fmpy,
libcosim (libcosimpy, in a subprocess: its abort is the failure) and the plain C host."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import zipfile

import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from fmu_fixtures import TEST_CONFIG, aero_fmu, standin_shell  # noqa: F401
from fmu_fixtures import c_host, libpython, python_paths  # noqa: F401

DT = TEST_CONFIG.aero.dt


def _variables(fmu_path):
    return {v.name: v for v in read_model_description(str(fmu_path)).modelVariables}


@pytest.mark.parametrize("which, name, value, message", [
    ("shell", "nu", 0.7, "nu = 0.7: must lie in (-1, 0.5)"),
    ("shell", "thickness", -1.0, "thickness = -1.0: must lie in (0, inf) m"),
    ("aero", "alpha_deg", 30.0, "alpha_deg = 30.0: must lie in [-15, 15] deg"),
])
def test_fmpy_prints_the_reason_without_debug_logging(which, name, value, message, request,
                                                      capfd):
    fmu_path = request.getfixturevalue("standin_shell" if which == "shell" else "aero_fmu")
    result = simulate_fmu(str(fmu_path), start_values={name: value}, stop_time=0.01)
    out = capfd.readouterr().out
    assert f"[ERROR] {'shell_structure' if which == 'shell' else 'vlm_aero'}: {message}" in out
    assert "[DISCARD]" in out and "set-up failed" in out
    assert result["time"][-1] == 0.0                          # stopped at t = 0, no step


def _run_python(script: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(script)],
                          capture_output=True, text=True, timeout=300, cwd=cwd)


@pytest.mark.parametrize("which, name, value", [("aero", "alpha_deg", 30.0),
                                                ("shell", "thickness", -1.0)])
def test_libcosim_survives_a_bad_parameter(which, name, value, request, tmp_path):
    pytest.importorskip("libcosimpy")
    fmu_path = request.getfixturevalue("standin_shell" if which == "shell" else "aero_fmu")
    vr = {n: v.valueReference for n, v in _variables(fmu_path).items()}
    done = _run_python(f"""
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimSlave import CosimLocalSlave
        execution = CosimExecution.from_step_size(step_size=500_000)
        index = execution.add_local_slave(CosimLocalSlave(fmu_path={str(fmu_path)!r},
                                                          instance_name="bad"))
        execution.real_initial_value(index, {vr[name]}, {value!r})
        print("STEP", execution.step(2), flush=True)
        print("ALIVE", flush=True)
    """, tmp_path)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert "STEP False" in done.stdout and "ALIVE" in done.stdout
    assert f"{name} = {value!r}: must lie in" in done.stdout + done.stderr


def test_c_host_sees_the_error_with_logging_off(aero_fmu, c_host, tmp_path):  # noqa: F811
    with zipfile.ZipFile(aero_fmu) as zf:
        zf.extractall(tmp_path / "unzipped")
    md = read_model_description(str(aero_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    env = dict(os.environ, LD_PRELOAD=str(libpython()), PYTHONPATH=python_paths())
    args = [str(c_host), str((tmp_path / "unzipped").resolve()),
            md.coSimulation.modelIdentifier, md.guid, "3", repr(DT), "--logging-off",
            "--param", f"{vr['alpha_deg']}=30", "--get", str(vr["CL"])]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300, env=env)
    assert "alpha_deg = 30.0: must lie in [-15, 15] deg" in done.stderr, done.stderr
    assert "fmu_host: fmi2DoStep returned status 2" in done.stderr     # discard, not fatal
    assert done.returncode == 3 and "Fatal" not in done.stderr


class _Recorder:
    """An fmpy FMU2Slave with loggingOn = False and a logger that keeps the messages."""

    def __init__(self, fmu_path, tmp_path):
        md = read_model_description(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages = []
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path),
                                                                  str(tmp_path)),
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="recorder")

        def logger(env, instance, status, category, message):
            self.messages.append((status, message.decode()))

        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy import calloc, free
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = callbacks
        self.fmu.instantiate(callbacks=callbacks, loggingOn=False)

    def initialize(self, reals=None):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in (reals or {}).items():
            self.fmu.setReal([self.vr[name]], [value])
        self.fmu.exitInitializationMode()

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def test_fixed_string_parameter_is_refused_after_initialization(standin_shell, tmp_path):
    host = _Recorder(standin_shell, tmp_path)
    host.initialize()
    host.fmu.doStep(0.0, 1e-3)
    host.fmu.setString([host.vr["theory"]], ["foo"])               # status OK (see docs)
    assert host.fmu.getString([host.vr["theory"]]) == [b"corotational"]
    assert any(status == 3 and "theory = 'foo' refused: theory is a fixed parameter" in text
               for status, text in host.messages), host.messages
    with pytest.raises(FMICallException) as err:                  # and stepping stops
        host.fmu.doStep(1e-3, 1e-3)
    assert err.value.status == 2                                  # fmi2Discard
    assert "theory = 'foo' refused" in host.messages[-1][1]
    host.close()


def test_warnings_and_debug_messages_follow_fmi_logging_rules(standin_shell, tmp_path):
    """loggingOn = False: errors and discards arrive, OK-status messages do not."""
    host = _Recorder(standin_shell, tmp_path)
    host.initialize()
    host.fmu.setReal([host.vr["p[1]"]], [1e9])                    # the stand-in fails
    with pytest.raises(FMICallException):
        host.fmu.doStep(0.0, 1e-3)
    assert [status for status, _ in host.messages] == [2]
    assert "ConvergenceError" in host.messages[0][1]
    host.close()
