"""vlm_aero.fmu alone in fmpy: impulsive start, harmonic motion against the core, rollback."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmu_fixtures import TEST_CONFIG, aero_fmu  # noqa: F401
from master.fmi.build import _aero_build_data
from master.errors import FmuError
from master.fmi.fmu_handle import FmuHandle

U, ALPHA_DEG, RHO = 20.0, 2.0, 1.225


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
