"""Stand-ins of the study's tasks (fake flutter analyses and ramps with known answers) and
a whole fake study, shared by the study's and the report's tests. Module-level functions,
so that worker processes can import them."""

from __future__ import annotations

# the names below that this module does not use are kept for the tests that import * from it
import argparse  # noqa: F401
import dataclasses  # noqa: F401
import io  # noqa: F401
import json
import math
import os
import shutil  # noqa: F401
import time
from pathlib import Path

import numpy as np
import pytest

from master.cli.study import study_and_report
from master.report import FLUTTER_KEYS, RAMP_KEYS, claims, write_report  # noqa: F401
from master.study import run as study  # noqa: F401
from master.study.executors import make_executor  # noqa: F401
from master.study.grid import (TIME_HISTORY_CASE, CaseSpec, StudyError, case_grid,  # noqa: F401
                               ramp_speeds, select_cases, with_speeds)
from master.study.run import run_study
from master.study.runners import case_config

class Quiet:
    def __init__(self):
        self.lines = []

    def event(self, what, name, detail=""):
        self.lines.append((what, name, detail))


THICKNESS = 1.6e-3


VERDICTS = ("agree", "disagree", "not computed")


# -- synthetic physics ---------------------------------------------------------------------
def onset(theory: str, bc: str, alpha: float) -> tuple[float | None, float]:
    """(flutter speed m/s or None, frequency Hz) of the synthetic wing."""
    if theory == "corotational":
        return 25.0 + 0.5 * alpha, 20.0
    if bc == "springs":
        return 22.0 + alpha, 18.0
    return {1.0: (36.0, 42.5), 2.0: (57.0, 114.0)}.get(alpha, (None, 30.0))


def _speeds(text: str) -> list[float]:
    a, b, s = (float(x) for x in text.split(":"))
    return [a + k * s for k in range(int(round((b - a) / s)) + 1)]


def fake_flutter(spec: CaseSpec) -> dict:
    uf, f0 = onset(spec.theory, spec.bc, spec.alpha_deg)
    points = []
    for U in _speeds(spec.flutter_speeds):
        z0 = 0.05 if uf is None else 0.01 * (uf - U) / uf
        points.append({"U": U, "damping_ratios": [z0, 0.05], "frequencies_hz": [f0, 3 * f0]})
    return {"alpha_deg": spec.alpha_deg, "bc": spec.bc, "theory": spec.theory,
            "flutter_speed": uf, "flutter_frequency_hz": None if uf is None else f0,
            "modes": spec.modes, "points": points}


#: the stand-in time-step study: the onset converges as U(h') = U_inf - K h'^P about the
#: study's step H, whose onset is the fake analysis's; U_inf is 1 m/s above it
DT_ORDER, DT_STEP, DT_SHIFT = 1.5, 5e-4, 1.0
#: the analysis whose stand-in time-step study is not monotone
NOT_MONOTONE = "corotational-springs-a0"


def fake_dt_study(spec: CaseSpec, uf: float | None, f0: float) -> dict:
    """A ``dt_extrapolated`` object of the centred study (2h, h, h/2) about ``uf``."""
    from master.flutter.dt_study import PAPER_STEPS, richardson

    k = DT_SHIFT / DT_STEP ** DT_ORDER
    steps = [{"aero_dt": h, "structure_dt": h, "branch": "primary",
              "flutter_speed": None if uf is None else uf + DT_SHIFT - k * h ** DT_ORDER,
              "frequency_hz": None if uf is None else f0 - 100.0 * (h - DT_STEP)}
             for h in (2 * DT_STEP, DT_STEP, DT_STEP / 2)]
    if spec.flutter_key == NOT_MONOTONE:
        steps[2]["flutter_speed"] = steps[0]["flutter_speed"]
    out = {"steps": steps, "refinements": [0.5, 1, 2],
           "paper_steps": {"aero_dt": PAPER_STEPS[0], "structure_dt": PAPER_STEPS[1],
                           "branch": "primary",
                           "flutter_speed": None if uf is None else uf - 0.5,
                           "frequency_hz": None if uf is None else f0}}
    if uf is None:
        return out | {"flutter_speed": None, "frequency_hz": None, "order": None,
                      "error_estimate": None, "asymptotic": False,
                      "reason": "no flutter onset at one of the steps"}
    speed = richardson([s["flutter_speed"] for s in steps])
    frequency = richardson([s["frequency_hz"] for s in steps])
    return out | {"flutter_speed": speed["value"], "frequency_hz": frequency["value"],
                  "order": speed["order"], "error_estimate": speed["error_estimate"],
                  "asymptotic": speed["asymptotic"], "reason": speed["reason"]}


def fake_flutter_dt(spec: CaseSpec) -> dict:
    """:func:`fake_flutter` with its time-step study (:func:`fake_dt_study`)."""
    summary = fake_flutter(spec)
    uf, f0 = onset(spec.theory, spec.bc, spec.alpha_deg)
    return summary | {"dt_extrapolated": fake_dt_study(spec, uf, f0)}


