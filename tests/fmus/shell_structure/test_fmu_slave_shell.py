"""shell_structure.fmu alone in fmpy: physics against the core, rollback, instances, the
static initial state and the az output."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmu_fixtures import TEST_CONFIG, shell_fmu, standin_shell  # noqa: F401
from master.fmi.fmu_handle import FmuHandle


def core_model(**overrides):
    from fmus.shell_structure import delta_wing_model
    w, m, s = TEST_CONFIG.wing, TEST_CONFIG.material, TEST_CONFIG.structure
    args = dict(root_chord=w.root_chord, span=w.span, n_chord_elements=s.n_chord_elements,
                clamp_start=w.clamp_start, clamp_end=w.clamp_end, thickness=m.thickness,
                E=m.E, nu=m.nu, rho=m.rho, theory=s.theory, beta=s.beta, root_bc=s.root_bc,
                k_translation=s.k_translation, k_rotation=s.k_rotation,
                rho_infinity=s.rho_infinity, amplitude_decay=s.amplitude_decay)
    args.update(overrides)
    return delta_wing_model(**args)


def run(handle, pressure, n_steps, h, t0=0.0, record="tip_uz"):
    """Step n_steps on the grid t_k = t0 + k h with a constant pressure; record a scalar."""
    handle.set_array("p", pressure)
    trace = np.empty(n_steps)
    for k in range(n_steps):
        assert handle.do_step(t0 + k * h, h)
        trace[k] = handle.get_real(record)
    return trace


def test_constant_pressure_with_damping_settles_to_static(shell_fmu):
    beta, pressure, h = 0.05, 20.0, 5.0e-3          # zeta_1 ~ 0.75 at f_1 ~ 4.8 Hz
    mesh, model = core_model(beta=beta)
    static_uz = model.static(pressure=np.full(len(mesh.nodes), pressure), steps=4)[:, 2]
    with FmuHandle(shell_fmu, "settle") as fmu:
        fmu.initialize(parameters={"beta": beta, "max_substep": h})
        run(fmu, np.full(fmu.array_size("p"), pressure), 120, h)
        uz = fmu.get_array("uz")
    assert np.abs(static_uz).max() > 1e-4                      # a visible deflection
    np.testing.assert_allclose(uz, static_uz, rtol=0, atol=1e-4 * np.abs(static_uz).max())


def _peak_frequency(signal: np.ndarray, dt: float) -> tuple[float, float]:
    """Frequency of the largest FFT peak (parabolic interpolation) and the resolution."""
    x = signal - signal.mean()
    spectrum = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    k = int(np.argmax(spectrum[1:])) + 1
    a, b, c = np.log(spectrum[k - 1:k + 2])
    shift = 0.5 * (a - c) / (a - 2 * b + c)
    return (k + shift) / (len(x) * dt), 1.0 / (len(x) * dt)


@pytest.mark.parametrize("theory", [
    "linear",       # the modes are the linearisation at rest, the same for every theory
    pytest.param("corotational", marks=pytest.mark.slow),       # ~10 s of Newton
])
def test_free_vibration_from_tip_impulse_shows_first_mode(shell_fmu, theory):
    _, model = core_model()
    f1 = model.modes(1)[0][0]                                   # what `aefmu modes` reports
    h, n_steps = 4.0e-3, 500                                    # 2 s: resolution 0.5 Hz
    with FmuHandle(shell_fmu, "impulse") as fmu:
        fmu.initialize(parameters={"max_substep": h, "theory": theory})
        impulse = np.zeros(fmu.array_size("p"))
        impulse[-1] = 200.0                                       # the tip node (last)
        first = run(fmu, impulse, 1, h)
        trace = np.concatenate([first, run(fmu, 0.0 * impulse, n_steps - 1, h, t0=h)])
    f_peak, resolution = _peak_frequency(trace, h)
    assert abs(f_peak - f1) <= resolution, (f_peak, f1, resolution)


def test_simulate_fmu_matches_the_handle(shell_fmu):
    n = len(core_model()[0].nodes)
    pressure = 10.0
    result = simulate_fmu(str(shell_fmu), stop_time=0.02, step_size=5e-3, output_interval=5e-3,
                          start_values={f"p[{k}]": pressure for k in range(1, n + 1)},
                          output=["tip_uz", "newton_iterations"])
    with FmuHandle(shell_fmu, "loop") as fmu:
        fmu.initialize()
        trace = run(fmu, np.full(n, pressure), 4, 5e-3)
    # fmpy steps on its drift-free grid, h_k = t_(k+1) - t_k, which differs from 5e-3 in
    # the last bit for some k: the Newton iterates then differ within the tolerance
    np.testing.assert_allclose(result["tip_uz"][1:], trace, rtol=1e-6, atol=0)
    assert (result["newton_iterations"][1:] > 0).all()


def test_rollback_is_bitwise_and_serialized_state_continues_in_a_fresh_instance(shell_fmu):
    h = 1.0e-3
    with FmuHandle(shell_fmu, "a") as fmu:
        n = fmu.array_size("p")
        fmu.initialize(parameters={"beta": 1e-4, "max_substep": 5e-4})
        pressure = np.linspace(10.0, 40.0, n)
        run(fmu, pressure, 5, h)
        saved = fmu.get_state()
        blob = fmu.serialize_state(saved)
        run(fmu, 2.0 * pressure, 3, h, t0=5 * h)
        first = {name: fmu.get_array(name) for name in ("ux", "uy", "uz", "vz")}
        first_az = fmu.get_real("tip_az")
        fmu.set_state(saved)
        np.testing.assert_array_equal(fmu.get_array("p"), pressure)   # inputs restored too
        run(fmu, 2.0 * pressure, 3, h, t0=5 * h)
        for name, values in first.items():
            np.testing.assert_array_equal(fmu.get_array(name), values)
        assert fmu.get_real("tip_az") == first_az
        with FmuHandle(shell_fmu, "fresh") as fresh:              # two instances at once
            fresh.initialize(parameters={"beta": 1e-4, "max_substep": 5e-4})
            restored = fresh.deserialize_state(blob)
            fresh.set_state(restored)
            run(fresh, 2.0 * pressure, 3, h, t0=5 * h)
            for name, values in first.items():
                np.testing.assert_array_equal(fresh.get_array(name), values)


def test_two_instances_are_independent(shell_fmu):
    h = 2.0e-3
    with FmuHandle(shell_fmu, "alone") as alone:
        alone.initialize()
        reference = run(alone, np.full(alone.array_size("p"), 30.0), 4, h)
    with FmuHandle(shell_fmu, "one") as one, FmuHandle(shell_fmu, "two") as two:
        one.initialize()
        two.initialize(parameters={"E": 6.6e9})
        n = one.array_size("p")
        one.set_array("p", np.full(n, 30.0))
        two.set_array("p", np.full(n, -5.0))
        a, b = [], []
        for k in range(4):
            assert one.do_step(k * h, h) and two.do_step(k * h, h)
            a.append(one.get_real("tip_uz"))
            b.append(two.get_real("tip_uz"))
    np.testing.assert_array_equal(a, reference)
    assert b[-1] < 0 < a[-1]


def test_any_step_size_is_accepted(standin_shell):
    with FmuHandle(standin_shell, "steps") as fmu:
        fmu.initialize(parameters={"max_substep": 1e-3})
        fmu.set_array("p", np.full(fmu.array_size("p"), 1.0))
        t = 0.0
        for h in (1e-3, 2.5e-3, 3e-4, 7e-3):
            assert fmu.do_step(t, h)
            t += h
        assert fmu.get("newton_iterations") == 7          # ceil(7e-3 / 1e-3) substeps


def test_core_failure_is_discard_with_state_unchanged(standin_shell):
    with FmuHandle(standin_shell, "discard") as fmu, FmuHandle(standin_shell, "ref") as ref:
        for f in (fmu, ref):
            f.initialize(parameters={"beta": 1e-3})
            run(f, np.full(f.array_size("p"), 5.0), 3, 1e-3)
        before = {name: fmu.get_array(name) for name in ("uz", "vz", "p")}
        fmu.set_array("p", np.full(fmu.array_size("p"), 1e9))     # the stand-in fails
        assert fmu.do_step(3e-3, 1e-3) is False
        assert "discarded" in fmu.messages[-1][1] and "ConvergenceError" in fmu.messages[-1][1]
        np.testing.assert_array_equal(fmu.get_array("uz"), before["uz"])
        fmu.set_array("p", before["p"])
        np.testing.assert_array_equal(run(fmu, before["p"], 2, 1e-3, t0=3e-3),
                                      run(ref, before["p"], 2, 1e-3, t0=3e-3))
        fmu.set_array("p", np.full(fmu.array_size("p"), np.nan))
        assert fmu.do_step(5e-3, 1e-3) is False
        assert fmu.do_step(5e-3, -1.0) is False


@pytest.mark.parametrize("name, value, message", [
    ("E", -1.0, "E = -1.0: must lie in (0, inf) Pa"), ("nu", 0.7, "nu = 0.7: must lie in"),
    ("beta", 1.5, "beta = 1.5: must lie in [0, 1] s"), ("newton_tol", 0.0, "newton_tol = 0.0"),
    ("theory", "shell", "theory = 'shell': must be one of"),
    ("root_bc", "glued", "root_bc = 'glued'"), ("initial_state", "moving", "initial_state"),
    ("blas_threads", 0, "blas_threads = 0: must lie in [1, 256]"),
    ("rho_infinity", 1.2, "rho_infinity = 1.2: must lie in [0, 1]"),
    ("amplitude_decay", 0.6, "amplitude_decay = 0.6: must lie in [0, 0.5]"),
    ("guard_rotation_step", 0.0, "guard_rotation_step = 0.0: must lie in (0, 3.14159] rad"),
    ("guard_inplane_ratio", -2.0, "guard_inplane_ratio = -2.0: must lie in (0, inf)"),
])
def test_bad_parameter_is_refused_with_an_error_message_and_no_step(standin_shell, name,
                                                                     value, message):
    with FmuHandle(standin_shell, "bad") as fmu:
        fmu.initialize(check_errors=False, parameters={name: value})        # every call returns fmi2OK ...
        errors = [text for status, text in fmu.messages if status == 3]
        assert errors and message in errors[0], fmu.messages
        assert fmu.do_step(0.0, 1e-3) is False          # ... and no step is taken
        assert "set-up failed: invalid parameter(s)" in fmu.messages[-1][1]
        assert message in fmu.messages[-1][1]


def test_a_corrected_value_clears_the_refusal(standin_shell):
    with FmuHandle(standin_shell, "fixed-up") as fmu:
        fmu.initialize(check_errors=False, parameters={"nu": 0.7}, start_values={"nu": 0.3})   # set twice
        assert fmu.get("nu") == 0.3
        assert fmu.do_step(0.0, 1e-3)


def test_fixed_parameter_cannot_change_after_initialization(standin_shell):
    with FmuHandle(standin_shell, "fixed") as fmu:
        fmu.initialize(check_errors=False)
        fmu.set("max_substep", 2e-4)                       # tunable: fine
        assert fmu.get("max_substep") == 2e-4
        assert fmu.do_step(0.0, 1e-3)
        fmu.set("E", 1e9)                                  # refused, reported ...
        assert fmu.get("E") != 1e9
        assert "E = 1000000000.0 refused: E is a fixed parameter" in fmu.messages[-1][1]
        assert fmu.do_step(1e-3, 1e-3) is False            # ... and the FMU stops


# ------------------------------------------------- the FMU as a new user meets it
# (issue 7 section 2, issue 8; moved from test_fmi_common_errors.py)


def test_shell_static_initial_state_starts_in_equilibrium(shell_fmu):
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


def test_az_is_the_newmark_acceleration(shell_fmu):
    """With the average acceleration the velocity is the trapezoid of az (the other
    integrators update it through their pseudo-acceleration)."""
    h = 2.0e-3
    with FmuHandle(shell_fmu, "az") as fmu:
        fmu.initialize(parameters={"max_substep": h, "theory": "linear", "rho_infinity": 1.0})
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
