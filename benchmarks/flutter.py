"""Linearised flutter analysis benchmark (``aefmu flutter`` in-process); prints one JSON object.

One analysis of the study's kind at the paper's resolution by default (33 shell elements
along the root, 30 x 30 lattice, 16 modes, the study's speeds 10:60:2.5 m/s): wall seconds
in total and per speed point, the number of points solved (grid, step halvings and the
onset's refinement), and the wall split into the static aeroelastic equilibria, the
modal bases, the coupled systems' set-up (wake influence matrix included) and the
eigenvalue iterations (all branch solves; the homotopy at the first speed apart as well),
measured by wrapping those functions.

    python benchmarks/flutter.py [--alpha 4] [--bc fixed] [--theory corotational]
                                 [--speeds 10:60:2.5] [--modes 16] [--n-chord 33]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_info  # noqa: E402
from master.flutter.sweep import DEFAULT_MODES  # noqa: E402


def timed(module, name: str, seconds: dict, label: str, calls: dict | None = None) -> None:
    """Replace module.name by a wrapper adding its wall time to seconds[label] (and its
    calls to calls[label])."""
    function = getattr(module, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            seconds[label] += time.perf_counter() - t0
            if calls is not None:
                calls[label] += 1
    setattr(module, name, wrapper)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--alpha", type=float, default=4.0)
    parser.add_argument("--bc", default="fixed")
    parser.add_argument("--theory", default="corotational")
    parser.add_argument("--speeds", default="10:60:2.5")
    parser.add_argument("--modes", type=int, default=DEFAULT_MODES)
    parser.add_argument("--n-chord", type=int, default=33)
    parser.add_argument("--blas-threads", type=int, default=1)
    args = parser.parse_args()

    from threadpoolctl import threadpool_limits

    from master.flutter import sweep as fl
    from master.flutter import tracking
    from master.inputs import parse_speeds
    from master.config import config_from_dict

    seconds: dict[str, float] = defaultdict(float)
    calls: dict[str, int] = defaultdict(int)
    timed(fl.FlutterAnalysis, "point", defaultdict(float), "point", calls)
    timed(fl, "static_aeroelastic", seconds, "static_equilibrium")
    timed(fl, "wing_structure", seconds, "modal_basis")
    timed(fl.AeroelasticSystem, "__init__", seconds, "system_setup")
    timed(fl, "initial_branches", seconds, "eigen_homotopy")
    timed(fl, "_solve_branches", seconds, "eigen_solves")
    timed(tracking, "_solve_branches", seconds, "eigen_solves")    # the homotopy's own
    config = config_from_dict({"structure": {"n_chord_elements": args.n_chord}})
    with threadpool_limits(args.blas_threads):
        t0 = time.perf_counter()
        analysis = fl.FlutterAnalysis(config, args.alpha, args.bc, args.theory, args.modes)
        setup = time.perf_counter() - t0
        result = analysis.run(parse_speeds(args.speeds))
        wall = time.perf_counter() - t0
    n_points = calls["point"]
    print(json.dumps({
        "benchmark": "flutter",
        "machine": machine_info(),
        "case": {"alpha_deg": args.alpha, "bc": args.bc, "theory": args.theory,
                 "speeds": args.speeds, "modes": args.modes, "n_chord_elements": args.n_chord,
                 "n_panels": analysis.ops.n_p, "blas_threads": args.blas_threads},
        "flutter_speed": result.flutter_speed,
        "flutter_frequency_hz": result.flutter_frequency_hz,
        "grid_points": len(result.points),
        "points_solved": n_points,
        "wall_seconds": round(wall, 2),
        "setup_seconds": round(setup, 2),
        "seconds_per_point_solved": round((wall - setup) / n_points, 3),
        # eigen_solves: every branch solve, the homotopy's (inside eigen_homotopy) included
        "split_seconds": {k: round(v, 2) for k, v in sorted(seconds.items())},
    }))


if __name__ == "__main__":
    main()
