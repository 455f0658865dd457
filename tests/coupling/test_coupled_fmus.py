"""The coupling master on the real FMUs (coarse wing: 8 shell elements along the root,
an 8 x 8 lattice): rollback, the tolerance meaning what it says, the static aeroelastic
equilibrium kept, theories agreeing where they must, and resume equal to an
uninterrupted ramp."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fmu_fixtures import HERE, TEST_CONFIG, aero_fmu, shell_fmu  # noqa: F401
from master.experiments.case import Case, open_case
from master.coupling.engine import CoupledRun, Coupling, CouplingSettings
from master.experiments.ramp import CheckpointMismatch, Ramp, RampOptions, _pulse


@pytest.fixture()
def fmus(shell_fmu, aero_fmu):  # noqa: F811
    return {"shell_structure": shell_fmu, "vlm_aero": aero_fmu}


def coupled(fmus, case, U, steps, settings, start=None, pulse=5.0, newton_tol=None):
    oc = open_case(TEST_CONFIG, case, U, fmus=fmus, start=start)
    try:
        if newton_tol is not None:
            oc.structure.handle.set_real("newton_tol", newton_tol)
        coupling = Coupling(oc.aero, oc.structure, oc.n_nodes, settings,
                            external_pressure=_pulse(0.0, pulse, 0.01) if pulse else None)
        coupling.start()
        loop = CoupledRun(coupling, h0=oc.aero_dt)
        tips = [loop.step(U).tips["tip_uz"] for _ in range(steps)]
        return np.array(tips), oc.structure.get("uz"), coupling.stats
    finally:
        oc.close()


def test_rollback_repeats_a_step_bitwise(fmus):
    oc = open_case(TEST_CONFIG, Case(alpha_deg=2.0), 22.0, fmus=fmus)
    try:
        a, s, n = oc.aero, oc.structure, oc.n_nodes
        uz = 1e-4 * np.linspace(0, 1, n)
        saved = (a.save(), s.save())
        results = []
        for _ in range(2):
            a.set_inputs({"U_inf": 22.0, "uz": uz, "vz": 0 * uz})
            assert a.advance(0.0, oc.aero_dt)
            s.set_inputs({"p": a.get("p")})
            assert s.advance(0.0, oc.aero_dt)
            results.append((a.get("p"), s.get("uz"), s.get("vz")))
            a.restore(saved[0])
            s.restore(saved[1])
        for first, second in zip(*results):
            np.testing.assert_array_equal(first, second)
        a.free(saved[0])
        s.free(saved[1])
    finally:
        oc.close()


def test_coupled_error_is_proportional_to_the_tolerance(fmus):
    # the structure's Newton iteration is converged far below the coupling tolerances,
    # so that what is measured is the coupling error alone
    case, U, steps = Case(alpha_deg=1.0), 22.0, 40
    reference, _, _ = coupled(fmus, case, U, steps, CouplingSettings(tol=1e-12),
                              newton_tol=1e-10)
    errors = {}
    for method in ("constant", "iqn-ils"):
        for tol in (1e-3, 1e-4, 1e-5):
            tips, _, _ = coupled(fmus, case, U, steps, CouplingSettings(tol=tol, method=method),
                                 newton_tol=1e-10)
            errors[method, tol] = np.abs(tips - reference).max() / np.abs(reference).max()
    # constant relaxation converges linearly: the error follows the tolerance, a decade
    # per decade (measured 3.0e-5, 3.4e-6, 3.7e-7)
    for tol in (1e-3, 1e-4):
        ratio = errors["constant", tol] / errors["constant", tol / 10]
        assert 5.0 < ratio < 15.0, errors
    # the quasi-Newton scheme converges superlinearly: the last pass jumps well past the
    # tolerance, so its error stays below it (measured 9e-9 .. 3e-9)
    for tol in (1e-3, 1e-4, 1e-5):
        assert errors["constant", tol] < tol and errors["iqn-ils", tol] < tol, errors


def test_static_equilibrium_is_kept(fmus):
    from master.flutter.equilibrium import static_aeroelastic
    case, U = Case(alpha_deg=2.0), 20.0
    solution = static_aeroelastic(TEST_CONFIG, case.alpha_deg, U, root_bc=case.bc,
                                  theory=case.theory)
    start = {"p": solution.p, "uz": solution.uz}
    tips, uz, _ = coupled(fmus, case, U, 40, CouplingSettings(tol=1e-8), start=start,
                          pulse=0.0)
    scale = np.abs(solution.uz).max()
    assert np.abs(uz - solution.uz).max() < 1e-5 * scale
    assert np.ptp(tips) < 1e-5 * scale


def test_linear_and_corotational_agree_at_small_amplitude(fmus):
    out = {}
    for theory in ("linear", "corotational"):
        tips, _, _ = coupled(fmus, Case(alpha_deg=0.0, theory=theory), 20.0, 60,
                             CouplingSettings(tol=1e-8), pulse=0.5)
        out[theory] = tips
    scale = np.abs(out["linear"]).max()
    assert scale > 0
    assert np.abs(out["linear"] - out["corotational"]).max() < 1e-3 * scale


def test_resume_gives_the_same_numbers(fmus, tmp_path):
    case = Case(alpha_deg=1.0)
    options = RampOptions(speeds=(18.0, 20.0, 22.0), dwell=0.03, min_dwell=0.03,
                          check_interval=0.01)
    settings = CouplingSettings(tol=1e-6)
    whole = Ramp(TEST_CONFIG, case, options, settings, tmp_path / "whole", fmus=fmus).run()

    class Interrupt(Exception):
        pass

    part = Ramp(TEST_CONFIG, case, options, settings, tmp_path / "part", fmus=fmus)
    original_hold = part._hold

    def hold_then_stop(U, branch):
        if U == 22.0:
            raise Interrupt
        original_hold(U, branch)

    part._hold = hold_then_stop
    with pytest.raises(Interrupt):
        part.run()
    resumed = Ramp(TEST_CONFIG, case, options, settings, tmp_path / "part",
                   fmus=fmus).run(resume=True)
    keys = [k for k in whole["points"][0] if k not in ("subiterations_mean",)]
    for p_whole, p_resumed in zip(whole["points"], resumed["points"]):
        for k in keys:
            assert p_whole[k] == p_resumed[k], k
    a = np.load(tmp_path / "whole" / "history.npz")
    b = np.load(tmp_path / "part" / "history.npz")
    np.testing.assert_array_equal(a["tip_uz"], b["tip_uz"])
    assert json.loads((tmp_path / "part" / "summary.json").read_text())["points"]

    # the checkpoint names the FMU builds it was saved with: a strict resume (the study's)
    # refuses other builds before touching anything, a plain one warns and goes on
    meta_path = tmp_path / "part" / "checkpoint" / "meta.json"
    meta = json.loads(meta_path.read_text())
    assert set(meta["fmu_guids"]) == {"aero", "structure"}
    meta["fmu_guids"]["structure"] = "another build"
    meta_path.write_text(json.dumps(meta))
    history_before = (tmp_path / "part" / "history.npz").read_bytes()
    with pytest.raises(CheckpointMismatch, match="another build"):
        Ramp(TEST_CONFIG, case, options, settings, tmp_path / "part",
             fmus=fmus).run(resume=True, same_fmus=True)
    assert (tmp_path / "part" / "history.npz").read_bytes() == history_before
    again = Ramp(TEST_CONFIG, case, options, settings, tmp_path / "part",
                 fmus=fmus).run(resume=True)
    assert again["points"] == resumed["points"]


def test_a_speed_change_follows_its_profile_then_the_pulse_and_record_start(fmus, tmp_path):
    """Each hold after the first changes the speed over ``transition_s`` (the steps' U,
    taken at their starts, on the cycloid), and its record is analysed from the end of
    the change and of the pulse after it."""
    from master.experiments.ramp import _speed_change
    # this coarse wing's modes are faster than the paper's: a 70 ms record is judged
    options = RampOptions(speeds=(10.0, 11.0), dwell=0.12, min_dwell=0.1, transition_s=0.02,
                          min_record_s=0.07)
    ramp = Ramp(TEST_CONFIG, Case(alpha_deg=1.0), options, CouplingSettings(tol=1e-4),
                tmp_path / "ramp", fmus=fmus)
    ramp.run()
    first, second = ramp.points
    assert first["transition_s"] == 0.0 and second["transition_s"] == 0.02
    t, U = ramp.history.array("t"), ramp.history.array("U")
    h = t[1] - t[0]
    t0 = second["t_start"]
    changing = (t > t0 + 1e-12) & (t < t0 + 0.02 + h - 1e-12)
    assert changing.sum() == round(0.02 / h)
    expected = [_speed_change(t0, 10.0, 11.0, 0.02)(x - h) for x in t[changing]]
    np.testing.assert_allclose(U[changing], expected, rtol=0, atol=1e-12)
    assert U[changing][0] == 10.0 and 10.0 < U[changing][1] < U[changing][-1] < 11.0
    assert np.all(U[t > t0 + 0.02 + h - 1e-12] == 11.0) and np.all(U[t <= t0 + 1e-12] == 10.0)


def test_the_way_down_ends_once_the_motion_has_died_out(fmus, tmp_path):
    """Below the first speed the way down comes to rest at, the wing starts at rest as it
    did on the way up: those speeds are not run again. (Speed steps, not smooth changes:
    the steps' kicks make this coarse wing's holds come to rest within the dwell.)"""
    options = RampOptions(speeds=(10.0, 11.0, 12.0), down=True, dwell=0.5, min_dwell=0.1,
                          transition_s=0.0, min_record_s=0.07)
    ramp = Ramp(TEST_CONFIG, Case(alpha_deg=1.0), options, CouplingSettings(tol=1e-6),
                tmp_path / "ramp", fmus=fmus)
    summary = ramp.run()
    assert [(p["U"], p["branch"]) for p in summary["points"]] == [
        (10.0, "up"), (11.0, "up"), (12.0, "up"), (11.0, "down")]
    assert ramp.points[-1]["state"] in ("decayed", "damped")
    # verdicts every check_interval (0.02 s) after min_dwell: a hold ends on that grid
    durations = [p["t_end"] - p["t_start"] for p in ramp.points]
    assert sum(d < 0.5 - 1e-9 for d in durations) >= 3           # not all at the dwell
    for d in durations:
        n = (d - 0.1) / 0.02
        assert n == pytest.approx(round(n), abs=1e-6)
    assert any(abs(d / 0.1 - round(d / 0.1)) > 1e-6 for d in durations)   # finer than 0.1 s


CONTRACT_KEYS = {"alpha_deg", "bc", "theory", "tol", "method", "flutter_speed",
                 "flutter_frequency_hz", "flutter_speed_from_amplitude", "points",
                 "wall_seconds", "simulated_seconds", "out"}
POINT_KEYS = {"U", "branch", "mean_tip_uz", "tip_vz_amplitude", "tip_uz_amplitude_over_h",
              "frequency_hz", "inplane_frequency_hz", "damping_ratio", "subiterations_mean",
              "rejected_steps"}


def test_end_to_end_ramp_from_the_command_line(tmp_path, monkeypatch, capsys):
    """``aefmu ramp`` on a coarse wing: FMUs built on demand into the cache, the
    contract's JSON on stdout, every result file written, VTU snapshots readable."""
    from master.cli.main import main

    monkeypatch.setenv("AEFMU_CACHE", str(tmp_path / "cache"))
    config = tmp_path / "coarse.toml"
    config.write_text("[structure]\nn_chord_elements = 8\n[aero]\nn_chord = 8\nn_span = 8\n")
    out = tmp_path / "ramp"
    rc = main(["ramp", "--config", str(config), "--alpha", "1", "--speeds", "16,20",
               "--dwell", "0.3", "--down", "--vtu", "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    summary = json.loads(captured.out)
    assert set(summary) == CONTRACT_KEYS
    assert [(p["U"], p["branch"]) for p in summary["points"]] == [
        (16.0, "up"), (20.0, "up"), (16.0, "down")]
    assert all(set(p) == POINT_KEYS for p in summary["points"])
    # the shortest dwell with verdicts (RampOptions.shortest_hold), as long as min_dwell:
    # every hold runs it whole
    assert summary["simulated_seconds"] == pytest.approx(0.9)
    for name in ("history.npz", "tip.csv", "diagnostics.csv", "summary.json", "points.json",
                 "tip_history.png", "lco_vs_speed.png", "structure.pvd", "aero.pvd"):
        assert (out / name).is_file(), name
    assert "U =" in captured.err                      # progress on stderr
    header = (out / "tip.csv").read_text().splitlines()[0]
    assert header == "t,U,tip_ux,tip_uy,tip_uz,tip_vz,tip_az,lift"
    meshio = pytest.importorskip("meshio")
    snapshot = sorted((out / "structure").glob("*.vtu"))[-1]
    assert len(meshio.read(snapshot).points) == 45


def test_wrong_or_missing_fmus_are_named(fmus, tmp_path):
    from master.errors import FmuError
    swapped = {"shell_structure": fmus["vlm_aero"], "vlm_aero": fmus["shell_structure"]}
    with pytest.raises(FmuError, match=r"vlm_aero\.fmu: model identifier 'vlm_aero', "
                                       r"expected 'shell_structure'"):
        open_case(TEST_CONFIG, Case(), 20.0, fmus=swapped)
    missing = dict(fmus, vlm_aero=tmp_path / "nope.fmu")
    with pytest.raises(FmuError, match=r"nope\.fmu: no such file"):
        open_case(TEST_CONFIG, Case(), 20.0, fmus=missing)
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip")
    with pytest.raises(FmuError, match=r"junk\.fmu: cannot read modelDescription\.xml"):
        open_case(TEST_CONFIG, Case(), 20.0, fmus=dict(fmus, shell_structure=junk))


def test_bad_experiment_input_is_refused_before_anything_runs(capsys, tmp_path):
    from master.cli.main import main
    for argv, message in ((["ramp", "--tol", "0"], "--tol 0: must be a number in (0, 1)"),
                          (["ramp", "--speeds", "22,20"], "must increase strictly"),
                          (["ramp", "--speeds=-5,20"], "not a positive finite speed"),
                          (["ramp", "--alpha", "16"], "must lie in [-15, 15]"),
                          (["ramp", "--dwell", "0"], "--dwell 0: must be a finite number > 0"),
                          (["ramp", "--dwell", "0.15"], "--dwell 0.15: must be at least 0.3 s"),
                          (["run", "--time", "-1"], "--time -1: must be a finite number > 0"),
                          (["ramp", "--method", "newton"],
                           "--method newton: must be one of iqn-ils, aitken, constant, "
                           "explicit"),
                          (["ramp", "--damped-zeta", "0.3"],
                           "--damped-zeta 0.3: must lie in (0, 0.2), or be 0 (off)"),
                          (["ramp", "--transition", "-0.01"],
                           "--transition -0.01: must be a number in [0, the time before a "
                           "hold's first verdict = 0.3 s)"),
                          # a transition as long as the time before a hold's first verdict
                          (["ramp", "--transition", "0.3"],
                           "--transition 0.3: must be a number in [0, the time before a "
                           "hold's first verdict = 0.3 s)"),
                          (["ramp", "--frobnicate"], "unrecognized arguments")):
        try:
            status = main(argv + ["--out", str(tmp_path / "never")])
        except SystemExit as exit_info:
            status = exit_info.code
        err = capsys.readouterr().err
        assert status == 2, argv
        assert message in err, (argv, err)
        assert len(err.strip().splitlines()) == 1, (argv, err)
    assert not (tmp_path / "never").exists()


def test_reanalysing_a_folder_that_is_no_ramp_is_refused(capsys, tmp_path):
    from master.cli.main import main
    assert main(["ramp", "--reanalyse", str(tmp_path)]) == 2
    assert "not a ramp output folder (no run.json); cannot re-analyse" in \
        capsys.readouterr().err


def test_a_run_that_cannot_go_on_stops_with_time_residuals_and_saved_state(fmus, tmp_path):
    """A step the structure cannot take even at the smallest size (here: a Newton
    iteration limited to one iteration at an impossible tolerance) stops the run with
    the time, the residual of each field and the saved last accepted state; the
    histories written so far stay readable and hold no NaN."""
    from master.errors import CouplingError

    class StrictRamp(Ramp):
        def _open_case(self, start):
            super()._open_case(start)
            self._open.structure.handle.set_real("newton_tol", 1e-15)

    settings = CouplingSettings(max_halvings=1, max_subiterations=3)
    ramp = StrictRamp(TEST_CONFIG, Case(alpha_deg=2.0), RampOptions(
        speeds=(20.0,), dwell=0.02, min_dwell=0.02), settings, tmp_path / "fail", fmus=fmus,
        start_equilibrium=False)
    with pytest.raises(CouplingError) as info:
        ramp.run()
    message = str(info.value)
    assert "t = 0 s" in message and "halved 1 times" in message
    assert "failure_state" in message
    assert (tmp_path / "fail" / "failure_state" / "structure.state").is_file()
    history = np.load(tmp_path / "fail" / "history.npz")
    assert all(np.isfinite(history[k]).all() for k in history.files)


def test_a_runaway_the_guard_refuses_stops_the_run_naming_where_it_started(tmp_path,
                                                                          monkeypatch):
    """Every step refused by the shell FMU's guard (a bound no motion meets: 1e-9 rad per
    time step, built into the FMUs of this configuration): the master halves, and its
    error says where the runaway was seen, with the node, the dof, the value and the
    bound; the last accepted state is kept."""
    import dataclasses

    from master.errors import CouplingError

    monkeypatch.setenv("AEFMU_CACHE", str(tmp_path / "cache"))
    config = dataclasses.replace(TEST_CONFIG, structure=dataclasses.replace(
        TEST_CONFIG.structure, guard_rotation_step=1e-9))
    ramp = Ramp(config, Case(alpha_deg=2.0), RampOptions(speeds=(20.0,), dwell=0.02,
                                                         min_dwell=0.02),
                CouplingSettings(max_halvings=2), tmp_path / "guard",
                start_equilibrium=False)
    with pytest.raises(CouplingError) as info:
        ramp.run()
    message = str(info.value)
    assert "\n" not in message
    assert "halved 2 times" in message and "structure discarded the step" in message
    assert "RunawayError: runaway at t = " in message and " m turned " in message
    assert "beyond the bound guard_rotation_step = 1e-09 rad" in message
    assert (tmp_path / "guard" / "failure_state" / "structure.state").is_file()


def test_ctrl_c_inside_an_fmu_reaches_the_master_as_keyboard_interrupt(fmus, monkeypatch):
    # Python's own handler raises KeyboardInterrupt inside the FMU's Python code, which
    # pythonfmu turns into a fatal fmi2DoStep without a message: Ctrl-C became an FmuError
    import os
    import signal
    import sys

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        oc = open_case(TEST_CONFIG, Case(alpha_deg=1.0), 22.0, fmus=fmus)
        try:
            core = next(m for name, m in sys.modules.items()
                        if name.startswith("aefmu_shell_") and name.endswith("_core.model"))
            step = core.ShellModel.step

            def step_then_ctrl_c(self, *args, **kwargs):
                os.kill(os.getpid(), signal.SIGINT)       # arrives inside the FMU's code
                return step(self, *args, **kwargs)

            monkeypatch.setattr(core.ShellModel, "step", step_then_ctrl_c)
            coupling = Coupling(oc.aero, oc.structure, oc.n_nodes, CouplingSettings())
            coupling.start()
            with pytest.raises(KeyboardInterrupt, match="during an FMU call"):
                CoupledRun(coupling, h0=oc.aero_dt).step(22.0)
        finally:
            monkeypatch.undo()
            oc.close()
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_hold_settling_from_a_larger_lco_is_not_called_damped():
    """The paper's wing at α = 0, `fixed`, stepped down from its LCO at 25.99 m/s to 24.54 m/s
    (a recorded hold, the first 0.3 s): the amplitude falls toward the smaller LCO of the
    new speed, and every mode a short fit finds decays, as after a pulse below flutter. A
    hold that starts in an LCO is therefore not judged damped."""
    from master.experiments.ramp import summarize_point

    with np.load(HERE / "data" / "hold_stepping_down_from_an_lco.npz") as d:
        record = {k: d[k] for k in d.files}
    tips = {k: record[k] for k in ("tip_uz", "tip_vz", "tip_ux", "tip_uy")}
    options = RampOptions(speeds=(24.54, 25.99), dwell=1.5)

    def state(from_lco):
        return summarize_point(record["t"], tips, 24.54, "down", 1.6e-3, 0.0, options,
                               record["iterations"], record["rejections"],
                               from_lco=from_lco)["state"]

    assert state(from_lco=False) == "damped"            # what a pulse response would be
    assert state(from_lco=True) == "transient"          # held on instead
    ramp = Ramp.__new__(Ramp)                           # the hold's own check, alike
    ramp.options = options
    verdict = [ramp._verdict(record["t"], tips["tip_vz"], tips["tip_uz"], 0.0, from_lco=f)
               for f in (False, True)]
    assert verdict == ["damped", "transient"]
    assert np.abs(tips["tip_vz"][-100:]).max() > 1.0    # still in a large oscillation


@pytest.mark.slow
def test_on_the_paper_wing_a_speed_step_at_incidence_rings_and_a_smooth_change_does_not(
        tmp_path):
    """At α = 2° a speed step (17.85 -> 19.34 m/s) steps the static load too and sets the
    plate's undamped ~300 Hz modes ringing: the predictor misses them and every step of the
    hold takes three subiterations; over a 10 ms change they stay quiet and a step takes
    one, as in the first hold (about the static equilibrium)."""
    from master.config import load_config
    mean = {}
    for transition in (0.0, 0.01):
        options = RampOptions(speeds=(17.85, 19.34), dwell=0.1, min_dwell=0.1,
                              transition_s=transition)
        ramp = Ramp(load_config(), Case(alpha_deg=2.0), options, CouplingSettings(tol=1e-4),
                    tmp_path / f"T{transition}")
        ramp.run()
        t, it = ramp.history.array("t"), ramp.history.array("iterations")
        t0 = ramp.points[1]["t_start"]
        mean[transition] = float(np.mean(it[t > t0 + 0.02]))
        assert np.mean(it[t <= t0]) < 1.1                    # the first hold
    assert mean[0.0] > 2.5 and mean[0.01] < 1.2, mean
