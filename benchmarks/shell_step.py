"""Shell core performance at the default delta-wing mesh; prints one JSON object.

    python benchmarks/shell_step.py [--steps 400] [--dt 5e-4] [--n-chord 33]
                                    [--theory corotational] [--pieces-only]
                                    [--rho-infinity R | --amplitude-decay G]
                                    [--cases small,large,repeated]

Measures milliseconds per Newmark step and Newton iterations per step for a free vibration
in the first mode at tip amplitude 0.1 h (small) and 10 h (large, the LCO regime), and the
pieces a step is made of: one residual (internal + pressure forces), one solve with the
factored iteration matrix, one tangent assembly and one factorization.

``repeated``: the co-simulation pattern, each step attempted again from the same start
state with a pressure converging to a fixed point (changes of 1 % of p, then tenfold
smaller), about a static preload, tip near 17 h; milliseconds per repeated attempt, Newton
iterations and refactorizations, cold and warm-started from the previous attempt, at the
default Newton tolerance 1e-6; ``repeated_tol_1e-08`` the same at the tolerance the
coupling master asks of the shell FMU (1e-8).

``pieces``: ``solve_ms`` and ``factorization_ms`` in double precision,
``solve_single_ms`` and ``factorization_single_ms`` with the single-precision factor the
time steps of the nonlinear theories use (``factorize(K, single=True)``).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from fmus.shell_structure import delta_wing_model
from fmus.shell_structure.linear_solve import factorize
from fmus.shell_structure.rotations import rotation_matrix
from machine import machine_info   # benchmarks/machine.py, this script's folder


def _best_ms(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def run_case(model, mesh, amplitude: float, steps: int, dt: float) -> dict:
    tip = mesh.node_sets["tip"][0]
    f_hz, shapes = model.modes(1)
    shape = shapes[0] / shapes[0][tip, 2]
    state = model.initial_state(v0=amplitude * 2 * np.pi * f_hz[0] * shape)
    pressure = np.zeros(model.n_nodes)
    state, _ = model.step(state, pressure, dt)            # first factorization
    iterations, refactorizations, peak = [], 0, 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        state, info = model.step(state, pressure, dt)
        iterations.append(info.newton_iterations)
        refactorizations += info.refactorizations
        peak = max(peak, abs(state.u[tip, 2]))
    seconds = time.perf_counter() - t0
    return {"tip_amplitude_over_h": amplitude / model.thickness,
            "peak_tip_uz_over_h": peak / model.thickness,
            "steps": steps, "seconds": seconds, "ms_per_step": 1e3 * seconds / steps,
            "newton_iterations_per_step": float(np.mean(iterations)),
            "max_newton_iterations": int(np.max(iterations)),
            "refactorizations": refactorizations}


def preloaded_vibration(model, mesh, dt: float):
    """(state, p): a large-amplitude vibration about the static deflection under a
    lift-like pressure p (15 Pa mean, highest at the leading edge), 40 steps in."""
    tip = mesh.node_sets["tip"][0]
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    p = 15.0 * (1.5 - (x - y) / 0.381)                       # Pa
    preload = model.static(pressure=p, steps=10)
    f_hz, shapes = model.modes(1, u=preload, pressure=p)
    shape = shapes[0] / shapes[0][tip, 2]
    state = model.initial_state(u0=preload,
                                v0=6.0 * model.thickness * 2 * np.pi * f_hz[0] * shape)
    for _ in range(40):
        state, _ = model.step(state, p, dt)
    return state, p


def run_repeated(model, mesh, dt: float, start, tol: float = 1e-6, start_states: int = 10,
                 repeats: int = 4) -> dict:
    """Repeated attempts of a step at Newton tolerance tol, cold (as a fresh call) and warm
    (``guess`` = the previous attempt), from start states along the vibration ``start``
    (:func:`preloaded_vibration`)."""
    tip = mesh.node_sets["tip"][0]
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    change = np.cos(3 * x / 0.381) * np.sin(2 + 4 * y / 0.381)  # shape of p_k - p
    state, p = start
    pressures = [p * (1.0 + 1e-2 * 10.0 ** -k * change) for k in range(repeats + 1)]
    stats = {mode: {"wall_s": 0.0, "cpu_s": 0.0, "iterations": [], "refactorizations": 0}
             for mode in ("cold", "warm")}
    first_ms, tips = [], []
    for _ in range(start_states):
        for mode, record in stats.items():
            t0 = time.perf_counter()
            attempt, _ = model.step(state, pressures[0], dt, tol=tol)
            first_ms.append(1e3 * (time.perf_counter() - t0))
            for pk in pressures[1:]:
                guess = attempt if mode == "warm" else None
                t0, c0 = time.perf_counter(), time.process_time()
                attempt, info = model.step(state, pk, dt, tol=tol, guess=guess)
                record["wall_s"] += time.perf_counter() - t0
                record["cpu_s"] += time.process_time() - c0
                record["iterations"].append(info.newton_iterations)
                record["refactorizations"] += info.refactorizations
        state = attempt                                       # the accepted attempt
        tips.append(abs(state.u[tip, 2]) / model.thickness)
    n = start_states * repeats
    result = {"newton_tol": tol, "start_states": start_states, "repeats_per_step": repeats,
              "tip_uz_over_h": [float(min(tips)), float(max(tips))],
              "first_attempt_ms": float(np.mean(first_ms))}
    for mode, record in stats.items():
        result[mode] = {"ms_per_repeated_step": 1e3 * record["wall_s"] / n,
                        "cpu_ms_per_repeated_step": 1e3 * record["cpu_s"] / n,
                        "newton_iterations_per_step": float(np.mean(record["iterations"])),
                        "refactorizations_per_step": record["refactorizations"] / n}
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--dt", type=float, default=5e-4)
    parser.add_argument("--n-chord", type=int, default=33)
    parser.add_argument("--theory", default="corotational",
                        choices=("corotational", "von_karman", "linear"))
    parser.add_argument("--pieces-only", action="store_true",
                        help="only the pieces (residual, solve, tangent, factorization)")
    integrator = parser.add_mutually_exclusive_group()
    integrator.add_argument("--rho-infinity", type=float, default=1.0,
                            help="the generalized alpha's spectral radius (default 1)")
    integrator.add_argument("--amplitude-decay", type=float, default=0.0,
                            help="Newmark's amplitude decay factor (default 0)")
    parser.add_argument("--cases", default="small,large,repeated",
                        help="which of the cases small, large, repeated to run")
    args = parser.parse_args()
    cases = set(args.cases.split(","))

    t0 = time.perf_counter()
    mesh, model = delta_wing_model(n_chord_elements=args.n_chord, theory=args.theory,
                                   rho_infinity=args.rho_infinity,
                                   amplitude_decay=args.amplitude_decay)
    setup_s = time.perf_counter() - t0

    u = np.zeros((model.n_nodes, 6))
    u[:, 2] = 0.02 * (mesh.nodes[:, 1] / 0.381) ** 2
    R = rotation_matrix(u[:, 3:]) if model.theory == "corotational" else None
    p = np.full(model.n_nodes, 50.0)
    K = model.tangent_matrix(u, None, p, mass_coef=4 / args.dt**2)
    lu = factorize(K)
    lu_single = factorize(K, single=True)
    rhs = np.ones(K.shape[0])
    pieces = {
        "residual_ms": _best_ms(lambda: (model.internal_forces(u, None, R=R),
                                         model.pressure_forces(u, p)), 50),
        "internal_forces_ms": _best_ms(lambda: model.internal_forces(u, None, R=R), 50),
        "pressure_forces_ms": _best_ms(lambda: model.pressure_forces(u, p), 50),
        "solve_ms": _best_ms(lambda: lu.solve(rhs), 50),
        "tangent_assembly_ms": _best_ms(
            lambda: model.tangent_matrix(u, None, p, mass_coef=4 / args.dt**2), 10),
        "factorization_ms": _best_ms(lambda: factorize(K), 5),
        "solve_single_ms": _best_ms(lambda: lu_single.solve(rhs), 50),
        "factorization_single_ms": _best_ms(lambda: factorize(K, single=True), 5),
    }
    report = {
        "benchmark": "shell_step",
        "machine": machine_info(),
        "sizes": {"n_nodes": model.n_nodes, "n_elements": len(model.elements),
                  "n_free_dofs": model.assembler.n_free, "factor_nnz": int(lu.L.nnz + lu.U.nnz)},
        "theory": model.theory, "dt_s": args.dt, "setup_s": setup_s,
        "integrator": {"rho_infinity": args.rho_infinity,
                       "amplitude_decay": args.amplitude_decay}, "pieces": pieces}
    if not args.pieces_only:
        report["cases"] = {name: run_case(model, mesh, amplitude, args.steps, args.dt)
                           for name, amplitude in (("small", 0.1 * model.thickness),
                                                   ("large", 10.0 * model.thickness))
                           if name in cases}
        if "repeated" in cases:
            start = preloaded_vibration(model, mesh, args.dt)
            report["repeated"] = run_repeated(model, mesh, args.dt, start)
            report["repeated_tol_1e-08"] = run_repeated(model, mesh, args.dt, start,
                                                        tol=1e-8)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
