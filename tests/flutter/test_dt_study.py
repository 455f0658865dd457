"""The time-step study of the linearised onset (master/flutter/dt_study.py): Richardson
extrapolation on sequences of known order, the refusals, and the coarse wing at three
steps through ``aefmu flutter --dt-study``."""

from __future__ import annotations

import json
import math

import pytest

from master.cli import main as cli
from master.config import config_from_dict
from master.flutter import dt_study
from master.flutter.structure import FlutterError


@pytest.mark.parametrize("order", [1.0, 2.0, 1.37])
def test_richardson_recovers_the_order_and_the_limit_of_a_known_sequence(order):
    limit, c = 21.65, 3.0e3
    values = [limit + c * (1e-3 / k) ** order for k in (1, 2, 4)]
    out = dt_study.richardson(values)
    assert out["asymptotic"] and out["reason"] == ""
    assert out["order"] == pytest.approx(order, rel=1e-9)
    assert out["value"] == pytest.approx(limit, rel=1e-12)
    assert out["error_estimate"] == pytest.approx(abs(values[2] - limit), rel=1e-10)


def test_a_sequence_that_is_not_monotone_gives_no_number_and_says_why():
    out = dt_study.richardson([21.65, 22.10, 21.90])
    assert out["value"] is None and not out["asymptotic"]
    assert out["reason"] == ("not in the asymptotic range: the values 21.65, 22.1, 21.9 are "
                             "not monotone")


def test_an_order_outside_the_asymptotic_range_gives_no_number():
    values = [20.0, 20.01, 20.02 - 1e-9]          # differences that barely shrink: p ~ 0
    out = dt_study.richardson(values)
    assert out["value"] is None and out["order"] == pytest.approx(0.0, abs=1e-6)
    assert "lies outside [0.5, 3]" in out["reason"] and "20, 20.01, 20.02" in out["reason"]
    assert dt_study.richardson([5.0, 5.0, 5.0])["value"] == 5.0


def test_a_study_too_fine_for_the_wake_or_the_memory_is_refused_before_it_runs():
    config = config_from_dict({"aero": {"dt": 2e-5}})
    with pytest.raises(FlutterError, match=r"the finest aero step 5e-06 s at 10 m/s makes "
                                           r"30480 wake rows .* MAX_WAKE_ROWS = 10000"):
        dt_study.check_steps(config, (10.0, 20.0))
    config = config_from_dict({"aero": {"dt": 6.8e-5, "n_chord": 40, "n_span": 40}})
    with pytest.raises(FlutterError, match=r"makes 8965 wake rows, a wake influence matrix "
                                           r"of 4\.3 GiB \(1600 panels x 8965 rows x 40 "
                                           r"strips\), more than the bound 4 GiB"):
        dt_study.check_steps(config, (10.0,))
    dt_study.check_steps(config_from_dict({}), (10.0,))          # the paper's wing: fine


