"""``aefmu flutter``: the linearised flutter analysis (:mod:`master.flutter`) from the command
line, its text report, and its output folder (flutter.json, the damping and frequency
against U, the root locus).

``--json`` prints the contract's summary (:meth:`FlutterResult.summary`) as one JSON object on
stdout; ``--out`` also writes it, with every crossing and the primary instability, to
flutter.json, and draws the two plots. The options' values are checked as they are parsed
(:mod:`master.inputs`); their defaults are the analysis's (:data:`DEFAULT_SPEEDS`,
:data:`DEFAULT_MODES`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from master import inputs as arguments
from master.cli import arguments as cli_arguments
from master.config import ROOT_BCS, THEORIES, load_config
from master.errors import ConfigError
from master.files import write_json
from master.flutter.sweep import DEFAULT_MODES, DEFAULT_SPEEDS, FlutterResult, flutter


def add_parser(subparsers, parents=()) -> argparse.ArgumentParser:
    """Register ``aefmu flutter`` on an argparse subparsers object."""
    p = subparsers.add_parser("flutter", parents=list(parents),
                              help="linearised flutter about the static aeroelastic "
                                   "equilibrium")
    p.add_argument("--alpha", type=arguments.alpha, default=None,
                   help="root angle of attack, deg (default 0)")
    p.add_argument("--bc", choices=ROOT_BCS, default=None, help="root boundary condition")
    p.add_argument("--theory", choices=THEORIES, default=None, help="structural theory")
    p.add_argument("--speeds", type=arguments.speeds, default=None,
                   help=f"speeds, m/s: LIST or A:B:S (default {DEFAULT_SPEEDS})")
    p.add_argument("--modes", type=arguments.positive_int, default=DEFAULT_MODES,
                   help=f"deformed-state modes kept (default {DEFAULT_MODES})")
    p.add_argument("--config", type=Path, default=None,
                   help="wing configuration TOML (default: the paper's wing)")
    cli_arguments.add_integrator(p)
    p.add_argument("--dt-study", action="store_true",
                   help="also run the analysis at 1/2 and 1/4 of the configured aero step "
                        "and structural substep (refined together) and at the paper's "
                        "steps, and extrapolate the onset (Richardson, with the observed "
                        "order); --json gains dt_extrapolated")
    p.add_argument("--out", type=Path, default=None,
                   help="directory for flutter.json and the plots")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run ``aefmu flutter`` from parsed arguments; returns the exit status."""
    if args.out is not None and Path(args.out).exists() and not Path(args.out).is_dir():
        raise ConfigError(f"--out {args.out}: exists and is not a folder")
    config = cli_arguments.with_integrator(load_config(getattr(args, "config", None)), args)
    alpha = 0.0 if args.alpha is None else args.alpha
    speeds = DEFAULT_SPEEDS if args.speeds is None else args.speeds
    if args.dt_study:
        from master.flutter.dt_study import check_steps
        from master.inputs import check_speeds
        check_steps(config, check_speeds(speeds))      # refused before anything runs
    result = flutter(config, alpha, args.bc, args.theory, speeds, args.modes)
    summary = summary_json(result)
    if args.dt_study:
        from master.flutter.dt_study import dt_study
        summary["dt_extrapolated"] = dt_study(
            config, alpha, args.bc, args.theory, speeds, args.modes,
            progress=lambda text: print(text, file=sys.stderr, flush=True), base=result)
    written = []
    if args.out is not None:
        written = write_outputs(result, Path(args.out), summary.get("dt_extrapolated"))
    if args.json:
        print(json.dumps(summary))
        for path in written:
            print(f"wrote {path}", file=sys.stderr)
        return 0
    print(report_text(result))
    if args.dt_study:
        print(dt_study_text(summary["dt_extrapolated"]))
    for path in written:
        print(f"wrote {path}")
    return 0


def summary_json(result: FlutterResult) -> dict:
    """The ``--json`` object: exactly the contract's keys."""
    return result.summary()


def report_text(result: FlutterResult) -> str:
    """The text report: the flutter speed and the coalescing modes, the primary instability
    where it is another branch, every crossing, and the least stable branch per speed."""
    lines = [f"linearised flutter: alpha = {result.alpha_deg:g} deg, root '{result.bc}', "
             f"{result.theory}, {result.n_modes} deformed-state modes"]
    if result.flutter_speed is None:
        lines.append(f"no flutter between {result.points[0].U:g} and "
                     f"{result.points[-1].U:g} m/s")
    else:
        lines.append(f"flutter speed {result.flutter_speed:.3f} m/s, frequency "
                     f"{result.flutter_frequency_hz:.2f} Hz (branch "
                     f"{result.flutter_branch + 1})")
        for m in result.coalescing_modes:
            lines.append(f"  mode {m['mode']:2d} ({m['frequency_hz']:.2f} Hz, {m['shape']}): "
                         f"{100 * m['participation']:.1f} %")
    if result.primary is not None and result.primary["branch"] != result.flutter_branch + 1:
        q = result.primary
        lines.append(f"primary instability (lowest damping ratio over the grid, "
                     f"{q['min_damping_ratio']:+.4f}): {q['flutter_speed']:.3f} m/s, "
                     f"{q['flutter_frequency_hz']:.2f} Hz (branch {q['branch']})")
    for c in result.crossings:
        word = "unstable" if c["direction"] > 0 else "stable again"
        lines.append(f"  branch {c['branch']:2d} {word} at {c['U']:.2f} m/s, "
                     f"{c['frequency_hz']:.2f} Hz (interpolated)")
    lines.append(f"{'U (m/s)':>8}  least stable: {'f (Hz)':>8} {'zeta':>9}")
    for p in result.points:
        k = int(np.argmax(p.growth))
        lines.append(f"{p.U:8.3f}  {'':13} {p.frequencies_hz[k]:8.2f} "
                     f"{p.damping_ratios[k]:+9.5f}")
    lines.append(f"{result.seconds_per_point:.2f} s per speed point")
    return "\n".join(lines)


