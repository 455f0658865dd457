"""benchmarks/coupled.py runs (a smoke test of the script at a tiny size, not a timing):
the default and the LCO case print one JSON object with the split, the subiterations, the
structure's Newton iterations and refactorisations per pass, and the machine."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("case", ["default", "lco"])
def test_the_coupled_benchmark_prints_its_json(case, tmp_path):
    env = {"AEFMU_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "coupled.py"), "--case", case,
         "--n-chord", "8", "--time", "0.005", "--warmup", "0.005" if case == "lco" else "0",
         "--methods", "iqn-ils"], capture_output=True, text=True, env=env, cwd=tmp_path,
        timeout=600)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["benchmark"] == "coupled" and "cpu_count" in report["machine"]
    assert report["case"]["name"] == case
    assert report["case"]["U"] == (28.5 if case == "lco" else 28.0)
    scheme = report["schemes"][0]
    assert scheme["steps"] == 10                                    # 0.005 s at 5e-4 s
    assert set(scheme["wall_per_simulated_second_split"]) == {"aero", "structure",
                                                              "exchange", "master"}
    assert scheme["structure_passes"] >= scheme["steps"]
    assert scheme["newton_iterations_per_pass"] >= 1
    assert scheme["refactorizations_per_pass"] >= 0
    assert 1 <= scheme["subiterations_mean"] <= scheme["subiterations_max"]


def test_the_benchmark_takes_its_step_tolerance_and_criterion(tmp_path):
    env = {"AEFMU_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "coupled.py"), "--n-chord", "8",
         "--time", "0.005", "--methods", "iqn-ils", "--dt", "2.5e-4", "--tol", "1e-4",
         "--criterion", "residual"], capture_output=True, text=True, env=env,
        cwd=tmp_path, timeout=600)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    case = report["case"]
    assert (case["aero_dt"], case["structure_dt"], case["tol"], case["criterion"]) == (
        2.5e-4, 2.5e-4, 1e-4, "residual")
    assert report["schemes"][0]["steps"] == 20                      # 0.005 s at 2.5e-4 s
