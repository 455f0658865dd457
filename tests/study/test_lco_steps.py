"""The LCO at three time steps (master/study/lco_steps.py) with stand-in runs of known
answers: the runs, what is rerun, the table with its differences and Richardson
estimates, a sequence that is not monotone, and ``aefmu study --lco-steps``."""

from __future__ import annotations

import argparse
import json

import pytest
from study_fakes import Quiet

from master.files import write_json
from master.flutter.dt_study import richardson
from master.study import lco_steps
from master.study.grid import run_inputs

#: the stand-in LCO as a function of the step h (s): peak amplitude of second order,
#: fundamental of first order, third harmonic not monotone, frequency unchanged
PEAK = {5e-4: 2.4 + 1e6 * 5e-4 ** 2, 2.5e-4: 2.4 + 1e6 * 2.5e-4 ** 2,
        1.25e-4: 2.4 + 1e6 * 1.25e-4 ** 2}
THIRD = {5e-4: 0.050, 2.5e-4: 0.060, 1.25e-4: 0.055}


def fundamental(alpha, h):
    return 1.9 + alpha * 0.1 + 400.0 * h


def fake_lco(spec, folder, calls=None):
    """A ramp's summary and points at ``spec.speeds``, the last an LCO of the stand-in."""
    if calls is not None:
        calls.append(spec.name)
    h = spec.aero_dt
    assert spec.structure_dt == h and spec.dt_study is None
    points = [{"U": U, "branch": "up", "state": "damped"} for U in spec.speeds[:-1]]
    points.append({"U": spec.speeds[-1], "branch": "up", "state": "lco",
                   "tip_vz_amplitude": PEAK[h], "tip_uz_amplitude_over_h": 12.0,
                   "frequency_hz": 16.2,
                   "tip_vz_harmonics": [fundamental(spec.alpha_deg, h), 0.001, THIRD[h]]})
    summary = {"alpha_deg": spec.alpha_deg, "bc": spec.bc, "theory": spec.theory,
               "points": [{k: p[k] for k in ("U", "branch")} for p in points],
               "simulated_seconds": 2.0, "wall_seconds": 100.0 * 5e-4 / h}
    write_json(folder / "summary.json", summary)
    write_json(folder / "points.json", points)
    return summary


class Recording:
    """A picklable stand-in runner that records the runs it was given."""

    def __init__(self, fail=()):
        self.calls, self.fail = [], set(fail)

    def __call__(self, spec, folder):
        if spec.name in self.fail:
            self.calls.append(spec.name)
            raise RuntimeError("the coupling diverged")
        return fake_lco(spec, folder, self.calls)


def test_the_runs_are_each_case_at_three_steps_with_the_steps_together():
    tasks = lco_steps.lco_step_tasks()
    assert [t.name for t in tasks] == [f"lco-a{a}-dt{h:g}" for a in (0, 4)
                                       for h in (5e-4, 2.5e-4, 1.25e-4)]
    assert lco_steps.STEPS == (5e-4, 2.5e-4, 1.25e-4)
    for t in tasks:
        assert (t.bc, t.theory, t.kind) == ("fixed", "corotational", "ramp")
        assert t.aero_dt == t.structure_dt and t.dt_study is None
        assert t.dwell == lco_steps.LCO_DWELL
        assert run_inputs(t)["steps"] == {"aero_dt": t.aero_dt, "structure_dt": t.aero_dt}
    by_alpha = {t.alpha_deg: t.speeds for t in tasks}
    # a0: the committed ramp's first LCO speed, alone (a flat plate: a step in speed would
    # not disturb it); a4: from 22 m/s, below every step's onset, to 26 m/s
    assert by_alpha == {0.0: (24.54,), 4.0: (22.0, 26.0)}


