"""Vortex-lattice step benchmark: prints one JSON object on stdout.

The paper's case: 900 rings, 4-chord wake, dt = 5e-4 s, U = 25 m/s (122 wake rows,
3660 wake rings). Times the one-off set-up (A_b assembly and LU factorisation, the wake
table), the unsteady step alone and with the transfer to and from the 595-node shell mesh,
a repeated step from one state with other inputs (a coupling subiteration), and the step
after histories that break the regular wake pattern:

- ``speed_change``: the 100 steps after U changes from 25 to 26 m/s;
- ``dt_3e-4``: 100 steps of 3e-4 s from the wake of 5e-4 s steps;
- ``halved_steps``: two steps of dt/2 (a master halving a rejected step), then dt.

Each is timed with the default wake model (tabulated, :mod:`fmus.vlm_aero.wake`) against
the regular-pattern step, and its CL compared with the exact A_w rebuilt at every step
(``wake_model="exact"``, the former behaviour; ``--no-reference`` skips that slow part).
The history runs are interleaved ``--repeats`` times and timed per step (median, and the
mean of the fastest run), so that load from other processes inflates them less.

    python benchmarks/vlm_step.py [--steps 2000] [--history-steps 100] [--repeats 3]
                                  [--blas-threads N] [--no-reference]

``--blas-threads N`` limits the BLAS threads (threadpoolctl) for the whole run; the
regular step is also timed with 1 thread and with the default whatever the option.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_info  # noqa: E402

DT, U, RHO, ALPHA = 5e-4, 25.0, 1.225, 0.01


def _inputs(vl, speed: float, t: float):
    """Step inputs at time t: a 10 Hz slope oscillation, so the wake carries a varying
    circulation (a uniform wake would hide interpolation errors)."""
    from fmus.vlm_aero import StepInputs
    slope = np.full(vl.n_panels, 0.005 * np.sin(2 * np.pi * 10.0 * t))
    return StepInputs(U_inf=speed, rho=RHO, alpha=ALPHA, slope=slope)


def _run(vl, state, schedule):
    """Step through ``schedule`` [(U, dt)]; (final state, CL per step, s per step)."""
    cl, times = [], []
    for speed, dt in schedule:
        inputs = _inputs(vl, speed, state.time + dt)
        t0 = time.perf_counter()
        state, out = vl.step(state, inputs, dt)
        times.append(time.perf_counter() - t0)
        cl.append(out.CL)
    return state, np.array(cl), np.array(times)


def _schedules(n: int) -> dict:
    return {
        "regular": [(U, DT)] * n,
        "speed_change": [(26.0, DT)] * n,
        "dt_3e-4": [(U, 3e-4)] * n,
        "halved_steps": [(U, DT / 2)] * 2 + [(U, DT)] * (n - 2),
    }


def _ms_per_step(vl, state, schedule, repeats: int) -> float:
    return min(_run(vl, state, schedule)[2].mean() for _ in range(repeats)) * 1e3


def histories(vl, state, n: int, repeats: int, reference: bool) -> dict:
    """Per-step times of the regular pattern and of the irregular histories, and CL
    against the exact rebuild. All start from the same state, whose wake carries the
    10 Hz oscillation (150 regular steps). The runs are interleaved ``repeats`` times;
    the time per step is the median over all steps of all runs (robust to load from
    other processes), ``ms_per_step_mean`` the mean of the fastest run."""
    from fmus.vlm_aero import VortexLattice
    schedules = _schedules(n)
    start, _, _ = _run(vl, state, schedules["regular"] + [(U, DT)] * 50)
    times = {name: [] for name in schedules}
    for _ in range(repeats):
        for name, schedule in schedules.items():
            times[name].append(_run(vl, start, schedule)[2])
    median = {name: float(np.median(np.concatenate(t))) * 1e3 for name, t in times.items()}
    mean = {name: min(r.mean() for r in t) * 1e3 for name, t in times.items()}
    regular = median["regular"]
    out = {"regular_ms_per_step": round(regular, 4),
           "regular_ms_per_step_mean": round(mean["regular"], 4)}
    exact = VortexLattice.delta_wing(wake_model="exact") if reference else None
    for name, schedule in schedules.items():
        if name == "regular":
            continue
        case = {"steps": n, "ms_per_step": round(median[name], 4),
                "ms_per_step_mean": round(mean[name], 4),
                "ratio_to_regular": round(median[name] / regular, 3)}
        if exact is not None:
            _, cl, _ = _run(vl, start, schedule)
            _, cl_exact, t_exact = _run(exact, start, schedule)
            case["CL_max_rel_diff_vs_exact"] = float(np.abs(cl / cl_exact - 1.0).max())
            case["CL_max_abs_diff_vs_exact"] = float(np.abs(cl - cl_exact).max())
            case["exact_rebuild_ms_per_step"] = round(t_exact.mean() * 1e3, 2)
        out[name] = case
    if exact is not None:
        _, cl, _ = _run(vl, start, schedules["regular"])
        _run(exact, start, schedules["regular"][:1])                   # builds its A_w
        _, cl_exact, t_exact = _run(exact, start, schedules["regular"])
        out["regular_CL_max_rel_diff_vs_exact"] = float(np.abs(cl / cl_exact - 1.0).max())
        out["regular_exact_ms_per_step"] = round(t_exact.mean() * 1e3, 4)
    return out


def subiterations(vl, state, repeats: int, n: int = 200) -> dict:
    """A step repeated from one state with other slopes (the wake term is kept) against
    steps from ever new states (the wake term is computed)."""
    from fmus.vlm_aero import StepInputs
    slopes = [np.full(vl.n_panels, 1e-4 * k) for k in range(n)]

    def repeated():
        t0 = time.perf_counter()
        for slope in slopes:
            vl.step(state, StepInputs(U, RHO, alpha=ALPHA, slope=slope), DT)
        return (time.perf_counter() - t0) / n

    def fresh():
        s, t0 = state, time.perf_counter()
        for slope in slopes:
            s, _ = vl.step(s, StepInputs(U, RHO, alpha=ALPHA, slope=slope), DT)
        return (time.perf_counter() - t0) / n

    reuses = vl.wake_term_reuses
    t_rep = min(repeated() for _ in range(repeats)) * 1e3
    hits = vl.wake_term_reuses - reuses
    t_new = min(fresh() for _ in range(repeats)) * 1e3
    return {"ms_per_repeated_step": round(t_rep, 4), "ms_per_new_step": round(t_new, 4),
            "gain": round(t_new / t_rep, 2), "wake_term_reuses": hits}


def default_blas_threads() -> int | None:
    """The BLAS thread count in effect (the process default when nothing limits it)."""
    from threadpoolctl import threadpool_info
    return max((p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"),
               default=None)


def blas_threads(vl, state, repeats: int, default: int | None, n: int = 300) -> dict:
    """The regular step with 1 BLAS thread and with the default count ``default``."""
    from threadpoolctl import threadpool_limits
    schedule = [(U, DT)] * n
    with threadpool_limits(limits=1, user_api="blas"):
        one = _ms_per_step(vl, state, schedule, repeats)
    with threadpool_limits(limits=default, user_api="blas"):
        many = _ms_per_step(vl, state, schedule, repeats)
    return {"default_threads": default, "ms_per_step_1_thread": round(one, 4),
            "ms_per_step_default_threads": round(many, 4)}


def benchmark(steps: int = 2000, history_steps: int = 100, repeats: int = 5,
              reference: bool = True, default_threads: int | None = None) -> dict:
    from fmus.shell_structure.mesh import delta_wing_mesh
    from fmus.vlm_aero import Interface, StepInputs, VortexLattice

    t0 = time.perf_counter()
    vl = VortexLattice.delta_wing()
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    table = vl.wake_table()
    table_s = time.perf_counter() - t0

    mesh = delta_wing_mesh()
    t0 = time.perf_counter()
    interface = Interface.for_lattice(vl, mesh.nodes, elements=mesh.elements)
    interface_s = time.perf_counter() - t0

    state = vl.initial_state(U, DT, steady_alpha=ALPHA)
    inputs = StepInputs(U_inf=U, rho=RHO, alpha=ALPHA)
    for _ in range(50):
        state, _ = vl.step(state, inputs, DT)
    t0 = time.perf_counter()
    s = state
    for _ in range(steps):
        s, out = vl.step(s, inputs, DT)
    step_ms = (time.perf_counter() - t0) / steps * 1e3

    uz = 1e-3 * (mesh.nodes[:, 1] / 0.381) ** 2
    vz = np.zeros(len(uz))
    t0 = time.perf_counter()
    s = state
    for _ in range(steps):
        coupled = interface.step_inputs(U, RHO, ALPHA, uz, vz)
        s, out = vl.step(s, coupled, DT)
        p_nodes = interface.to_struct(out.dp)
    coupled_ms = (time.perf_counter() - t0) / steps * 1e3

    exact = VortexLattice.delta_wing(wake_model="exact")
    rebuilds = []
    s = state
    for speed in (25.5, 26.0, 26.5):                 # each change: one new wake pattern
        s, _ = exact.step(s, StepInputs(U_inf=speed, rho=RHO, alpha=ALPHA), DT)
        rebuilds.append(exact.last_wake_build_s)
    del exact

    return {
        "benchmark": "vlm_step",
        "machine": machine_info(),
        "sizes": {"panels": vl.n_panels, "wake_rows": state.n_wake_rows,
                  "wake_rings": state.n_wake_rows * vl.n_span,
                  "struct_nodes": interface.n_nodes},
        "dt_s": DT, "U_inf": U, "steps_timed": steps,
        "setup_s": round(setup_s, 4),
        "wake_table": {"build_s": round(table_s, 4), "nodes": table.n_nodes,
                       "du": table.du, "order": table.order, "s_ref_m": table.s_ref,
                       "MB": round(table.nbytes / 1e6, 2)},
        "exact_wake_matrix_MB": round(8 * vl.n_panels * state.n_wake_rows * vl.n_span / 1e6, 2),
        "interface_setup_s": round(interface_s, 4),
        "ms_per_step": round(step_ms, 4),
        "ms_per_step_with_transfer": round(coupled_ms, 4),
        "subiteration": subiterations(vl, state, repeats),
        "irregular_history": histories(vl, state, history_steps, repeats, reference),
        "blas": blas_threads(vl, state, repeats, default_threads),
        "exact_wake_rebuild_s": [round(r, 4) for r in rebuilds],
        "note": "wake_model 'table' (default) costs the same per step for any history; "
                "'exact' rebuilds A_w every step until rows of another U*dt have left",
        "check_CL": round(out.CL, 6), "check_p_nodes_max": round(float(p_nodes.max()), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--history-steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--blas-threads", type=int, default=None,
                        help="limit the BLAS threads for the whole run (threadpoolctl)")
    parser.add_argument("--no-reference", action="store_true",
                        help="skip the CL comparison with the exact rebuild (slow)")
    args = parser.parse_args()
    # load every BLAS (numpy's and scipy's OpenBLAS are two libraries) before limiting:
    # threadpoolctl limits only the libraries loaded when the limit is set
    import scipy.linalg  # noqa: F401

    import fmus.vlm_aero  # noqa: F401
    default = default_blas_threads()
    limit = contextlib.nullcontext()
    if args.blas_threads is not None:
        from threadpoolctl import threadpool_limits
        limit = threadpool_limits(limits=args.blas_threads, user_api="blas")
    with limit:
        result = benchmark(args.steps, args.history_steps, args.repeats,
                           not args.no_reference, default)
    result["blas_threads_option"] = args.blas_threads
    print(json.dumps(result))


if __name__ == "__main__":
    main()
