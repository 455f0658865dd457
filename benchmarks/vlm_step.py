"""Vortex-lattice step benchmark: prints one JSON object on stdout.

The paper's case: 900 rings, 4-chord wake, dt = 5e-4 s, U = 25 m/s (122 wake rows,
3660 wake rings). Times the one-off set-up (A_b assembly and LU factorisation), the
rebuild of A_w after a speed change, the unsteady step alone and with the transfer to
and from the 595-node shell mesh.

    python benchmarks/vlm_step.py [--steps 2000]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np


def benchmark(steps: int = 2000) -> dict:
    from fmus.shell_structure.mesh import delta_wing_mesh
    from fmus.vlm_aero import Interface, StepInputs, VortexLattice

    dt, U, rho, alpha = 5e-4, 25.0, 1.225, 0.01
    t0 = time.perf_counter()
    vl = VortexLattice.delta_wing()
    setup_s = time.perf_counter() - t0

    mesh = delta_wing_mesh()
    t0 = time.perf_counter()
    interface = Interface.for_lattice(vl, mesh.nodes, elements=mesh.elements)
    interface_s = time.perf_counter() - t0

    state = vl.initial_state(U, dt)
    inputs = StepInputs(U_inf=U, rho=rho, alpha=alpha)
    t0 = time.perf_counter()
    state, _ = vl.step(state, inputs, dt)            # builds A_w for this pattern
    first_step_s = time.perf_counter() - t0
    for _ in range(50):
        state, _ = vl.step(state, inputs, dt)
    t0 = time.perf_counter()
    for _ in range(steps):
        state, out = vl.step(state, inputs, dt)
    step_ms = (time.perf_counter() - t0) / steps * 1e3

    uz = 1e-3 * (mesh.nodes[:, 1] / 0.381) ** 2
    vz = np.zeros(len(uz))
    t0 = time.perf_counter()
    for _ in range(steps):
        coupled = interface.step_inputs(U, rho, alpha, uz, vz)
        state, out = vl.step(state, coupled, dt)
        p_nodes = interface.to_struct(out.dp)
    coupled_ms = (time.perf_counter() - t0) / steps * 1e3

    rebuilds = []
    for speed in (25.5, 26.0, 26.5):                 # each change: one new wake pattern
        builds = vl.wake_builds
        state, _ = vl.step(state, StepInputs(U_inf=speed, rho=rho, alpha=alpha), dt)
        assert vl.wake_builds == builds + 1
        rebuilds.append(vl.last_wake_build_s)

    return {
        "benchmark": "vlm_step",
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "numpy": np.__version__},
        "sizes": {"panels": vl.n_panels, "wake_rows": state.n_wake_rows,
                  "wake_rings": state.n_wake_rows * vl.n_span,
                  "struct_nodes": interface.n_nodes},
        "dt_s": dt, "U_inf": U, "steps_timed": steps,
        "setup_s": round(setup_s, 4),
        "interface_setup_s": round(interface_s, 4),
        "first_step_with_wake_build_s": round(first_step_s, 4),
        "ms_per_step": round(step_ms, 4),
        "ms_per_step_with_transfer": round(coupled_ms, 4),
        "wake_rebuild_s": [round(r, 4) for r in rebuilds],
        "wake_builds_total": vl.wake_builds,
        "note": "after a speed change A_w is rebuilt every step until the rows shed at the "
                "old speed have left the wake (about wake_rows steps)",
        "check_CL": round(out.CL, 6), "check_p_nodes_max": round(float(p_nodes.max()), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    print(json.dumps(benchmark(parser.parse_args().steps)))


if __name__ == "__main__":
    main()