def test_the_table_gives_each_quantity_its_differences_and_richardson(tmp_path):
    runner = Recording()
    table = lco_steps.run_lco_steps(tmp_path, workers=1, run_ramp=runner, progress=Quiet())
    assert len(runner.calls) == 6
    assert json.loads((tmp_path / "lco_steps.json").read_text()) == table
    assert table["steps"] == [5e-4, 2.5e-4, 1.25e-4]
    a4 = next(c for c in table["cases"] if c["alpha_deg"] == 4.0)
    assert a4["U"] == 26.0 and [r["aero_dt"] for r in a4["runs"]] == table["steps"]
    assert [r["third_harmonic"] for r in a4["runs"]] == [0.050, 0.060, 0.055]
    q = a4["quantities"]
    # the peak amplitude: second order, extrapolated to its limit
    peak = q["tip_vz_amplitude"]
    assert peak["values"] == [PEAK[h] for h in lco_steps.STEPS]
    assert peak["differences"] == pytest.approx([PEAK[2.5e-4] - PEAK[5e-4],
                                                 PEAK[1.25e-4] - PEAK[2.5e-4]])
    assert peak["relative_differences"][1] == pytest.approx(
        (PEAK[1.25e-4] - PEAK[2.5e-4]) / PEAK[1.25e-4])
    assert peak["order"] == pytest.approx(2.0, rel=1e-9)
    assert peak["value"] == pytest.approx(2.4, rel=1e-12)
    assert peak["converged_within"] == pytest.approx((PEAK[1.25e-4] - 2.4) / 2.4, rel=1e-9)
    # the fundamental: first order
    fund = q["fundamental"]
    assert fund["order"] == pytest.approx(1.0, rel=1e-9)
    assert fund["value"] == pytest.approx(fundamental(4.0, 0.0), rel=1e-12)
    # the third harmonic: not monotone, no number, the three values said
    third = q["third_harmonic"]
    assert third["value"] is None and not third["asymptotic"]
    assert third["reason"] == richardson([0.05, 0.06, 0.055])["reason"]
    assert "not monotone" in third["reason"] and "0.05, 0.06, 0.055" in third["reason"]
    # equal values: converged exactly
    assert q["frequency_hz"]["value"] == 16.2 and q["frequency_hz"]["converged_within"] == 0


def test_what_is_on_disk_is_kept_and_a_failure_is_a_result_too(tmp_path):
    runner = Recording(fail={"lco-a0-dt0.000125"})
    table = lco_steps.run_lco_steps(tmp_path, workers=1, run_ramp=runner, progress=Quiet())
    a0 = next(c for c in table["cases"] if c["alpha_deg"] == 0.0)
    failed = a0["runs"][-1]
    assert failed["error"] == "RuntimeError: the coupling diverged"
    assert failed["fundamental"] is None
    assert a0["quantities"]["fundamental"]["value"] is None
    assert a0["quantities"]["fundamental"]["reason"] == \
        "not computed: no LCO value at every step"
    assert a0["quantities"]["fundamental"]["differences"][0] is not None
    assert a0["quantities"]["fundamental"]["differences"][1] is None
    # kept, the failure too, until asked for by name
    runner = Recording()
    lco_steps.run_lco_steps(tmp_path, workers=1, run_ramp=runner, progress=Quiet())
    assert runner.calls == []
    table = lco_steps.run_lco_steps(tmp_path, names=["lco-a0-dt0.000125"], workers=1,
                                    run_ramp=runner, progress=Quiet())
    assert runner.calls == ["lco-a0-dt0.000125"]
    a0 = next(c for c in table["cases"] if c["alpha_deg"] == 0.0)
    assert a0["quantities"]["fundamental"]["value"] == pytest.approx(1.9, rel=1e-12)
    # a run recorded with other inputs (another tolerance, another default) is run again
    folder = tmp_path / "lco_steps" / "lco-a4-dt0.00025"
    inputs = json.loads((folder / "inputs.json").read_text())
    write_json(folder / "inputs.json", inputs | {"integrator": {"rho_infinity": 1.0,
                                                                "amplitude_decay": 0.0}})
    lco_steps.run_lco_steps(tmp_path, workers=1, run_ramp=runner, progress=Quiet())
    assert runner.calls == ["lco-a0-dt0.000125", "lco-a4-dt0.00025"]


