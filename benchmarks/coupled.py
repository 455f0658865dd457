"""Coupled aero–structure benchmark through the two FMUs; prints one JSON object.

The case of issue 8: the paper's wing at α = 4°, ``fixed`` root, U = 28 m/s, started from
the static aeroelastic equilibrium at that speed (tip deflection of order 10 h) with the
ramp's disturbance pulse, tolerance 1e-6, 0.1 s simulated. For each coupling scheme:
mean and maximum subiterations per step, rejected steps, the structure's Newton iterations
and matrix factorisations per pass (the FMU's ``newton_iterations`` and
``refactorizations`` outputs after each of its steps), and wall seconds per simulated
second split into aero, structure, FMI exchange (get/set, states) and master.

``--case lco``: the large LCO of issue 8, alpha = 4 deg, ``fixed``, 28.5 m/s. The script
rebuilds its start state: from the static equilibrium at that speed it holds ``--warmup``
seconds (default 1.5 s, the LCO is grown by then) with the measured scheme, then measures
the next ``--time`` seconds alone (the counters and clocks of the warm-up subtracted).

``--dt``: the aero step and the structural substep, together (default 5e-4 s, the step
the benchmark was first measured at, whatever the configuration's default); ``--tol`` the
coupling tolerance (1e-6; the study runs at 1e-4); ``--criterion`` the convergence
criterion (the configuration's default, the paper's ``change``, or ``residual``).

    python benchmarks/coupled.py [--case default|lco] [--time 0.1] [--warmup 1.5]
                                 [--methods iqn-ils,aitken,constant] [--alpha 4] [--U 28]
                                 [--n-chord 33] [--blas-threads 1] [--dt 5e-4] [--tol 1e-6]
                                 [--criterion change|residual]
                                 [--rho-infinity R | --amplitude-decay G]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_info  # noqa: E402


class _StructureCounters:
    """Wraps the structure participant's ``advance``: after each of its steps (each
    coupling pass) the FMU's Newton iterations and factorisations of that step."""

    def __init__(self, participant) -> None:
        self.participant, self._advance = participant, participant.advance
        self.passes = self.newton = self.factorizations = 0
        participant.advance = self

    def __call__(self, t: float, h: float) -> bool:
        ok = self._advance(t, h)
        handle = self.participant.handle
        self.passes += 1
        self.newton += int(handle.get("newton_iterations"))
        self.factorizations += int(handle.get("refactorizations"))
        return ok

    def snapshot(self) -> tuple[int, int, int]:
        return self.passes, self.newton, self.factorizations