def dt_study_text(study: dict) -> str:
    """The time-step study as a table and its extrapolation."""
    lines = ["time-step study (aero step and structural substep refined together):",
             f"{'aero dt (s)':>12} {'structure dt (s)':>17} {'onset (m/s)':>12} "
             f"{'f (Hz)':>8}"]
    rows = study["steps"] + [study["paper_steps"]]
    for k, s in enumerate(rows):
        onset = "none" if s["flutter_speed"] is None else f"{s['flutter_speed']:.4f}"
        freq = "" if s["frequency_hz"] is None else f"{s['frequency_hz']:.3f}"
        note = "  (the paper's steps)" if k == len(rows) - 1 else ""
        lines.append(f"{s['aero_dt']:12.4g} {s['structure_dt']:17.4g} {onset:>12} "
                     f"{freq:>8}{note}")
    if study.get("flutter_speed") is not None:
        lines.append(f"extrapolated onset {study['flutter_speed']:.4f} m/s (observed order "
                     f"{study['order']:.3g}, error estimate {study['error_estimate']:.2g} "
                     f"m/s)" + (f", frequency {study['frequency_hz']:.3f} Hz"
                                if study.get("frequency_hz") is not None else ""))
    else:
        lines.append(f"no extrapolated onset: {study.get('reason')}")
    return "\n".join(lines)


def write_outputs(result: FlutterResult, out: Path, dt_extrapolated: dict | None = None
                  ) -> list[Path]:
    """flutter.json (the summary, every crossing and the primary instability, the time-step
    study where one ran) and the plots (damping and frequency vs U, root locus) in
    ``out``; their paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "flutter.json"]
    extra = {} if dt_extrapolated is None else {"dt_extrapolated": dt_extrapolated}
    write_json(paths[0], summary_json(result) | result.details() | extra)
    paths.append(plot_damping_frequency(result, out / "damping_frequency.png"))
    paths.append(plot_root_locus(result, out / "root_locus.png"))
    return paths


def _figure(height_in: float):
    """A 7-inch-wide figure on an Agg canvas of its own (no pyplot, no backend switch)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, height_in))
    FigureCanvasAgg(fig)
    return fig


def _title(result: FlutterResult) -> str:
    return (f"alpha = {result.alpha_deg:g} deg, {result.bc}, {result.theory}, "
            f"{result.n_modes} modes")


def _frequency_limit(freq: np.ndarray) -> float:
    """The frequency axis's top: above the aeroelastically relevant (lowest six) branches."""
    low = freq[:, :min(6, freq.shape[1])]
    return 1.15 * np.nanmax(low)


def plot_damping_frequency(result: FlutterResult, path: Path) -> Path:
    """Every branch's damping ratio and frequency against U (the flutter speed dashed)."""
    U = np.array([p.U for p in result.points])
    zeta = np.array([p.damping_ratios for p in result.points])
    freq = np.array([p.frequencies_hz for p in result.points])
    fig = _figure(7)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for k in range(zeta.shape[1]):
        ax1.plot(U, zeta[:, k], ".-", lw=1)
        ax2.plot(U, freq[:, k], ".-", lw=1)
    ax1.axhline(0.0, color="k", lw=0.5)
    if result.flutter_speed is not None:
        for ax in (ax1, ax2):
            ax.axvline(result.flutter_speed, color="r", lw=0.8, ls="--")
    ax1.set_ylabel("damping ratio")
    ax1.set_ylim(max(zeta.min(), -0.5), min(zeta.max(), 0.5) + 0.01)
    ax2.set_ylim(0.0, _frequency_limit(freq))
    ax2.set_ylabel("frequency (Hz)")
    ax2.set_xlabel("U (m/s)")
    ax1.set_title(_title(result))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def plot_root_locus(result: FlutterResult, path: Path) -> Path:
    """Every branch's growth rate against its frequency, coloured by U."""
    U = np.array([p.U for p in result.points])
    freq = np.array([p.frequencies_hz for p in result.points])
    growth = np.array([p.growth for p in result.points])
    fig = _figure(5)
    ax = fig.subplots()
    for k in range(growth.shape[1]):
        sc = ax.scatter(growth[:, k], freq[:, k], c=U, s=10, cmap="viridis")
        ax.plot(growth[:, k], freq[:, k], lw=0.5, color="0.6")
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set_ylim(0.0, _frequency_limit(freq))
    fig.colorbar(sc, ax=ax, label="U (m/s)")
    ax.set_xlabel("growth rate Re(s) (1/s)")
    ax.set_ylabel("frequency Im(s)/2pi (Hz)")
    ax.set_title("root locus, " + _title(result))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path
