"""What the coupling tolerance buys: subiterations, cost and the error of the tip motion.

The paper's wing at α = 4°, ``fixed`` root, coupled by IQN-ILS at each tolerance, twice:
from the static aeroelastic equilibrium at 20 m/s with the ramp's pulse (a decaying
response, 0.2 s), and from the static equilibrium at 28 m/s (above the onset: the flutter
mode grows, 0.2 s). For each tolerance: mean subiterations per step, wall seconds per
simulated second, and the largest deviation of the tip deflection (over h) and tip
velocity from the run at the tightest tolerance. Prints one JSON object.

    python benchmarks/coupling_tolerance.py [--time 0.2] [--tols 1e-8,1e-6,1e-5,1e-4,1e-3]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from coupled import run_scheme  # noqa: E402
from machine import machine_info  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time", type=float, default=0.2)
    parser.add_argument("--tols", default="1e-8,1e-6,1e-5,1e-4,1e-3")
    parser.add_argument("--speeds", default="20,28")
    parser.add_argument("--alpha", type=float, default=4.0)
    args = parser.parse_args()
    tols = sorted((float(x) for x in args.tols.split(",")))

    from threadpoolctl import threadpool_limits

    from master.experiments.case import Case
    from master.config import load_config
    from master.flutter.equilibrium import static_aeroelastic

    config = load_config(None)
    h = config.material.thickness
    case = Case(alpha_deg=args.alpha, bc="fixed")
    runs = []
    with threadpool_limits(1):
        for U in (float(x) for x in args.speeds.split(",")):
            solution = static_aeroelastic(config, args.alpha, U, root_bc="fixed",
                                          theory="corotational")
            start = {"p": solution.p, "uz": solution.uz}
            reference = None
            for tol in tols:                              # the tightest first
                tips: list = []
                result = run_scheme(config, case, "iqn-ils", U, args.time, start, tol=tol,
                                    tips=tips)
                tips = np.array(tips)
                if reference is None:
                    reference = tips
                same = len(tips) == len(reference) and np.allclose(tips[:, 0], reference[:, 0])
                runs.append({
                    "U": U, "tol": tol,
                    "subiterations_mean": result["subiterations_mean"],
                    "rejected_steps": result["rejected_steps"],
                    "wall_seconds_per_simulated_second":
                        result["wall_seconds_per_simulated_second"],
                    "tip_vz_peak": float(np.abs(reference[:, 2]).max()),
                    "max_tip_uz_error_over_h": float(np.abs(tips[:, 1] - reference[:, 1]).max()
                                                     / h) if same else None,
                    "max_tip_vz_error": float(np.abs(tips[:, 2] - reference[:, 2]).max())
                    if same else None})
    print(json.dumps({"benchmark": "coupling_tolerance", "machine": machine_info(),
                      "case": {"alpha_deg": args.alpha, "bc": "fixed",
                               "simulated_seconds": args.time, "reference_tol": tols[0],
                               "n_chord_elements": config.structure.n_chord_elements},
                      "runs": runs}))


if __name__ == "__main__":
    main()