def fake_ramp(spec: CaseSpec, out_dir: Path) -> dict:
    uf, f0 = onset(spec.theory, spec.bc, spec.alpha_deg)
    spring_factor = 1.0 + 0.05 * (4.0 - spec.alpha_deg) / 4.0 if spec.bc == "springs" else 1.0
    ratio = 2.0 if spec.theory == "von_karman" else 1.0
    schedule = [(U, "up") for U in spec.speeds]
    if spec.down:
        schedule += [(U, "down") for U in reversed(spec.speeds[:-1])]
    points = []
    for U, branch in schedule:
        above = U > uf
        f = f0 * (1 + 0.001 * (U - uf))
        points.append({"U": U, "branch": branch, "mean_tip_uz": 1e-3 * spec.alpha_deg,
                       "tip_vz_amplitude": 0.5 * (U - uf) * spring_factor if above else None,
                       "tip_uz_amplitude_over_h": (0.5 * (U - uf) / (2 * math.pi * f)
                                                   / THICKNESS) if above else None,
                       "frequency_hz": f, "inplane_frequency_hz": ratio * f,
                       "damping_ratio": 0.01 * (uf - U) / uf, "subiterations_mean": 2.2,
                       "rejected_steps": 0})
    if spec.kind == "time_history" or spec.name == TIME_HISTORY_CASE:
        t = np.linspace(0.0, 0.5 * len(spec.speeds), 50 * len(spec.speeds))
        U = np.repeat(spec.speeds, 50)
        np.savez(Path(out_dir) / "history.npz", t=t, U=U, tip_uz=1e-3 * np.sin(60 * t),
                 tip_ux=1e-5 * np.sin(60 * t), tip_uy=2e-5 * np.sin(60 * t))
    return {"alpha_deg": spec.alpha_deg, "bc": spec.bc, "theory": spec.theory,
            "tol": spec.tol, "method": spec.method, "flutter_speed": uf,
            "flutter_frequency_hz": f0, "flutter_speed_from_amplitude": uf,
            "points": points, "wall_seconds": 1.0,
            "simulated_seconds": 2.0 * len(schedule), "out": str(out_dir)}


def failing_ramp(spec: CaseSpec, out_dir: Path) -> dict:
    if spec.name == "corotational-fixed-a1":
        raise RuntimeError("the coupling diverged at t = 1.25 s")
    return fake_ramp(spec, out_dir)


def interrupting_ramp(spec: CaseSpec, out_dir: Path) -> dict:
    """Records each call; the first call of corotational-fixed-a1 leaves a partial summary
    and a checkpoint behind and is interrupted (Ctrl-C)."""
    with open(Path(out_dir).parents[1] / "calls.jsonl", "a") as fh:
        fh.write(json.dumps({"name": spec.name, "resume": spec.resume}) + "\n")
    if spec.name == "corotational-fixed-a1" and not spec.resume:
        partial = fake_ramp(spec, out_dir)
        partial["points"] = partial["points"][:3]
        (Path(out_dir) / "summary.json").write_text(json.dumps(partial))
        (Path(out_dir) / "checkpoint").mkdir()
        (Path(out_dir) / "checkpoint" / "meta.json").write_text('{"index": 3}')
        raise KeyboardInterrupt
    return fake_ramp(spec, out_dir)


def sleeper(started: str, seconds: float) -> str:
    """A task that says it has started and then waits (for the pool's interruption)."""
    Path(started).write_text("started")
    t0 = time.time()
    while time.time() - t0 < seconds:
        time.sleep(0.05)
    return "finished"


def recording_ramp(spec: CaseSpec, out_dir: Path) -> dict:
    """Records each call as :func:`interrupting_ramp` does, and never interrupts."""
    with open(Path(out_dir).parents[1] / "calls.jsonl", "a") as fh:
        fh.write(json.dumps({"name": spec.name, "resume": spec.resume}) + "\n")
    return fake_ramp(spec, out_dir)


def configured_flutter(spec: CaseSpec) -> dict:
    """:func:`fake_flutter`, after building the case's wing as the real analysis does
    (:func:`master.study.runners.case_config`): fails where the worker cannot."""
    summary = fake_flutter(spec)
    summary["thickness"] = case_config(spec).material.thickness
    return summary


def configured_ramp(spec: CaseSpec, out_dir: Path) -> dict:
    """:func:`fake_ramp`, after building the case's wing as the real ramp does; the wing's
    thickness and the worker's folder go into ``worker.json`` beside the summary."""
    config = case_config(spec)
    (Path(out_dir) / "worker.json").write_text(json.dumps(
        {"thickness": config.material.thickness, "cwd": os.getcwd()}))
    return fake_ramp(spec, out_dir)


def blas_probe() -> tuple[str | None, int]:
    from threadpoolctl import threadpool_info
    return (os.environ.get("OPENBLAS_NUM_THREADS"),
            max((i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"),
                default=-1))


def _run(cases, out, report=True, **kw):
    """The study of ``cases`` into ``out`` with the stand-in tasks, then (``report``) its
    report, as ``aefmu study`` does (:func:`master.cli.study.study_and_report`)."""
    kw.setdefault("run_case", fake_ramp)
    kw.setdefault("run_flutter", fake_flutter)
    kw.setdefault("progress", Quiet())
    kw.setdefault("workers", 1)
    thickness = kw.pop("thickness", THICKNESS)
    figures = kw.pop("figures", False)        # drawn in test_figures_in_the_papers_layout
    if not report:
        return run_study(cases, out, **kw)
    return study_and_report(cases, out, thickness=thickness, figures=figures, **kw)


def _grid_named(*names):
    return select_cases(case_grid(), list(names))


def _without_out(results: dict) -> dict:
    return [{k: v for k, v in c.items() if k != "out"} for c in results["cases"]]


# -- the report ------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def full_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    result = _run(case_grid(down=True), out, workers=1, figures=True)
    return out, result