def test_an_unfinished_run_is_not_a_result(tmp_path):
    runner = Recording()
    lco_steps.run_lco_steps(tmp_path, workers=1, run_ramp=runner, progress=Quiet())
    folder = tmp_path / "lco_steps" / "lco-a4-dt0.0005"
    summary = json.loads((folder / "summary.json").read_text())
    summary["points"] = summary["points"][:1]           # interrupted after 22 m/s
    write_json(folder / "summary.json", summary)
    table = lco_steps.lco_step_table(tmp_path)
    a4 = next(c for c in table["cases"] if c["alpha_deg"] == 4.0)
    assert a4["runs"][0]["simulated_seconds"] is None
    runner.calls.clear()
    lco_steps.run_lco_steps(tmp_path, workers=1, run_ramp=runner, progress=Quiet())
    assert runner.calls == ["lco-a4-dt0.0005"]


def test_the_real_runner_holds_with_the_studys_rules_and_the_tighter_lco_verdict(
        tmp_path, monkeypatch):
    """:func:`lco_run` builds the ramp of the run's speeds, steps and dwell, with verdicts
    (min_dwell below dwell) and the LCO verdict's :data:`LCO_CHANGE`; a checkpoint of the
    same speeds is resumed."""
    from master.experiments import ramp as ramp_module

    made = []

    class StandInRamp:
        def __init__(self, config, case, options, settings, out, progress=None):
            made.append((config, case, options, settings))

        def run(self, resume=False, same_fmus=False):
            return {"resume": resume}

    monkeypatch.setattr(ramp_module, "Ramp", StandInRamp)
    spec = lco_steps.lco_step_tasks()[4]                    # alpha = 4, 2.5e-4 s
    assert lco_steps.lco_run(spec, tmp_path) == {"resume": False}
    config, case, options, settings = made[0]
    assert (config.aero.dt, config.structure.max_substep) == (2.5e-4, 2.5e-4)
    assert (case.alpha_deg, case.bc) == (4.0, "fixed")
    assert options.speeds == (22.0, 26.0) and options.dwell == lco_steps.LCO_DWELL
    assert options.min_dwell < options.dwell and options.lco_change == lco_steps.LCO_CHANGE
    assert settings.tol == lco_steps.TOL
    (tmp_path / "checkpoint").mkdir()
    (tmp_path / "checkpoint" / "meta.json").write_text("{}")
    write_json(tmp_path / "run.json", {"options": {"speeds": [22.0, 26.0]}})
    assert lco_steps.lco_run(spec, tmp_path) == {"resume": True}


def _parser():
    from master.cli import study as cli_study

    parser = argparse.ArgumentParser(prog="aefmu")
    cli_study.add_parser(parser.add_subparsers(dest="command", required=True))
    return parser


def test_the_command_lists_the_runs_and_refuses_another_mode_at_once(tmp_path, capsys):
    from master.study.grid import StudyError

    args = _parser().parse_args(["study", "--lco-steps", "--list"])
    assert args.func(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 6 and lines[0].startswith("lco-a0-dt0.0005")
    assert "alpha = 4 deg, 26 m/s, step 0.000125 s" in lines[-1]
    args = _parser().parse_args(["study", "--lco-steps", "--integrators", "--out",
                                 str(tmp_path / "o")])
    with pytest.raises(StudyError, match="--integrators and --lco-steps: run one at a time"):
        args.func(args)
    args = _parser().parse_args(["study", "--lco-steps", "--config", "wing.toml"])
    with pytest.raises(StudyError, match="--config wing.toml: the --lco-steps cases"):
        args.func(args)
    assert not (tmp_path / "o").exists()


def test_the_command_runs_the_runs_then_the_report(tmp_path, capsys, monkeypatch):
    runner = Recording()
    real = lco_steps.run_lco_steps
    monkeypatch.setattr(lco_steps, "run_lco_steps",
                        lambda out, **kw: real(out, run_ramp=runner, progress=Quiet(), **kw))
    out = tmp_path / "study"
    args = _parser().parse_args(["study", "--lco-steps", "--workers", "1", "--out", str(out)])
    assert args.func(args) == 0
    assert len(runner.calls) == 6
    assert capsys.readouterr().out.strip() == f"wrote {out / 'README.md'}"
    readme = (out / "README.md").read_text()
    assert "## The LCO at three time steps" in readme
    results = json.loads((out / "results.json").read_text())
    assert results["lco_steps"] == json.loads((out / "lco_steps.json").read_text())
