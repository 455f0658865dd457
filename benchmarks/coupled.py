"""Coupled aero–structure benchmark through the two FMUs; prints one JSON object.

The case of issue 8: the paper's wing at α = 4°, ``fixed`` root, U = 28 m/s, started from
the static aeroelastic equilibrium at that speed (tip deflection of order 10 h) with the
ramp's disturbance pulse, tolerance 1e-6, 0.1 s simulated. For each coupling scheme:
mean and maximum subiterations per step, rejected steps, and wall seconds per simulated
second split into aero, structure, FMI exchange (get/set, states) and master.

    python benchmarks/coupled.py [--time 0.1] [--methods iqn-ils,aitken,constant]
                                 [--alpha 4] [--U 28] [--n-chord 33] [--blas-threads 1]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_info  # noqa: E402


def run_scheme(config, case, method: str, U: float, sim_time: float, start,
               tol: float = 1e-6, tips: list | None = None) -> dict:
    """One coupled run from ``start``; with ``tips`` (a list) each step's (t, tip_uz,
    tip_vz) is appended to it."""
    from master.experiments.case import NEWTON_TOL_FACTOR, open_case
    from master.coupling.engine import CoupledRun, Coupling, CouplingSettings, reference_scales
    from master.experiments.ramp import _pulse

    oc = open_case(config, case, U, start=start,
                   newton_tol=min(config.structure.newton_tol, NEWTON_TOL_FACTOR * tol))
    try:
        coupling = Coupling(oc.aero, oc.structure, oc.n_nodes,
                            CouplingSettings(method=method, tol=tol),
                            scales=reference_scales(oc.thickness, U, oc.rho_air),
                            external_pressure=_pulse(0.0, 2.0, 0.01))
        coupling.start()
        loop = CoupledRun(coupling, h0=oc.aero_dt)
        t0 = time.perf_counter()
        iterations = []
        while loop.t < sim_time - 1e-12:
            record = loop.step(U)
            iterations.append(record.iterations)
            if tips is not None:
                tips.append((record.t, record.tips["tip_uz"], record.tips["tip_vz"]))
        wall = time.perf_counter() - t0
        tip = oc.structure.get("tip_uz") / oc.thickness
    finally:
        oc.close()
    seconds = coupling.stats.seconds
    return {
        "method": method,
        "steps": coupling.stats.steps,
        "subiterations_mean": round(sum(iterations) / len(iterations), 3),
        "subiterations_max": max(iterations),
        "rejected_steps": coupling.stats.rejections,
        "wall_seconds": round(wall, 3),
        "wall_seconds_per_simulated_second": round(wall / sim_time, 2),
        "wall_per_simulated_second_split": {k: round(v / sim_time, 2)
                                            for k, v in seconds.items()},
        "final_tip_uz_over_h": round(float(tip), 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time", type=float, default=0.1)
    parser.add_argument("--methods", default="iqn-ils,aitken,constant,explicit")
    parser.add_argument("--alpha", type=float, default=4.0)
    parser.add_argument("--U", type=float, default=28.0)
    parser.add_argument("--bc", default="fixed")
    parser.add_argument("--n-chord", type=int, default=33)
    parser.add_argument("--blas-threads", type=int, default=1)
    args = parser.parse_args()

    from threadpoolctl import threadpool_limits

    from master.experiments.case import Case
    from master.config import config_from_dict
    from master.flutter.equilibrium import static_aeroelastic

    config = config_from_dict({"structure": {"n_chord_elements": args.n_chord}})
    case = Case(alpha_deg=args.alpha, bc=args.bc)
    with threadpool_limits(args.blas_threads):
        t0 = time.perf_counter()
        start = None
        tip0 = 0.0
        if args.alpha != 0.0:
            solution = static_aeroelastic(config, args.alpha, args.U, root_bc=args.bc,
                                          theory="corotational")
            start = {"p": solution.p, "uz": solution.uz}
            tip0 = float(abs(solution.uz).max()) / config.material.thickness
        static_s = time.perf_counter() - t0
        results = [run_scheme(config, case, m, args.U, args.time, start)
                   for m in args.methods.split(",")]
    print(json.dumps({
        "benchmark": "coupled",
        "machine": machine_info(),
        "case": {"alpha_deg": args.alpha, "bc": args.bc, "U": args.U, "tol": 1e-6,
                 "simulated_seconds": args.time, "n_chord_elements": args.n_chord,
                 "static_max_uz_over_h": round(tip0, 3), "static_solution_s": round(static_s, 2),
                 "blas_threads": args.blas_threads},
        "schemes": results,
    }))


if __name__ == "__main__":
    main()
