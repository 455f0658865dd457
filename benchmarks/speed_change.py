"""What a ramp's speed change costs: a step against a smooth change at incidence.

The paper's wing at α = 2°, ``fixed`` root, tolerance 1e-4: a ramp from the static
equilibrium at 17.85 m/s (held 0.1 s) to 19.34 m/s (held 0.1 s), once with the speed
stepped at once (``--transition 0``) and once for each given change duration. For each:
mean subiterations per step of the first hold and of the second (after its change) and
the wall seconds of the ramp. A step of U at α ≠ 0 steps the static load and sets the plate's
undamped ~300 Hz modes ringing (docs/study/discussion.md, "Speed steps at incidence").
Prints one JSON object.

    python benchmarks/speed_change.py [--transitions 0,0.005,0.01,0.02] [--hold 0.1]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_info  # noqa: E402

SPEEDS = (17.85, 19.34)
ALPHA_DEG = 2.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", default="0,0.005,0.01,0.02",
                        help="change durations, s (0: a step)")
    parser.add_argument("--hold", type=float, default=0.1, help="each hold, s")
    args = parser.parse_args()
    durations = [float(x) for x in args.transitions.split(",")]

    from threadpoolctl import threadpool_limits

    from master.experiments.case import Case
    from master.config import load_config
    from master.coupling.engine import CouplingSettings
    from master.experiments.ramp import Ramp, RampOptions

    config = load_config(None)
    rows = []
    with threadpool_limits(1), tempfile.TemporaryDirectory() as tmp:
        for duration in durations:
            options = RampOptions(speeds=SPEEDS, dwell=args.hold, min_dwell=args.hold,
                                  transition_s=duration)
            ramp = Ramp(config, Case(alpha_deg=ALPHA_DEG), options,
                        CouplingSettings(tol=1e-4), Path(tmp) / f"T{duration:g}")
            wall = time.perf_counter()
            ramp.run()
            wall = time.perf_counter() - wall
            t, it = ramp.history.array("t"), ramp.history.array("iterations")
            second = ramp.points[1]
            after = t > second["t_start"] + duration + 1e-12
            rows.append({"transition_s": duration,
                         "subiterations_first_hold": float(np.mean(it[t <= second["t_start"]])),
                         "subiterations_second_hold": float(np.mean(it[after])),
                         "steps_second_hold": int(after.sum()),
                         "wall_seconds_ramp": round(wall, 2)})
            print(f"transition {duration:g} s: {rows[-1]['subiterations_second_hold']:.2f} "
                  f"subiterations per step, {wall:.1f} s", file=sys.stderr)
    s = config.structure
    print(json.dumps({"benchmark": "speed_change", "machine": machine_info(),
                      "sizes": {"n_chord_elements": s.n_chord_elements,
                                "vlm": [config.aero.n_chord, config.aero.n_span],
                                "dt": config.aero.dt},
                      "alpha_deg": ALPHA_DEG, "speeds": SPEEDS, "hold_s": args.hold,
                      "tol": 1e-4, "runs": rows}, indent=1))


if __name__ == "__main__":
    main()
