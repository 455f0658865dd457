"""``aefmu flutter`` (master/cli/flutter.py): the JSON contract and the output folder, the
refused options, the speed grids, and the text report."""

import argparse
import json

import numpy as np
import pytest

from master.cli import flutter as cli
from master.flutter.sweep import DEFAULT_MODES, FlutterResult
from master.flutter.tracking import SpeedPoint, all_crossings


def _parse(argv):
    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(argv)


def test_json_output_has_exactly_the_contract_keys(tmp_path, capsys):
    cfg = tmp_path / "coarse.toml"
    cfg.write_text("[structure]\nn_chord_elements = 8\n[aero]\nn_chord = 8\nn_span = 8\n")
    args = _parse(["flutter", "--config", str(cfg), "--speeds", "14,18,22", "--modes", "4",
                   "--json", "--out", str(tmp_path / "out")])
    assert cli.run(args) == 0
    out = capsys.readouterr().out
    data = json.loads(out)
    assert set(data) == {"alpha_deg", "bc", "theory", "flutter_speed",
                         "flutter_frequency_hz", "modes", "points"}
    assert data["modes"] == 4 and [p["U"] for p in data["points"]] == [14.0, 18.0, 22.0]
    assert all(set(p) == {"U", "damping_ratios", "frequencies_hz"} for p in data["points"])
    assert all(len(p["damping_ratios"]) == 4 for p in data["points"])
    for name in ("flutter.json", "damping_frequency.png", "root_locus.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    stored = json.loads((tmp_path / "out" / "flutter.json").read_text())
    assert {k: stored[k] for k in data} == data      # plus every crossing and the primary one
    assert set(stored) - set(data) == {"crossings", "primary"}


@pytest.mark.parametrize("argv, message", [
    (["--speeds", "10,-5"], "positive"),
    (["--speeds", "0:10:1"], "positive"),
    (["--speeds", "20:10:1"], "not below start"),
    (["--speeds", "10:20:0"], "step"),
    (["--speeds", "fast"], "expected a list like 20,22,24"),
    (["--alpha", "20"], "[-15, 15]"),
    (["--modes", "0"], ">= 1"),
])
def test_bad_input_gives_a_clear_error(argv, message, capsys):
    with pytest.raises(SystemExit):
        _parse(["flutter"] + argv)
    assert message in capsys.readouterr().err


def test_speed_ranges():
    assert _parse(["flutter", "--speeds", "10:12:0.5"]).speeds == (10.0, 10.5, 11.0, 11.5, 12.0)
    assert _parse(["flutter", "--speeds", "20, 25,30"]).speeds == (20.0, 25.0, 30.0)
    defaults = _parse(["flutter"])
    assert defaults.speeds is None and defaults.modes == DEFAULT_MODES


def test_speeds_that_do_not_increase_are_refused(capsys):
    with pytest.raises(SystemExit):
        _parse(["flutter", "--speeds", "20,10"])
    assert "increase" in capsys.readouterr().err


def _synthetic_result(growth_rows, dt=1e-3):
    """A result over speed points of two branches at 0.1 / (2 pi dt) and 0.2 / (2 pi dt) Hz
    with the given growth rates (1/s), and its crossings."""
    pts = [SpeedPoint(U=U, z=np.exp((np.array(g) + 1j * np.array([100.0, 200.0])) * dt),
                      vectors=None, shapes=None, structure=None, residual=0.0, dt=dt)
           for U, g in growth_rows]
    result = FlutterResult(0.0, "fixed", "corotational", 2, pts, None, None, None,
                           seconds_per_point=1.5)
    result.crossings = all_crossings(pts)
    return result


def test_report_without_a_crossing_says_so():
    text = cli.report_text(_synthetic_result([(10.0, (-2.0, -1.0)), (14.0, (-1.0, -3.0))]))
    lines = text.splitlines()
    assert lines[0] == ("linearised flutter: alpha = 0 deg, root 'fixed', corotational, "
                        "2 deformed-state modes")
    assert lines[1] == "no flutter between 10 and 14 m/s"
    # the least stable branch per speed: 10 m/s branch 2 (31.83 Hz), 14 m/s branch 1
    assert lines[3].split() == ["10.000", "31.83", f"{1.0 / np.hypot(1.0, 200.0):+.5f}"]
    assert lines[4].split()[:2] == ["14.000", "15.92"]
    assert lines[-1] == "1.50 s per speed point"


def test_report_lists_the_crossings():
    result = _synthetic_result([(10.0, (-2.0, -1.0)), (12.0, (2.0, -1.0)), (14.0, (-1.0, -1.0))])
    result.flutter_speed, result.flutter_frequency_hz, result.flutter_branch = 11.0, 15.9, 0
    lines = cli.report_text(result).splitlines()
    assert lines[1] == "flutter speed 11.000 m/s, frequency 15.90 Hz (branch 1)"
    assert "  branch  1 unstable at 11.00 m/s, 15.92 Hz (interpolated)" in lines
    assert "  branch  1 stable again at 13.33 m/s, 15.92 Hz (interpolated)" in lines