def test_the_coarse_wing_at_three_steps(tmp_path, capsys):
    """``aefmu flutter --dt-study --json`` on the coarse wing: the onsets at h, h/2, h/4 move
    monotonically, the observed order is that of a converging sequence, and the
    extrapolation is the one :func:`richardson` gives for them; the paper's steps are a row
    beside them."""
    config = tmp_path / "coarse.toml"
    config.write_text("[structure]\nn_chord_elements = 8\nmax_substep = 5e-4\n"
                      "[aero]\nn_chord = 8\nn_span = 8\ndt = 5e-4\n")
    rc = cli.main(["flutter", "--config", str(config), "--speeds", "15:30:2.5", "--modes", "8",
                   "--dt-study", "--json", "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    study = json.loads(captured.out)["dt_extrapolated"]
    steps = study["steps"]
    assert [s["aero_dt"] for s in steps] == [5e-4, 2.5e-4, 1.25e-4]
    assert [s["structure_dt"] for s in steps] == [5e-4, 2.5e-4, 1.25e-4]
    onsets = [s["flutter_speed"] for s in steps]
    assert {s["branch"] for s in steps} == {"primary"}
    # the coarse wing converges monotonically (20.54, 20.61, 20.63 m/s here), at an
    # observed order between the aero step's first and the structure's second
    assert onsets[0] < onsets[1] < onsets[2]
    expected = dt_study.richardson(onsets)
    assert study["asymptotic"] and study["reason"] == ""
    assert study["flutter_speed"] == expected["value"] and study["order"] == expected["order"]
    assert 1.0 < study["order"] < 2.0
    assert study["flutter_speed"] > onsets[2]
    assert study["error_estimate"] == pytest.approx(study["flutter_speed"] - onsets[2])
    assert study["paper_steps"]["aero_dt"] == 5e-4
    assert study["paper_steps"]["structure_dt"] == 3.3e-5
    assert math.isfinite(study["paper_steps"]["flutter_speed"])
    written = json.loads((tmp_path / "out" / "flutter.json").read_text())
    assert written["dt_extrapolated"] == study
    assert "time-step study: aero step 0.000125 s" in captured.err


def test_the_command_line_refuses_too_fine_a_study_in_one_line(tmp_path, capsys):
    config = tmp_path / "fine.toml"
    config.write_text("[aero]\ndt = 2e-5\n")
    rc = cli.main(["flutter", "--config", str(config), "--dt-study", "--speeds", "10:20:5"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err == ["aefmu flutter: error: --dt-study: the finest aero step 5e-06 s at 10 m/s "
                   "makes 30480 wake rows (4 root chords), more than the lattice's bound "
                   "MAX_WAKE_ROWS = 10000: start the speeds higher or shorten the wake"]


class _Result:
    """A stand-in of :class:`master.flutter.sweep.FlutterResult`: the onset of a sequence of
    known order in the aero step, f(h) = 22.81 - 5e3 h^1.5 m/s."""

    def __init__(self, config):
        self.aero_dt, self.structure_dt = config.aero.dt, config.structure.max_substep
        self.flutter_speed = 22.81 - 5e3 * config.aero.dt ** 1.5
        self.flutter_frequency_hz = 15.0 + 100.0 * config.aero.dt
        self.primary = {"flutter_speed": self.flutter_speed,
                        "flutter_frequency_hz": self.flutter_frequency_hz}

    def summary(self):
        return {"flutter_speed": self.flutter_speed}


def _counting_flutter(monkeypatch):
    from master.flutter import sweep

    calls = []

    def fake(config, alpha_deg, root_bc, theory, speeds, n_modes):
        calls.append((config.aero.dt, config.structure.max_substep))
        return _Result(config)

    monkeypatch.setattr(sweep, "flutter", fake)
    return calls


@pytest.mark.parametrize("refinements, expected", [
    (dt_study.REFINEMENTS, [2.5e-4, 1.25e-4, 6.25e-5]),
    (dt_study.CENTRED, [5e-4, 2.5e-4, 1.25e-4])])
def test_the_analysis_at_the_configured_step_is_not_run_again(monkeypatch, refinements,
                                                              expected):
    """Given the analysis at the configured steps (``base``), the study runs the other two
    and the paper's steps only; the centred study's steps are 2h, h, h/2 about h, and its
    extrapolation is that of those three."""
    calls = _counting_flutter(monkeypatch)
    config = config_from_dict({"aero": {"dt": 2.5e-4}, "structure": {"max_substep": 2.5e-4}})
    base = _Result(config)
    lines = []
    study = dt_study.dt_study(config, 0.0, "fixed", "corotational", (15.0, 30.0), 8,
                              progress=lines.append, base=base, refinements=refinements)
    assert [s["aero_dt"] for s in study["steps"]] == expected
    assert [s["structure_dt"] for s in study["steps"]] == expected
    assert (2.5e-4, 2.5e-4) not in calls                    # the base is not run again
    assert calls == [(dt, dt) for dt in expected if dt != 2.5e-4] + [dt_study.PAPER_STEPS]
    index = dt_study.configured_index(study)
    assert study["steps"][index]["flutter_speed"] == base.flutter_speed
    onsets = [22.81 - 5e3 * dt ** 1.5 for dt in expected]
    assert [s["flutter_speed"] for s in study["steps"]] == pytest.approx(onsets, rel=1e-15)
    assert study["order"] == pytest.approx(1.5, rel=1e-9)
    assert study["flutter_speed"] == pytest.approx(22.81, rel=1e-12)
    assert study["error_estimate"] == pytest.approx(22.81 - onsets[-1], rel=1e-9)
    assert ("refinements" in study) == (refinements != dt_study.REFINEMENTS)
    assert any("already run" in line for line in lines)
    # without the base, the same object from three analyses of its own
    calls.clear()
    again = dt_study.dt_study(config, 0.0, "fixed", "corotational", (15.0, 30.0), 8,
                              refinements=refinements)
    assert again == study and len(calls) == 4


def test_the_refinements_are_checked_and_bound_the_finest_step():
    with pytest.raises(FlutterError, match=r"refinements \(1, 3, 9\): must be three, each "
                                           r"twice the one before"):
        dt_study.check_steps(config_from_dict({}), (10.0,), (1, 3, 9))
    config = config_from_dict({"aero": {"dt": 4e-5}})
    # h/4 = 1e-5 s at 10 m/s: 15240 rows, refused; h/2 = 2e-5 s (the centred study): 7620
    with pytest.raises(FlutterError, match=r"the finest aero step 1e-05 s at 10 m/s"):
        dt_study.check_steps(config, (10.0,))
    dt_study.check_steps(config, (10.0,), dt_study.CENTRED)


def test_the_command_line_runs_the_configured_analysis_once(monkeypatch, capsys):
    """``aefmu flutter --dt-study``: its own analysis is the study's first row, not run a
    second time (four analyses: h, h/2, h/4 and the paper's steps)."""
    from master.cli import flutter as cli_flutter
    from master.flutter import sweep

    calls = _counting_flutter(monkeypatch)
    monkeypatch.setattr(cli_flutter, "flutter", sweep.flutter)      # the counting stand-in
    rc = cli.main(["flutter", "--dt-study", "--json", "--speeds", "15:30:5"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert calls == [(2.5e-4, 2.5e-4), (1.25e-4, 1.25e-4), (6.25e-5, 6.25e-5),
                     dt_study.PAPER_STEPS]
    study = json.loads(captured.out)["dt_extrapolated"]
    assert [s["aero_dt"] for s in study["steps"]] == [2.5e-4, 1.25e-4, 6.25e-5]
    assert "refinements" not in study


def test_the_other_steps_run_over_the_grid_about_the_base_onset(monkeypatch):
    """The analyses at the other steps and at the paper's take the grid's speeds within
    ONSET_WINDOW of the base onset (recorded as window_speeds); one that finds no onset
    there runs over the whole grid again; without a base onset, or with a window of fewer
    than WINDOW_MIN_SPEEDS speeds, the whole grid."""
    from master.flutter import sweep

    grid = tuple(float(u) for u in range(10, 61, 2))
    assert dt_study.onset_window(grid, None) == grid
    assert dt_study.onset_window(grid, 20.0) == (16.0, 18.0, 20.0, 22.0, 24.0, 26.0)
    assert dt_study.onset_window((10.0, 20.0, 30.0), 20.0) == (10.0, 20.0, 30.0)
    seen = []

    def fake(config, alpha_deg, root_bc, theory, speeds, n_modes):
        seen.append((config.aero.dt, tuple(speeds)))
        result = _Result(config)
        if config.aero.dt == 1.25e-4 and len(speeds) < len(grid):
            result.primary, result.flutter_speed = None, None     # not found in the window
        return result

    monkeypatch.setattr(sweep, "flutter", fake)
    config = config_from_dict({"aero": {"dt": 5e-4}, "structure": {"max_substep": 5e-4}})
    study = dt_study.dt_study(config, 0.0, "fixed", "corotational", grid, 8)
    window = dt_study.onset_window(grid, _Result(config).flutter_speed)
    assert len(window) < len(grid) and study["window_speeds"] == list(window)
    assert seen == [(5e-4, grid), (2.5e-4, window), (1.25e-4, window), (1.25e-4, grid),
                    (dt_study.PAPER_STEPS[0], window)]
    assert [s["flutter_speed"] for s in study["steps"]] == pytest.approx(
        [22.81 - 5e3 * dt ** 1.5 for dt in (5e-4, 2.5e-4, 1.25e-4)], rel=1e-15)
