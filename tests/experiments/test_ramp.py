"""The ramp's options and its folder (master/experiments/ramp.py): the bounds of
RampOptions, run.json files of older versions, and re-analysis through RunFolder."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from master.config import Config
from master.coupling.engine import FIELDS, TIP_CHANNELS, CouplingSettings, StepRecord
from master.errors import ConfigError
from master.experiments.folder import History, RunFolder
from master.experiments.ramp import (RampOptions, load_run_options, reanalyse,
                                     saved_options, saved_settings)
from synthetic import pulse_response


def test_the_defaults_live_on_ramp_options():
    options = RampOptions()
    assert options.dwell == 1.0 and options.min_dwell == 0.3
    assert options.shortest_hold() == pytest.approx(0.3, abs=1e-12)


def test_a_dwell_shorter_than_the_verdicts_need_is_refused_with_the_minimum():
    with pytest.raises(ConfigError, match=r"^dwell = 0.15 s: must be at least 0.3 s "
                                          r"\(transition_s 0.01 s \+ disturbance_s 0.01 s "
                                          r"\+ min_record_s 0.28 s"):
        RampOptions(speeds=(21.0, 23.0), dwell=0.15, down=True)
    assert RampOptions(speeds=(21.0, 23.0), dwell=0.4).dwell == 0.4
    with pytest.raises(ConfigError, match=r"^dwell = 0.5 s: must be at least 0.59 s"):
        RampOptions(dwell=0.5, min_dwell=0.6, transition_s=0.3)
    with pytest.raises(ConfigError, match=r"^min_dwell = 0.3 s: must be at least 0.39 s"):
        RampOptions(transition_s=0.1)
    # a longer pulse or record asks for more
    assert RampOptions(disturbance_s=0.05, min_dwell=0.34).shortest_hold() == \
        pytest.approx(0.34)
    with pytest.raises(ConfigError, match="min_record_s = 0"):
        RampOptions(min_record_s=0)


def test_a_fixed_time_hold_has_no_verdicts_and_may_be_short():
    """``aefmu run --time 0.005``: min_dwell = dwell, the hold ends at the dwell."""
    options = RampOptions(speeds=(22.0,), dwell=0.005, min_dwell=0.005, transition_s=0.0)
    assert options.dwell == 0.005
    with pytest.raises(ConfigError, match=r"^min_dwell = 0.32 s: must not exceed dwell = "
                                          r"0.31 s"):
        RampOptions(dwell=0.31, min_dwell=0.32, transition_s=0.0)


def test_saved_settings_read_a_run_json_of_the_old_names():
    recorded = dataclasses.asdict(CouplingSettings(tol=1e-4))
    recorded["max_iterations"] = recorded.pop("max_subiterations")
    recorded["floors"] = [1e-7, 1e-5, 1e-2]
    settings = saved_settings({"settings": recorded})
    assert settings.max_subiterations == 25 and settings.floors == (1e-7, 1e-5, 1e-2)
    assert settings == dataclasses.replace(CouplingSettings(tol=1e-4),
                                           floors=(1e-7, 1e-5, 1e-2))


def _record(t, uz, vz):
    tips = dict.fromkeys(TIP_CHANNELS, 0.0)
    tips.update(tip_uz=float(uz), tip_vz=float(vz), tip_uy=0.1 * float(uz))
    return StepRecord(t=float(t), h=5e-4, U=20.0, iterations=1, rejections=0, tips=tips,
                      lift=0.0, residuals=dict.fromkeys(FIELDS, 1e-9))


def test_reanalyse_reads_and_writes_the_folder_through_run_folder(tmp_path):
    """A folder written by an older version (no min_record_s, max_iterations in the
    settings, the point states of an older rule): re-analysed, every point is summarised
    again from the history and says so."""
    t = np.arange(5e-4, 0.6 + 2.5e-4, 5e-4)
    uz, vz = pulse_response(t, [(16.0, 0.011, 1e-3), (45.0, 0.05, 4e-4)])
    history = History()
    for x in zip(t, uz, vz):
        history.append(_record(*x))
    options = dataclasses.asdict(RampOptions(speeds=(20.0,), dwell=1.5))
    options.pop("min_record_s")
    settings = dataclasses.asdict(CouplingSettings())
    settings["max_iterations"] = settings.pop("max_subiterations")
    folder = RunFolder(tmp_path / "old")
    folder.write_run({"options": options, "settings": settings,
                      "config": dataclasses.asdict(Config()), "case": {}})
    folder.write_points([{"U": 20.0, "branch": "up", "state": "transient", "t_start": 0.0,
                          "t_end": float(t[-1]), "transition_s": 0.0}])
    folder.write_summary({"alpha_deg": 0.0, "points": [], "wall_seconds": 12.0})
    folder.write_history(history)

    summary = reanalyse(folder.path)
    (point,) = folder.points()
    assert point["state"] == "damped" and point["reanalysed"] is True
    assert point["damping_ratio"] == pytest.approx(0.011, rel=1e-6)
    assert folder.summary() == summary and summary["wall_seconds"] == 12.0
    assert summary["points"][0]["damping_ratio"] == point["damping_ratio"]
    saved = load_run_options(folder.path)
    assert saved_options(saved).min_record_s == RampOptions().min_record_s
    assert saved_settings(saved).max_subiterations == 25


def test_a_folder_without_a_run_or_a_history_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="not a ramp output folder"):
        reanalyse(tmp_path)
    with pytest.raises(ConfigError, match="cannot resume"):
        load_run_options(tmp_path)
    folder = RunFolder(tmp_path)
    folder.write_run({"options": dataclasses.asdict(RampOptions()),
                      "config": dataclasses.asdict(Config())})
    with pytest.raises(ConfigError, match="cannot re-analyse.*points.json"):
        reanalyse(tmp_path)
