"""The aero FMU inside third-party FMI hosts: libcosim (libcosimpy) and a plain C program.

Both run in a subprocess, so that the host's own process exit is part of the test (the
exit is where pythonfmu 0.7.0's unpatched binary corrupts the heap, see
docs/third_party_fmu.md).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmu_fixtures import HERE, TEST_CONFIG, aero_fmu, c_host, libpython, python_paths  # noqa: F401
from master.fmi.fmu_handle import FmuHandle

U, ALPHA_DEG, N_STEPS = 18.0, 3.0, 40


def reference_outputs(fmu_path: Path) -> dict:
    """p[k], lift, CL after N_STEPS steps of dt through the project's own handle."""
    dt = TEST_CONFIG.aero.dt
    with FmuHandle(fmu_path, "reference") as fmu:
        fmu.initialize(parameters={"alpha_deg": ALPHA_DEG}, start_values={"U_inf": U})
        for k in range(N_STEPS):
            assert fmu.do_step(k * dt, dt)
        return {"p": fmu.get_array("p"), "lift": fmu.get_real("lift"),
                "CL": fmu.get_real("CL")}


def test_libcosimpy_runs_the_aero_fmu(aero_fmu, tmp_path):
    pytest.importorskip("libcosimpy")
    md = read_model_description(str(aero_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    dt = TEST_CONFIG.aero.dt
    script = textwrap.dedent(f"""
        import json
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimSlave import CosimLocalSlave
        from libcosimpy.CosimObserver import CosimObserver
        execution = CosimExecution.from_step_size(step_size={round(dt * 1e9)})   # ns
        slave = CosimLocalSlave(fmu_path={str(aero_fmu)!r}, instance_name="aero")
        index = execution.add_local_slave(slave)
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        execution.real_initial_value(index, {vr['U_inf']}, {U!r})
        execution.real_initial_value(index, {vr['alpha_deg']}, {ALPHA_DEG!r})
        assert execution.step({N_STEPS})
        values = observer.last_real_values(index, [{vr['lift']}, {vr['CL']}, {vr['p[1]']}])
        print("RESULT " + json.dumps({{"lift": values[0], "CL": values[1], "p1": values[2],
                           "time": execution.status().current_time}}))
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, done.stdout[-3000:]
    result = json.loads(lines[-1][len("RESULT "):])
    reference = reference_outputs(aero_fmu)
    assert result["lift"] == reference["lift"] and result["CL"] == reference["CL"]
    assert result["p1"] == reference["p"][0]
    assert result["time"] == pytest.approx(N_STEPS * dt * 1e9, rel=1e-9)   # libcosim: ns


def run_c_host(exe: Path, fmu_path: Path, unzip_dir: Path, extra=()) -> subprocess.CompletedProcess:
    with zipfile.ZipFile(fmu_path) as zf:
        zf.extractall(unzip_dir)
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    n = sum(1 for name in vr if name.startswith("p["))
    args = [str(exe), str(unzip_dir.resolve()), md.coSimulation.modelIdentifier, md.guid,
            str(N_STEPS), repr(TEST_CONFIG.aero.dt),
            "--param", f"{vr['alpha_deg']}={ALPHA_DEG!r}", "--set", f"{vr['U_inf']}={U!r}",
            "--get", str(vr["lift"]), "--get", str(vr["CL"])]
    for k in range(1, n + 1):
        args += ["--get", str(vr[f"p[{k}]"])]
    env = dict(os.environ, LD_PRELOAD=str(libpython()), PYTHONPATH=python_paths())
    return subprocess.run(args + list(extra), capture_output=True, text=True, timeout=300,
                          env=env)


@pytest.mark.parametrize("extra", [(), ("--keep-loaded",)], ids=["dlclose", "keep-loaded"])
def test_c_host_runs_the_aero_fmu_and_exits_cleanly(aero_fmu, c_host, tmp_path, extra):
    done = run_c_host(c_host, aero_fmu, tmp_path / "unzipped", extra)
    assert done.returncode == 0, (done.returncode, done.stderr[-3000:])
    assert "corrupted" not in done.stderr and "Fatal" not in done.stderr
    values = [float(line.split()[1]) for line in done.stdout.strip().splitlines()]
    reference = reference_outputs(aero_fmu)
    assert values[0] == reference["lift"] and values[1] == reference["CL"]
    np.testing.assert_array_equal(values[2:], reference["p"])
    assert reference["CL"] > 0.1 * math.radians(ALPHA_DEG)