def run_scheme(config, case, method: str, U: float, sim_time: float, start,
               tol: float = 1e-6, tips: list | None = None, warmup: float = 0.0,
               criterion: str | None = None) -> dict:
    """One coupled run from ``start``, measured after ``warmup`` seconds; with ``tips`` (a
    list) each measured step's (t, tip_uz, tip_vz) is appended to it."""
    from master.experiments.case import NEWTON_TOL_FACTOR, open_case
    from master.coupling.engine import CoupledRun, Coupling, CouplingSettings, reference_scales
    from master.experiments.ramp import _pulse

    oc = open_case(config, case, U, start=start,
                   newton_tol=min(config.structure.newton_tol, NEWTON_TOL_FACTOR * tol))
    try:
        coupling = Coupling(oc.aero, oc.structure, oc.n_nodes,
                            CouplingSettings(method=method, tol=tol,
                                             **({} if criterion is None
                                                else {"criterion": criterion})),
                            scales=reference_scales(oc.thickness, U, oc.rho_air),
                            external_pressure=_pulse(0.0, 2.0, 0.01))
        counters = _StructureCounters(oc.structure)
        coupling.start()
        loop = CoupledRun(coupling, h0=oc.aero_dt)
        while loop.t < warmup - 1e-12:
            loop.step(U)
        stats = coupling.stats
        before = (dict(stats.seconds), stats.steps, stats.rejections, counters.snapshot())
        t0 = time.perf_counter()
        iterations = []
        while loop.t < warmup + sim_time - 1e-12:
            record = loop.step(U)
            iterations.append(record.iterations)
            if tips is not None:
                tips.append((record.t, record.tips["tip_uz"], record.tips["tip_vz"]))
        wall = time.perf_counter() - t0
        tip = oc.structure.get("tip_uz") / oc.thickness
    finally:
        oc.close()
    seconds = {k: v - before[0][k] for k, v in coupling.stats.seconds.items()}
    passes, newton, factorizations = (a - b for a, b in zip(counters.snapshot(), before[3]))
    return {
        "method": method,
        "steps": coupling.stats.steps - before[1],
        "subiterations_mean": round(sum(iterations) / len(iterations), 3),
        "subiterations_max": max(iterations),
        "rejected_steps": coupling.stats.rejections - before[2],
        "structure_passes": passes,
        "newton_iterations_per_pass": round(newton / passes, 3) if passes else None,
        "refactorizations_per_pass": round(factorizations / passes, 3) if passes else None,
        "wall_seconds": round(wall, 3),
        "wall_seconds_per_simulated_second": round(wall / sim_time, 2),
        "wall_per_simulated_second_split": {k: round(v / sim_time, 2)
                                            for k, v in seconds.items()},
        "final_tip_uz_over_h": round(float(tip), 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=("default", "lco"), default="default")
    parser.add_argument("--time", type=float, default=0.1)
    parser.add_argument("--warmup", type=float, default=None,
                        help="s held before the measured time (default 0; 1.5 for --case lco)")
    parser.add_argument("--methods", default="iqn-ils,aitken,constant,explicit")
    parser.add_argument("--alpha", type=float, default=4.0)
    parser.add_argument("--U", type=float, default=None,
                        help="m/s (default 28; 28.5 for --case lco)")
    parser.add_argument("--bc", default="fixed")
    parser.add_argument("--n-chord", type=int, default=33)
    parser.add_argument("--blas-threads", type=int, default=1)
    parser.add_argument("--dt", type=float, default=5e-4,
                        help="s, the aero step and the structural substep (default 5e-4)")
    parser.add_argument("--tol", type=float, default=1e-6)
    parser.add_argument("--criterion", choices=("change", "residual"), default=None)
    integrator = parser.add_mutually_exclusive_group()
    integrator.add_argument("--rho-infinity", type=float, default=None)
    integrator.add_argument("--amplitude-decay", type=float, default=None)
    args = parser.parse_args()
    lco = args.case == "lco"
    if args.U is None:
        args.U = 28.5 if lco else 28.0
    if args.warmup is None:
        args.warmup = 1.5 if lco else 0.0

    from threadpoolctl import threadpool_limits

    from master.coupling.engine import CouplingSettings
    from master.experiments.case import Case
    from master.config import config_from_dict
    from master.flutter.equilibrium import static_aeroelastic

    structure = {"n_chord_elements": args.n_chord, "max_substep": args.dt}
    for name in ("rho_infinity", "amplitude_decay"):
        if getattr(args, name) is not None:
            structure[name] = getattr(args, name)
    config = config_from_dict({"structure": structure, "aero": {"dt": args.dt}})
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
        results = [run_scheme(config, case, m, args.U, args.time, start, tol=args.tol,
                              warmup=args.warmup, criterion=args.criterion)
                   for m in args.methods.split(",")]
    print(json.dumps({
        "benchmark": "coupled",
        "machine": machine_info(),
        "case": {"name": args.case, "alpha_deg": args.alpha, "bc": args.bc, "U": args.U,
                 "tol": args.tol,
                 "criterion": args.criterion or CouplingSettings().criterion,
                 "aero_dt": config.aero.dt, "structure_dt": config.structure.max_substep,
                 "simulated_seconds": args.time, "warmup_seconds": args.warmup,
                 "n_chord_elements": args.n_chord,
                 "rho_infinity": config.structure.rho_infinity,
                 "amplitude_decay": config.structure.amplitude_decay,
                 "static_max_uz_over_h": round(tip0, 3), "static_solution_s": round(static_s, 2),
                 "blas_threads": args.blas_threads},
        "schemes": results,
    }))


if __name__ == "__main__":
    main()
