"""vlm_aero.fmu alone in fmpy: impulsive start, harmonic motion against the core, rollback;
and as a new user meets it: the default experiment, the wake start, refused speeds and
aerodynamic steps, the force-balance outputs."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from fmu_fixtures import TEST_CONFIG, aero_fmu, aero_fmu_with_lattice  # noqa: F401
from master.fmi.build import _aero_build_data
from master.errors import FmuError
from master.fmi.fmu_handle import FmuHandle

U, ALPHA_DEG, RHO = 20.0, 2.0, 1.225
DT = TEST_CONFIG.aero.dt


def core():
    from fmus.vlm_aero import VortexLattice
    from fmus.vlm_aero.transfer import Interface
    a, w = TEST_CONFIG.aero, TEST_CONFIG.wing
    vl = VortexLattice.delta_wing(root_chord=w.root_chord, span=w.span, n_chord=a.n_chord,
                                  n_span=a.n_span, wake_chords=a.wake_chords)
    build = _aero_build_data(TEST_CONFIG, None)
    nodes = np.asarray(build["nodes"])
    elements = np.asarray(build["elements"])
    return vl, Interface.for_lattice(vl, nodes, elements=elements), nodes


def test_impulsive_start_approaches_the_steady_cl(aero_fmu):
    vl, _, _ = core()
    steady = vl.steady(math.radians(ALPHA_DEG), U, RHO).CL
    dt = TEST_CONFIG.aero.dt
    result = simulate_fmu(str(aero_fmu), stop_time=400 * dt, step_size=dt,
                          start_values={"U_inf": U, "alpha_deg": ALPHA_DEG, "rho_air": RHO,
                                        "wake_start": "empty"},
                          output=["CL", "lift"])
    cl = result["CL"]
    assert abs(cl[1] - steady) > 0.05 * steady          # an impulsive start, not steady
    assert abs(cl[-1] - steady) < 1e-3 * steady          # after the starting vortex left
    area = 0.5 * TEST_CONFIG.wing.root_chord * TEST_CONFIG.wing.span
    assert result["lift"][-1] == pytest.approx(cl[-1] * 0.5 * RHO * U**2 * area, rel=1e-9)


def test_prescribed_harmonic_motion_gives_the_core_loads(aero_fmu):
    vl, iface, nodes = core()
    dt, n_steps = TEST_CONFIG.aero.dt, 60
    omega = 2 * math.pi * 12.0
    shape = 2e-3 * (nodes[:, 1] / nodes[:, 1].max()) ** 2           # a bending-like shape
    state = vl.initial_state(U, dt)
    with FmuHandle(aero_fmu, "harmonic") as fmu:
        fmu.initialize(parameters={"alpha_deg": ALPHA_DEG, "wake_start": "empty"},
                       start_values={"U_inf": U})
        for k in range(n_steps):
            t_end = (k + 1) * dt
            uz, vz = shape * math.sin(omega * t_end), shape * omega * math.cos(omega * t_end)
            fmu.set_array("uz", uz)
            fmu.set_array("vz", vz)
            assert fmu.do_step(k * dt, dt)
            state, out = vl.step(state, iface.step_inputs(U, RHO, math.radians(ALPHA_DEG),
                                                          uz, vz), dt)
            np.testing.assert_array_equal(fmu.get_array("p"), iface.to_struct(out.dp))
            assert fmu.get_real("lift") == out.lift and fmu.get_real("CL") == out.CL


def test_communication_step_multiple_of_dt_and_remainder(aero_fmu):
    dt = TEST_CONFIG.aero.dt
    with FmuHandle(aero_fmu, "multi") as multi, FmuHandle(aero_fmu, "single") as single:
        for f in (multi, single):
            f.initialize(parameters={"alpha_deg": ALPHA_DEG}, start_values={"U_inf": U})
        for k in range(5):
            assert multi.do_step(k * 4 * dt, 4 * dt)
        for k in range(20):
            assert single.do_step(k * dt, dt)
        np.testing.assert_array_equal(multi.get_array("p"), single.get_array("p"))
        assert multi.do_step(20 * dt, 2.5 * dt)         # three equal sub-steps of 2.5 dt / 3
        assert np.isfinite(multi.get_array("p")).all()


def test_rollback_bitwise_and_serialized_state_in_a_fresh_instance(aero_fmu):
    dt = TEST_CONFIG.aero.dt
    with FmuHandle(aero_fmu, "a") as fmu:
        n = fmu.array_size("uz")
        fmu.initialize(parameters={"alpha_deg": ALPHA_DEG}, start_values={"U_inf": U})
        for k in range(10):
            assert fmu.do_step(k * dt, dt)
        saved = fmu.get_state()
        blob = fmu.serialize_state(saved)
        fmu.set_real("U_inf", 25.0)                      # a new speed: A_w changes
        fmu.set_array("vz", np.full(n, 0.1))
        for k in range(10, 14):
            assert fmu.do_step(k * dt, dt)
        first = fmu.get_array("p"), fmu.get_real("CL")
        fmu.set_state(saved)
        assert fmu.get_real("U_inf") == U                # inputs are part of the state
        fmu.set_real("U_inf", 25.0)
        fmu.set_array("vz", np.full(n, 0.1))
        for k in range(10, 14):
            assert fmu.do_step(k * dt, dt)
        np.testing.assert_array_equal(fmu.get_array("p"), first[0])
        assert fmu.get_real("CL") == first[1]
        with FmuHandle(aero_fmu, "fresh") as fresh:
            fresh.initialize(parameters={"alpha_deg": ALPHA_DEG})
            fresh.set_state(fresh.deserialize_state(blob))
            fresh.set_real("U_inf", 25.0)
            fresh.set_array("vz", np.full(n, 0.1))
            for k in range(10, 14):
                assert fresh.do_step(k * dt, dt)
            np.testing.assert_array_equal(fresh.get_array("p"), first[0])


def test_two_instances_at_different_speeds(aero_fmu):
    dt = TEST_CONFIG.aero.dt
    with FmuHandle(aero_fmu, "slow") as slow, FmuHandle(aero_fmu, "fast") as fast:
        slow.initialize(parameters={"alpha_deg": ALPHA_DEG}, start_values={"U_inf": 10.0})
        fast.initialize(parameters={"alpha_deg": ALPHA_DEG}, start_values={"U_inf": 30.0})
        for k in range(40):
            assert slow.do_step(k * dt, dt) and fast.do_step(k * dt, dt)
        assert fast.get_real("lift") > 4 * slow.get_real("lift") > 0


def test_zero_speed_is_discard_and_bad_parameter_is_refused(aero_fmu):
    with FmuHandle(aero_fmu, "still") as fmu:
        fmu.initialize(start_values={"U_inf": 0.0})
        assert fmu.do_step(0.0, 1e-3) is False
        assert "U_inf" in fmu.messages[-1][1]
        fmu.set_real("U_inf", 15.0)
        assert fmu.do_step(0.0, 1e-3)
    with FmuHandle(aero_fmu, "bad") as fmu:
        fmu.initialize(check_errors=False, parameters={"rho_air": -1.0})
        assert any("rho_air = -1.0: must lie in (0, inf) kg/m3" in text
                   for status, text in fmu.messages if status == 3), fmu.messages
        assert fmu.do_step(0.0, 1e-3) is False


def test_the_master_handle_fails_initialization_with_the_fmus_reason(aero_fmu):
    # the FMU refuses the value with status OK and an error message (it cannot return
    # fmi2Error through pythonfmu 0.7.0); the master's handle turns it into an error
    with FmuHandle(aero_fmu, "strict") as fmu:
        with pytest.raises(FmuError, match=r"alpha_deg = 30.0: must lie in \[-15, 15\] deg"):
            fmu.initialize(parameters={"alpha_deg": 30.0})


# ------------------------------------------------- the FMU as a new user meets it
# (issue 7 sections 2 and 4, issue 8; moved from test_fmi_common_errors.py)


def _variables(fmu_path):
    return {v.name: v for v in read_model_description(str(fmu_path)).modelVariables}


def test_default_experiment_of_the_aero_fmu_runs_to_the_stop_time(aero_fmu):
    variables = _variables(aero_fmu)
    assert float(variables["U_inf"].start) == 25.0              # the paper's speed range
    result = simulate_fmu(str(aero_fmu), start_values={"alpha_deg": 2.0}, output=["CL"])
    experiment = read_model_description(str(aero_fmu)).defaultExperiment
    assert result["time"][-1] == pytest.approx(float(experiment.stopTime))
    assert len(result) == round(float(experiment.stopTime) / float(experiment.stepSize)) + 1
    assert (result["CL"] > 0.05).all()                          # lift from t = 0 on


def test_steady_wake_start_is_a_fixed_point_and_empty_is_impulsive(aero_fmu):
    U, alpha_deg = 22.0, 3.0
    vl, _, _ = core()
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


def _run_python(script: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(script)],
                          capture_output=True, text=True, timeout=300, cwd=cwd)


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


def test_force_balance_outputs_match_the_transfer(aero_fmu):
    vl, iface, _ = core()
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
