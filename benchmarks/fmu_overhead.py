"""Cost of the FMI layer: one fmi2DoStep against a direct call of the core step, for each
FMU at the default mesh, and one get/set of all array ports. Prints one JSON object.

    python benchmarks/fmu_overhead.py [--steps 10]

Both sides do the same work from the same state: the shell FMU's communication step of
``aero.dt`` is ``ceil(dt / max_substep)`` Newmark steps, so the direct side calls
``model.step`` that many times; the aero FMU's step is one lattice step plus the
transfer in and out (``Interface.step_inputs`` / ``to_struct``), as on the direct side.
``fmi_overhead_fraction`` relates the FMI cost of one coupled step (both doSteps and the
array traffic of one subiteration: set p; get uz, vz; set uz, vz; get p) to its compute.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from machine import machine_info   # benchmarks/machine.py, this script's folder
from master import models
from master.fmi.build import build_fmus
from master.config import Config
from master.fmi.fmu_handle import FmuHandle


def _best_mean(fn, n: int, rounds: int = 3) -> float:
    """Mean seconds per call of ``fn`` over ``n`` calls, best of ``rounds``."""
    best = math.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def _interleaved(direct, through_fmi, n: int) -> tuple[dict, dict]:
    """Time ``n`` alternating calls of each (the machine may be shared: alternating
    exposes both to the same load); median and minimum seconds per call."""
    times = {"direct": [], "fmi": []}
    for _ in range(n):
        for name, fn in (("direct", direct), ("fmi", through_fmi)):
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return tuple({"median_s": float(np.median(t)), "min_s": float(np.min(t))}
                  for t in (times["direct"], times["fmi"]))


def shell_timings(config: Config, fmu_path: Path, n_steps: int) -> dict:
    s = config.structure
    mesh, model = models.shell_model(config)
    h = config.aero.dt
    n_sub = max(1, math.ceil(h / s.max_substep - 1e-9))
    pressure = np.full(len(mesh.nodes), 20.0)

    state = model.initial_state()

    def direct_step():
        nonlocal state
        for _ in range(n_sub):
            state, _ = model.step(state, pressure, h / n_sub, tol=s.newton_tol)

    with FmuHandle(fmu_path, "shell_bench") as fmu:
        fmu.initialize()
        fmu.set_array("p", pressure)
        counter = [0]

        def fmi_step():
            if not fmu.do_step(counter[0] * h, h):
                raise RuntimeError(fmu.messages[-1][1])
            counter[0] += 1

        direct, through_fmi = _interleaved(direct_step, fmi_step, n_steps)
        uz = np.empty(fmu.array_size("uz"))
        set_p = _best_mean(lambda: fmu.set_array("p", pressure), 200)
        get_u = _best_mean(lambda: fmu.get_array("uz", out=uz), 200)
        n = fmu.array_size("p")
    return {"n_nodes": n, "substeps_per_doStep": n_sub, "direct_step": direct,
            "fmi_doStep": through_fmi,
            "overhead_s": through_fmi["min_s"] - direct["min_s"],
            "overhead_median_s": through_fmi["median_s"] - direct["median_s"],
            "set_p_all_s": set_p, "get_uz_all_s": get_u,
            "set_per_value_us": 1e6 * set_p / n, "get_per_value_us": 1e6 * get_u / n}


def aero_timings(config: Config, fmu_path: Path, n_steps: int) -> dict:
    a = config.aero
    U, alpha, dt = 20.0, math.radians(2.0), a.dt
    mesh = models.shell_mesh(config)
    nodes = mesh.nodes[:, :2]
    vl = models.vortex_lattice(config)
    iface = models.interface(vl, mesh)           # the transfer the aero FMU builds
    uz = 1e-3 * (nodes[:, 1] / nodes[:, 1].max()) ** 2
    vz = 0.1 * uz
    state = vl.initial_state(U, dt)
    vl.step(state, iface.step_inputs(U, a.rho_air, alpha, uz, vz), dt)     # warm A_w cache

    def direct_step():
        nonlocal state
        state, out = vl.step(state, iface.step_inputs(U, a.rho_air, alpha, uz, vz), dt)
        iface.to_struct(out.dp)

    with FmuHandle(fmu_path, "aero_bench") as fmu:
        fmu.initialize(parameters={"alpha_deg": 2.0}, start_values={"U_inf": U})
        fmu.set_array("uz", uz)
        fmu.set_array("vz", vz)
        counter = [0]

        def fmi_step():
            if not fmu.do_step(counter[0] * dt, dt):
                raise RuntimeError(fmu.messages[-1][1])
            counter[0] += 1

        fmi_step()
        direct, through_fmi = _interleaved(direct_step, fmi_step, n_steps)
        p = np.empty(fmu.array_size("p"))
        set_uv = _best_mean(lambda: (fmu.set_array("uz", uz), fmu.set_array("vz", vz)), 200)
        get_p = _best_mean(lambda: fmu.get_array("p", out=p), 200)
        n = fmu.array_size("p")
    return {"n_nodes": n, "n_panels": vl.n_panels, "direct_step": direct,
            "fmi_doStep": through_fmi,
            "overhead_s": through_fmi["min_s"] - direct["min_s"],
            "overhead_median_s": through_fmi["median_s"] - direct["median_s"],
            "set_uz_vz_all_s": set_uv, "get_p_all_s": get_p,
            "set_per_value_us": 1e6 * set_uv / (2 * n), "get_per_value_us": 1e6 * get_p / n}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10,
                        help="shell doSteps timed (the aero FMU: 10x as many)")
    args = parser.parse_args(argv)
    config = Config()
    with tempfile.TemporaryDirectory(prefix="aefmu_bench_") as tmp:
        paths = build_fmus(config, tmp)
        shell = shell_timings(config, paths["shell_structure"], args.steps)
        aero = aero_timings(config, paths["vlm_aero"], 10 * args.steps)
    traffic = shell["set_p_all_s"] + 2 * shell["get_uz_all_s"] + aero["set_uz_vz_all_s"] \
        + aero["get_p_all_s"]
    overhead = max(shell["overhead_s"], 0.0) + max(aero["overhead_s"], 0.0) + traffic
    # minima: the intrinsic cost on a quiet machine (medians are reported as well)
    compute = shell["direct_step"]["min_s"] + aero["direct_step"]["min_s"]
    print(json.dumps({
        "benchmark": "fmu_overhead",
        "machine": machine_info(),
        "mesh": {"n_chord_elements": config.structure.n_chord_elements,
                 "aero_rings": f"{config.aero.n_chord}x{config.aero.n_span}",
                 "communication_step_s": config.aero.dt},
        "shell_structure": shell, "vlm_aero": aero,
        "coupled_step": {"compute_s": compute, "fmi_overhead_s": overhead,
                         "array_traffic_s": traffic,
                         "fmi_overhead_fraction": overhead / compute},
    }, indent=2))


if __name__ == "__main__":
    main()
