"""The FMUs as a new user meets them (issue 7, sections 2-4): defaults that run, errors
that reach the host without debug logging, no fmi2Fatal and no host crash on a bad
parameter, no hang on a tiny speed, no NaN output; plus the outputs the master needs
(az[k], the transfer's force balance).

Each test reproduces a report in the host it was found in: fmpy for most, libcosim
(libcosimpy, in a subprocess: its abort is the failure) and the plain C host.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
import time
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from fmu_fixtures import (TEST_CONFIG, aero_fmu, aero_fmu_with_lattice,  # noqa: F401
                          shell_fmu, standin_shell)
from master.fmi.build import _aero_build_data
from master.fmi.fmu_handle import FmuHandle
from fmu_fixtures import c_host, libpython, python_paths  # noqa: F401

DT = TEST_CONFIG.aero.dt


def _variables(fmu_path):
    return {v.name: v for v in read_model_description(str(fmu_path)).modelVariables}


# ----------------------------------------------------------------------------- section 2


def test_default_experiment_of_the_aero_fmu_runs_to_the_stop_time(aero_fmu):
    variables = _variables(aero_fmu)
    assert float(variables["U_inf"].start) == 25.0              # the paper's speed range
    result = simulate_fmu(str(aero_fmu), start_values={"alpha_deg": 2.0}, output=["CL"])
    experiment = read_model_description(str(aero_fmu)).defaultExperiment
    assert result["time"][-1] == pytest.approx(float(experiment.stopTime))
    assert len(result) == round(float(experiment.stopTime) / float(experiment.stepSize)) + 1
    assert (result["CL"] > 0.05).all()                          # lift from t = 0 on


def _core():
    from fmus.vlm_aero import VortexLattice
    from fmus.vlm_aero.transfer import Interface
    a, w = TEST_CONFIG.aero, TEST_CONFIG.wing
    vl = VortexLattice.delta_wing(root_chord=w.root_chord, span=w.span, n_chord=a.n_chord,
                                  n_span=a.n_span, wake_chords=a.wake_chords)
    build = _aero_build_data(TEST_CONFIG, None)
    return vl, Interface.for_lattice(vl, np.asarray(build["nodes"]),
                                     elements=np.asarray(build["elements"]))


def test_steady_wake_start_is_a_fixed_point_and_empty_is_impulsive(aero_fmu):
    U, alpha_deg = 22.0, 3.0
    vl, _ = _core()
    steady_cl = vl.steady(math.radians(alpha_deg), U, TEST_CONFIG.aero.rho_air).CL
    runs = {}
    for start in ("steady", "empty"):
        runs[start] = simulate_fmu(str(aero_fmu), stop_time=20 * DT, step_size=DT,
                                   start_values={"U_inf": U, "alpha_deg": alpha_deg,
                                                 "wake_start": start}, output=["CL"])["CL"]
    steady = runs["steady"]
    np.testing.assert_allclose(steady[1:], steady[1], rtol=1e-12)      # stays put
    assert steady[1] == pytest.approx(steady_cl, rel=1e-3)             # the steady answer
    assert steady[0] == pytest.approx(steady_cl, rel=1e-12)            # t = 0 outputs
    empty = runs["empty"]
    assert empty[0] == 0.0 and abs(empty[1] - steady_cl) > 0.5 * steady_cl   # impulsive


def test_shell_static_initial_state_starts_in_equilibrium(shell_fmu):
    from test_fmu_slave_shell import core_model
    pressure = 25.0
    mesh, model = core_model()
    n = len(mesh.nodes)
    static_uz = model.static(pressure=np.full(n, pressure))[:, 2]
    with FmuHandle(shell_fmu, "static") as fmu:
        fmu.initialize(parameters={"initial_state": "static"},
                       start_values={"p": np.full(n, pressure)})
        np.testing.assert_allclose(fmu.get_array("uz"), static_uz, rtol=0,
                                   atol=1e-9 * np.abs(static_uz).max())
        assert np.abs(fmu.get_array("az")).max() == 0.0
        for k in range(5):                                   # held load: it stays there
            assert fmu.do_step(k * 2e-3, 2e-3)
        drift = np.abs(fmu.get_array("uz") - static_uz).max()
    assert np.abs(static_uz).max() > 1e-4
    assert drift < 1e-5 * np.abs(static_uz).max(), drift


# ----------------------------------------------------------------------------- section 3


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


@pytest.mark.parametrize("fixture", ["shell_fmu", "aero_fmu"])
def test_every_variable_has_a_description(fixture, request):
    missing = [name for name, v in _variables(request.getfixturevalue(fixture)).items()
               if not v.description]
    assert missing == []


@pytest.mark.parametrize("fixture", ["shell_fmu", "aero_fmu"])
def test_fmpy_validate_is_clean(fixture, request):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(request.getfixturevalue(fixture))) == []


# ----------------------------------------------------------------------------- section 4


def test_tiny_speed_is_refused_within_seconds(aero_fmu, tmp_path):
    done = _run_python(f"""
        import time, fmpy
        t0 = time.perf_counter()
        result = fmpy.simulate_fmu({str(aero_fmu)!r}, start_values={{"U_inf": 1e-6}},
                                   stop_time=0.01)
        print("ROWS", len(result), "SECONDS", time.perf_counter() - t0)
    """, tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    out = done.stdout
    assert "U_inf = 1e-06 m/s" in out and "aero_dt = 0.0005 s" in out, out
    assert "wake_chords = 4.0 implies 3.048e+09 wake rows" in out, out
    assert float(out.split("SECONDS")[1]) < 30.0


def test_a_build_with_a_tiny_aero_step_is_refused_at_initialization(tmp_path):
    fmu_path = aero_fmu_with_lattice(tmp_path / "tiny_dt", dt=1e-300)   # [aero] dt = 1e-300
    t0 = time.perf_counter()
    with FmuHandle(fmu_path, "tiny-dt") as fmu:
        fmu.initialize(check_errors=False)
        assert fmu.do_step(0.0, 1e-3) is False
        assert "aero_dt: dt = 1e-300: must lie in [1e-06, 0.1] s" in fmu.messages[-1][1]
    assert time.perf_counter() - t0 < 30.0


def test_speed_dropped_mid_run_is_discarded_and_outputs_stay_finite(aero_fmu):
    with FmuHandle(aero_fmu, "drop") as fmu:
        fmu.initialize(parameters={"alpha_deg": 2.0})
        assert fmu.do_step(0.0, DT)
        before = fmu.get_array("p")
        fmu.set_real("U_inf", 1e-6)
        assert fmu.do_step(DT, DT) is False
        assert "wake rows" in fmu.messages[-1][1]
        for name, value in (("U_inf", math.nan), ("U_inf", math.inf)):
            fmu.set_real(name, value)
            assert fmu.do_step(DT, DT) is False
        fmu.set_real("U_inf", 25.0)
        uz = np.zeros(fmu.array_size("uz"))
        uz[3] = math.nan
        fmu.set_array("uz", uz)
        assert fmu.do_step(DT, DT) is False
        np.testing.assert_array_equal(fmu.get_array("p"), before)
        fmu.set_array("uz", np.zeros_like(uz))
        assert fmu.do_step(DT, DT)
        assert np.isfinite(fmu.get_array("p")).all()


# ----------------------------------------------------------------------------- issue 8


def test_az_is_the_newmark_acceleration(shell_fmu):
    h = 2.0e-3
    with FmuHandle(shell_fmu, "az") as fmu:
        fmu.initialize(parameters={"max_substep": h, "theory": "linear"})
        pressure = np.zeros(fmu.array_size("p"))
        pressure[-1] = 200.0
        fmu.set_array("p", pressure)
        history = []
        for k in range(4):
            assert fmu.do_step(k * h, h)
            history.append((fmu.get_array("vz"), fmu.get_array("az")))
        assert fmu.get_array("az")[-1] == fmu.get_real("tip_az")
    for (v0, a0), (v1, a1) in zip(history, history[1:]):       # gamma = 1/2
        np.testing.assert_allclose(v1 - v0, 0.5 * h * (a0 + a1), rtol=0,
                                   atol=1e-9 * np.abs(v1).max())
    assert np.abs(history[-1][1]).max() > 1.0


def test_force_balance_outputs_match_the_transfer(aero_fmu):
    vl, iface = _core()
    U, alpha = 24.0, math.radians(2.5)
    with FmuHandle(aero_fmu, "balance") as fmu:
        fmu.initialize(parameters={"alpha_deg": 2.5, "wake_start": "empty"},
                       start_values={"U_inf": U})
        n = fmu.array_size("uz")
        uz = 1e-3 * np.asarray(_aero_build_data(TEST_CONFIG, None)["nodes"])[:, 1] ** 2
        fmu.set_array("uz", uz)
        state = vl.initial_state(U, DT)
        for k in range(5):
            assert fmu.do_step(k * DT, DT)
            state, out = vl.step(state, iface.step_inputs(U, TEST_CONFIG.aero.rho_air,
                                                          alpha, uz, np.zeros(n)), DT)
        balance = iface.load_balance(out.dp)
        assert fmu.get_real("lift_lattice") == pytest.approx(balance.lift_aero, rel=1e-12)
        assert fmu.get_real("lift_nodes") == pytest.approx(balance.lift_struct, rel=1e-12)
        # independent: the nodal pressure times the nodal areas of the transfer
        assert fmu.get_real("lift_nodes") == pytest.approx(
            float(fmu.get_array("p") @ iface.node_area), rel=1e-12)
        for name, reference in (("lift_transfer_error", balance.lift_error),
                                ("pitching_transfer_error", balance.pitching_error),
                                ("rolling_transfer_error", balance.rolling_error)):
            assert fmu.get_real(name) == pytest.approx(reference, rel=1e-6, abs=1e-13)
        assert fmu.get_real("pitching_transfer_error") < 0.05


# ----------------------------------------------------------------------------- section 5


def test_blas_threads_limit_applies_inside_and_restores_after():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from fmus.fmi_common import BlasThreads

    def blas_threads():
        return [pool["num_threads"] for pool in threadpoolctl.threadpool_info()
                if pool["user_api"] == "blas"]

    before = blas_threads()
    if not before:
        pytest.skip("no BLAS library loaded that threadpoolctl controls")
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        with BlasThreads(1):
            assert blas_threads() == [1] * len(before)
        assert blas_threads() == [2] * len(before)              # the host's setting
    assert blas_threads() == before


def test_blas_threads_without_threadpoolctl_warns_and_goes_on(monkeypatch):
    from fmus.fmi_common import BlasThreads
    monkeypatch.setitem(sys.modules, "threadpoolctl", None)      # import fails
    limiter = BlasThreads(1)
    assert "threadpoolctl is not installed" in limiter.warning
    with limiter:
        pass
