"""How near a normal LCO comes to the shell FMU's runaway guard; prints one JSON object.

The paper's wing at alpha = 4 deg, ``fixed``, held at U (default 28.5 m/s, the largest LCO
of the committed study) from the static aeroelastic equilibrium with the ramp's
disturbance pulse, for --time seconds: after every accepted step the shell FMU's outputs
``guard_rotation_margin`` and ``guard_inplane_margin`` (each measure of its last
communication step over its bound; 1 is a refusal) are read, and their largest values,
where they occurred, the tip amplitude reached and the steps the guard refused (rejected
steps whose reason is a runaway) are printed with the wall time.

    python benchmarks/guard_margins.py [--U 28.5] [--time 1.5] [--alpha 4] [--bc fixed]
                                       [--tol 1e-4] [--n-chord 33]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_info  # noqa: E402

MARGINS = ("guard_rotation_margin", "guard_inplane_margin")


class _Refusals(logging.Handler):
    """Counts the shell FMU's discards whose reason is the guard's."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.count = 0
        self.first = None

    def emit(self, record) -> None:
        text = record.getMessage()
        if "RunawayError" in text:
            self.count += 1
            self.first = self.first or text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--U", type=float, default=28.5)
    parser.add_argument("--time", type=float, default=1.5)
    parser.add_argument("--alpha", type=float, default=4.0)
    parser.add_argument("--bc", default="fixed")
    parser.add_argument("--tol", type=float, default=1e-4)
    parser.add_argument("--n-chord", type=int, default=33)
    args = parser.parse_args()

    from threadpoolctl import threadpool_limits

    from master.config import config_from_dict
    from master.coupling.engine import CoupledRun, Coupling, CouplingSettings, reference_scales
    from master.experiments.case import NEWTON_TOL_FACTOR, Case, open_case
    from master.experiments.ramp import _pulse
    from master.flutter.equilibrium import static_aeroelastic

    refusals = _Refusals()
    logging.getLogger("master.fmi.fmu_handle").addHandler(refusals)
    config = config_from_dict({"structure": {"n_chord_elements": args.n_chord}})
    case = Case(alpha_deg=args.alpha, bc=args.bc)
    with threadpool_limits(1):
        start = None
        if args.alpha != 0.0:
            s = static_aeroelastic(config, args.alpha, args.U, root_bc=args.bc,
                                   theory="corotational")
            start = {"p": s.p, "uz": s.uz}
        oc = open_case(config, case, args.U, start=start,
                       newton_tol=min(config.structure.newton_tol,
                                      NEWTON_TOL_FACTOR * args.tol))
        largest = {m: (0.0, None) for m in MARGINS}
        peak = 0.0
        try:
            coupling = Coupling(oc.aero, oc.structure, oc.n_nodes,
                                CouplingSettings(tol=args.tol),
                                scales=reference_scales(oc.thickness, args.U, oc.rho_air),
                                external_pressure=_pulse(0.0, 2.0, 0.01))
            coupling.start()
            loop = CoupledRun(coupling, h0=oc.aero_dt)
            t0 = time.perf_counter()
            while loop.t < args.time - 1e-12:
                record = loop.step(args.U)
                for m in MARGINS:
                    value = float(oc.structure.get(m))
                    if value > largest[m][0]:
                        largest[m] = (value, record.t)
                if record.t > args.time / 2:
                    peak = max(peak, abs(record.tips["tip_uz"]))
            wall = time.perf_counter() - t0
            steps, rejected = coupling.stats.steps, coupling.stats.rejections
        finally:
            oc.close()
    structure = config.structure
    print(json.dumps({
        "benchmark": "guard_margins",
        "machine": machine_info(),
        "case": {"alpha_deg": args.alpha, "bc": args.bc, "U": args.U, "tol": args.tol,
                 "simulated_seconds": args.time, "n_chord_elements": args.n_chord,
                 "rho_infinity": structure.rho_infinity,
                 "amplitude_decay": structure.amplitude_decay,
                 "guard_rotation_step": structure.guard_rotation_step,
                 "guard_inplane_ratio": structure.guard_inplane_ratio},
        "largest_margins": {m: {"value": round(v, 5), "t": t} for m, (v, t) in largest.items()},
        "tip_uz_peak_over_h_second_half": round(peak / oc.thickness, 3),
        "steps": steps, "rejected_steps": rejected, "guard_refusals": refusals.count,
        "first_refusal": refusals.first,
        "wall_seconds": round(wall, 2),
    }))


if __name__ == "__main__":
    main()
