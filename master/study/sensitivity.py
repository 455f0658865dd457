"""Convergence and sensitivity studies of the report (``aefmu study --convergence``).

Each study varies one thing about the paper's wing and records, per value, the primary
flutter onset of the linearised analysis (:mod:`master.flutter`; the branch that becomes
the most unstable, with the first crossing as well where a weaker branch crosses first)
and, for some values, one LCO amplitude from a real coupled run of the FMUs (the tip
velocity amplitude at ``LCO_SPEED`` = 26 m/s, alpha = 4 deg, ``fixed`` root, about 13 %
above the onset, reached from a hold at 22 m/s, see :func:`lco`):

``structural_mesh``   elements along the root chord, on the paper's 30 x 30 lattice
``vlm_mesh``          lattice rings chordwise = spanwise, on the paper's 33-element mesh
``time_step``         aero step and structural substep (down to the paper's 3.3e-5 s)
``wake_length``       wake length in root chords
``spring_stiffness``  the ``springs`` root's stiffness, scaled (alpha = 4 deg, where the
                      in-plane condition matters; the paper does not give it)
``load_transfer``     where each panel's load acts, the conservative scheme against the
                      paper's interpolation, the spline's slope against nodal rotations
``study_resolution``  the reduced mesh the committed study runs on against the paper's
``deformed_modes``    the paper's mechanism: natural frequencies of the deformed state
                      against alpha for every theory and root condition (mechanism.json)

The flutter rows are at alpha = 0 (flat plate: the same for every theory and root
condition) except where said. Results go to ``<out>/convergence.json`` in the shape
:mod:`master.report` reads; each row is cached in ``<out>/convergence/rows/`` with its
inputs, so a re-run computes only what changed. The variant configurations are written as
TOML files beside them (``<out>/convergence/configs/``), readable by every command.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from master.errors import AefmuError
from master.experiments.folder import RunFolder
from master.flutter.sweep import DEFAULT_MODES
from master.files import read_json, write_json
from master.signals.cycles import RIPPLE_FRACTION

log = logging.getLogger(__name__)

LCO_ALPHA, LCO_START, LCO_SPEED, LCO_DWELL = 4.0, 22.0, 26.0, 2.0
#: the reduced mesh's LCO grows more slowly into its limit cycle (measured: still +1 % per
#: cycle after 2 s); its runs are cheap, so they hold longer
REDUCED_LCO_DWELL = 4.0
FLUTTER_SPEEDS = "12:32:1"
MODES = DEFAULT_MODES
#: the load-transfer variants: (label, pressure scheme, load point, slope source)
LOAD_TRANSFER = (
    ("conservative, over cells about the bound vortex (default)", "conservative", "cells",
     "spline"),
    ("conservative, point load at the bound vortex", "conservative", "bound_vortex", "spline"),
    ("conservative, point load at the panel centre", "conservative", "panel_centre", "spline"),
    ("conservative, point load at the collocation point", "conservative", "collocation",
     "spline"),
    ("interpolation of the pressure (the paper's)", "interpolate", "cells", "spline"),
    ("default, slope from the nodal rotations", "conservative", "cells", "rotations"),
)
SPRING_FACTORS = (0.01, 1.0, 100.0)
#: the convergence studies' baseline: the paper's mesh and lattice at the paper's steps (aero
#: and structure 5e-4 s, the default before 2.5e-4 s), at which they were run
PAPER_MESH = {"structure": {"n_chord_elements": 33, "max_substep": 5e-4},
              "aero": {"n_chord": 30, "n_span": 30, "dt": 5e-4}}
REDUCED_MESH = {"structure": {"n_chord_elements": 16, "max_substep": 5e-4},
                "aero": {"n_chord": 16, "n_span": 16, "dt": 5e-4}}


class SensitivityError(AefmuError, ValueError):
    """An unknown convergence study."""


@dataclass(frozen=True)
class Row:
    """One value of one study: a configuration (TOML overrides of the paper's wing), the
    linearised analysis's case, and whether to run the LCO ramp as well."""

    study: str
    value: str
    overrides: dict
    alpha_deg: float = 0.0
    bc: str = "fixed"
    theory: str = "corotational"
    transfer: tuple[str, str, str] = ("conservative", "cells", "spline")
    lco: bool = False
    lco_dwell: float = LCO_DWELL      # s per speed of the LCO run (cheap meshes: longer)

    @property
    def key(self) -> str:
        text = json.dumps([self.overrides, self.alpha_deg, self.bc, self.theory,
                           self.transfer], sort_keys=True)
        return f"{abs(hash_text(text)):016x}"


def hash_text(text: str) -> int:
    """A stable 64-bit hash of ``text`` (FNV-1a; Python's hash() is salted per process)."""
    h = 0xcbf29ce484222325
    for b in text.encode():
        h = ((h ^ b) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h


def _merge(*parts: dict) -> dict:
    out: dict = {}
    for part in parts:
        for section, values in part.items():
            out.setdefault(section, {}).update(values)
    return out


def studies() -> dict[str, list[Row]]:
    """Every study's rows, coarse to fine."""
    s: dict[str, list[Row]] = {}
    s["structural_mesh"] = [
        Row("structural_mesh", str(n), _merge(PAPER_MESH, {"structure": {"n_chord_elements": n}}),
            lco=n in (16, 33)) for n in (8, 12, 16, 24, 33, 40)]
    s["vlm_mesh"] = [
        Row("vlm_mesh", f"{n} x {n}", _merge(PAPER_MESH, {"aero": {"n_chord": n, "n_span": n}}),
            lco=n == 30) for n in (8, 12, 16, 20, 30, 40)]
    steps = ((1e-3, 5e-4), (5e-4, 5e-4), (5e-4, 1e-4), (5e-4, 3.3e-5), (2.5e-4, 2.5e-4))
    s["time_step"] = [
        Row("time_step", f"aero {dt:g} s, structure {sub:g} s",
            _merge(PAPER_MESH, {"aero": {"dt": dt}, "structure": {"max_substep": sub}}))
        for dt, sub in steps]
    # the first row is the baseline's steps (PAPER_MESH's): its LCO is the one of the
    # structural-mesh row at 33 elements (the same LCO inputs: one run, shared)
    s["time_step_lco"] = [
        Row("time_step_lco", f"aero {dt:g} s, structure {sub:g} s",
            _merge(PAPER_MESH, {"aero": {"dt": dt}, "structure": {"max_substep": sub}}),
            alpha_deg=LCO_ALPHA, lco=True)
        for dt, sub in ((5e-4, 5e-4), (5e-4, 1e-4), (2.5e-4, 2.5e-4))]
    s["wake_length"] = [
        Row("wake_length", f"{w:g} root chords", _merge(PAPER_MESH, {"aero": {"wake_chords": w}}))
        for w in (2.0, 4.0, 8.0)]
    s["spring_stiffness"] = [
        Row("spring_stiffness", f"{f:g} x (1e6 N/m, 1e3 N m/rad)",
            _merge(PAPER_MESH, {"structure": {"k_translation": 1e6 * f, "k_rotation": 1e3 * f}}),
            alpha_deg=4.0, bc="springs") for f in SPRING_FACTORS]
    s["load_transfer"] = [
        Row("load_transfer", label, PAPER_MESH, transfer=(scheme, point, slope))
        for label, scheme, point, slope in LOAD_TRANSFER]
    # at 4 deg the load transfer also sets the static deflection, and so the stiffening
    s["load_transfer"] += [
        Row("load_transfer", f"{label}, alpha = 4 deg", PAPER_MESH, alpha_deg=4.0,
            transfer=(scheme, point, slope))
        for label, scheme, point, slope in (LOAD_TRANSFER[0], LOAD_TRANSFER[4])]
    s["study_resolution"] = [
        Row("study_resolution", f"{name}, alpha = {a:g} deg", mesh, alpha_deg=a, lco=a == 4.0,
            lco_dwell=REDUCED_LCO_DWELL if mesh is REDUCED_MESH else LCO_DWELL)
        for a in (0.0, 4.0)
        for name, mesh in (("reduced: 16 elements, 16 x 16 lattice", REDUCED_MESH),
                           ("paper: 33 elements, 30 x 30 lattice", PAPER_MESH))]
    return s


# -- the pieces ----------------------------------------------------------------------------
def write_toml(overrides: dict, path: Path) -> Path:
    """The overrides {section: {name: number}} as a TOML file (every field else default)."""
    lines = ["# a variant of the paper's wing for the convergence studies (aefmu study "
             "--convergence)"]
    for section, values in overrides.items():
        lines += ["", f"[{section}]"] + [f"{k} = {v!r}" for k, v in sorted(values.items())]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def point_load_matrix(iface, lattice, elements, where: str):
    """(n_nodes, n_panels) sparse Δp → nodal pressure with each panel's force Δp·A
    concentrated at one point (``where``: bound_vortex, panel_centre, collocation) and
    shared among the nodes by the conservative scheme's shape functions (virtual work)."""
    import scipy.sparse

    from fmus.vlm_aero.transfer import locate_in_triangles, shape_function_triangles

    points = {"bound_vortex": lattice.force_points, "panel_centre": lattice.centroids,
              "collocation": lattice.collocation}[where]
    xy, tri, fold = shape_function_triangles(iface.struct_xy, np.asarray(elements, int),
                                             iface.outline)
    which, bary = locate_in_triangles(np.asarray(points, float), xy, tri)
    n_p = len(points)
    to_points = scipy.sparse.csr_matrix(
        ((bary * iface.panel_area[:, None]).reshape(-1),
         (tri[which].reshape(-1), np.repeat(np.arange(n_p), 3))), shape=(len(xy), n_p))
    return (scipy.sparse.diags(1.0 / iface.shape_area) @ (fold.T @ to_points)).tocsr()


def linearised(row: Row, config_path: Path, speeds: str = FLUTTER_SPEEDS) -> dict:
    """The row's linearised flutter analysis: primary and first crossings."""
    from master.config import load_config
    from master.flutter.sweep import FlutterAnalysis

    analysis = FlutterAnalysis(load_config(config_path), row.alpha_deg, row.bc, row.theory,
                               MODES)
    scheme, point, slope = row.transfer
    cores = analysis.cores
    if scheme == "interpolate":
        cores.iface.P = cores.iface.P_interpolate
    elif point != "cells":
        cores.iface.P = point_load_matrix(cores.iface, cores.vl.lattice, cores.mesh.elements,
                                          point)
    analysis.slope_source = slope
    result = analysis.run(speeds)
    details = result.details()
    primary = details["primary"] or {}
    return {"flutter_speed": primary.get("flutter_speed"),
            "flutter_frequency_hz": primary.get("flutter_frequency_hz"),
            "min_damping_ratio": primary.get("min_damping_ratio"),
            "first_crossing_speed": result.flutter_speed,
            "first_crossing_frequency_hz": result.flutter_frequency_hz,
            "weak_crossings": [c for c in details["crossings"]
                               if c["direction"] > 0 and c["branch"] != primary.get("branch")],
            "flutter_wall_seconds": round(result.wall_seconds, 2)}


def lco(row: Row, config_path: Path, folder: Path) -> dict:
    """The row's LCO: a two-speed ramp of the FMUs, LCO_START m/s (below the onset) then
    LCO_SPEED, each held up to LCO_DWELL s. The step in speed, which moves the static
    equilibrium, is the disturbance that starts the flutter motion: from the equilibrium
    at LCO_SPEED the ramp's 2 Pa pulse needs many seconds to grow into the LCO this close
    to the onset, and a pulse strong enough to shorten that (100 Pa) also leaves the
    undamped high-frequency modes ringing in the tip velocity (measured: 0.4 of the 16 Hz
    line at 48 and 94 Hz)."""
    from master.experiments.case import Case
    from master.config import load_config
    from master.coupling.engine import CouplingSettings
    from master.experiments.ramp import Progress, Ramp, RampOptions

    folder.mkdir(parents=True, exist_ok=True)
    options = RampOptions(speeds=(LCO_START, LCO_SPEED), dwell=row.lco_dwell)
    t0 = time.perf_counter()
    with open(folder / "progress.log", "a") as stream:
        ramp = Ramp(load_config(config_path), Case(LCO_ALPHA, "fixed", row.theory), options,
                    CouplingSettings(), folder,
                    progress=Progress(stream=stream, total_sim_s=2 * row.lco_dwell))
        summary = ramp.run()
    result = lco_result(folder, summary)
    result["lco_wall_seconds"] = round(time.perf_counter() - t0, 1)
    return result


def lco_result(folder: Path, summary: dict) -> dict:
    """The LCO numbers of a row from its ramp folder (the last speed point)."""
    point = summary["points"][-1]
    points = RunFolder(folder).points()
    detail = points[-1]
    harmonics = detail.get("tip_vz_harmonics")
    return {"lco_amplitude": point.get("tip_vz_amplitude"),
            "lco_fundamental": harmonics[0] if harmonics else None,
            "lco_frequency_hz": point.get("frequency_hz"),
            "lco_tip_uz_amplitude_over_h": point.get("tip_uz_amplitude_over_h"),
            "lco_state": detail.get("state"),
            "lco_simulated_seconds": summary.get("simulated_seconds")}


def refresh_table(out: Path) -> None:
    """Rewrite the LCO columns of ``out``/convergence.json from the rows' caches (after
    :func:`reanalyse`); nothing is computed, rows without a cache are left as they are."""
    path = Path(out) / "convergence.json"
    if not path.is_file():
        return
    conv = read_json(path)
    work = Path(out) / "convergence"
    for name, rows in studies().items():
        entries = {r.get("value"): r for r in conv.get(name, {}).get("rows", [])}
        for row in rows:
            cache_path = work / "rows" / f"{row.key}.json"
            entry = entries.get(row.value)
            if entry is None or not row.lco or not cache_path.is_file():
                continue
            part = read_json(cache_path).get("lco")
            if part is not None:
                entry.update(part["result"])
    write_json(path, conv)


def reanalyse(out: Path) -> int:
    """Recompute the LCO part of every cached row from its ramp folder's history with the
    current post-processing (:func:`master.experiments.ramp.reanalyse`); returns how many. Then
    :func:`refresh_table` puts the new numbers into convergence.json."""
    from master.experiments.ramp import reanalyse as reanalyse_ramp

    work = Path(out) / "convergence"
    n = 0
    for cache_path in sorted((work / "rows").glob("*.json")):
        cache = read_json(cache_path)
        folder = work / "lco" / (cache.get("lco") or {}).get("folder", cache_path.stem)
        if "lco" not in cache or not (folder / "history.npz").is_file():
            continue
        wall = cache["lco"]["result"].get("lco_wall_seconds")
        result = lco_result(folder, reanalyse_ramp(folder))
        result["lco_wall_seconds"] = wall
        cache["lco"]["result"] = result
        write_json(cache_path, cache)
        n += 1
    return n


def run_row(row: Row, work: Path, progress=sys.stderr) -> dict:
    """The row's results; each part (linearised, LCO) comes from the row's cache in
    ``work/rows`` when its inputs are the same."""
    cache_path = work / "rows" / f"{row.key}.json"
    cache = read_json(cache_path) if cache_path.is_file() else {}
    config_path = write_toml(row.overrides, work / "configs" / f"{row.key}.toml")
    wanted = {"flutter": {"overrides": row.overrides, "alpha_deg": row.alpha_deg,
                          "bc": row.bc, "theory": row.theory, "transfer": list(row.transfer),
                          "speeds": FLUTTER_SPEEDS, "modes": MODES}}
    if row.lco:
        wanted["lco"] = {"overrides": row.overrides, "theory": row.theory,
                         "case": [LCO_ALPHA, LCO_START, LCO_SPEED, LCO_DWELL]
                         if row.lco_dwell == LCO_DWELL else
                         [LCO_ALPHA, LCO_START, LCO_SPEED, row.lco_dwell],
                         "ripple_fraction": RIPPLE_FRACTION}
    result = {"value": row.value, "config": config_path.name}
    for part, inputs in wanted.items():
        if cache.get(part, {}).get("inputs") != inputs and part == "lco":
            shared = _shared_lco(work, inputs)      # the same LCO run made for another row
            if shared is not None:
                cache["lco"] = shared
                write_json(cache_path, cache)
        if cache.get(part, {}).get("inputs") == inputs:
            result.update(cache[part]["result"])
            continue
        print(f"convergence: {row.study} = {row.value}: {part} ...", file=progress, flush=True)
        try:
            got = (linearised(row, config_path) if part == "flutter"
                   else lco(row, config_path, work / "lco" / row.key))
        except Exception as err:   # an LCO run that fails is a result (cached: not retried)
            if part == "flutter":
                raise
            log.error("%s = %s: LCO run failed: %s", row.study, row.value, err)
            got = {"lco_amplitude": None, "lco_state": f"failed: {type(err).__name__}: "
                                                       f"{str(err)[:160]}"}
        cache[part] = {"inputs": inputs, "result": got}
        if part == "lco":
            cache[part]["folder"] = row.key
        write_json(cache_path, cache)
        result.update(got)
    print(f"convergence: {row.study} = {row.value}: flutter "
          f"{_f(result.get('flutter_speed'))} m/s {_f(result.get('flutter_frequency_hz'))} Hz"
          + (f", LCO {_f(result.get('lco_amplitude'))} m/s" if row.lco else ""),
          file=progress, flush=True)
    return result


def _shared_lco(work: Path, inputs: dict) -> dict | None:
    """A cached LCO part with exactly these inputs in any row's cache (the LCO run does not
    depend on the row's flutter case), or None."""
    for path in sorted((work / "rows").glob("*.json")):
        part = read_json(path).get("lco")
        if part and part.get("inputs") == inputs:
            return {"folder": path.stem} | part
    return None


def _f(x) -> str:
    return "-" if x is None else f"{x:.3f}"


NOTES = {
    "structural_mesh": "Linearised, alpha = 0, fixed; paper's 30 x 30 lattice. LCO: tip "
                       "velocity amplitude at 26 m/s, alpha = 4 deg, fixed.",
    "vlm_mesh": "Linearised, alpha = 0, fixed; paper's 33-element mesh. LCO as above.",
    "time_step": "Linearised, alpha = 0, fixed, paper's meshes: the aero step and the largest "
                 "structural substep (the analysis uses the FMUs' Newmark substepping).",
    "time_step_lco": "LCO at 26 m/s, alpha = 4 deg, fixed, paper's meshes; flutter: the "
                     "linearised onset at alpha = 4 deg.",
    "wake_length": "Linearised, alpha = 0, fixed, paper's meshes.",
    "spring_stiffness": "Linearised, alpha = 4 deg, springs root (at alpha = 0 the in-plane "
                        "springs cannot act), paper's meshes.",
    "load_transfer": "Linearised, fixed, paper's meshes, alpha = 0 unless said. Point loads are shared "
                     "among the nodes by the conservative scheme's shape functions; the "
                     "rotation slope interpolates -theta_y with the spline.",
    "study_resolution": "The companion study (reduced_mesh/) runs on the reduced mesh; this "
                        "is what that costs against the paper's mesh. Linearised primary "
                        "onset; LCO at 26 m/s, alpha = 4 deg, fixed.",
}


MECHANISM_SPEED = 22.0
MECHANISM_ALPHAS = (0.0, 1.0, 2.0, 3.0, 4.0)


def deformed_modes(out: Path, progress=sys.stderr) -> list[dict]:
    """The paper's mechanism: the natural frequencies of the deformed state at the static
    aeroelastic equilibrium (U = MECHANISM_SPEED, near the onset) against alpha, for every
    theory and root condition, on the paper's meshes; into ``out``/mechanism.json."""
    from master.config import ROOT_BCS, THEORIES, load_config
    from master.flutter.sweep import deformed_frequencies

    path = Path(out) / "mechanism.json"
    config = load_config(None)
    rows = []
    for theory in THEORIES:
        for bc in ROOT_BCS:
            print(f"convergence: deformed-state modes, {theory}, {bc} ...", file=progress,
                  flush=True)
            for r in deformed_frequencies(config, MECHANISM_ALPHAS, MECHANISM_SPEED, bc,
                                          theory, n=6):
                rows.append({"theory": theory, "bc": bc} | r)
    data = {"U": MECHANISM_SPEED, "rows": rows}
    write_json(path, data)
    return rows


def run(out: Path, names=None, progress=sys.stderr) -> dict:
    """Run the studies ``names`` (all when empty) into ``out``/convergence.json, keeping
    the rows of other studies already there; returns the whole convergence dict."""
    table = studies()
    names = list(names or [*table, "deformed_modes"])
    unknown = [n for n in names if n not in table and n != "deformed_modes"]
    if unknown:
        raise SensitivityError(f"--convergence {', '.join(unknown)}: no such study; valid "
                               f"names: {', '.join(table)}")
    out = Path(out)
    work = out / "convergence"
    path = out / "convergence.json"
    conv = read_json(path) if path.is_file() else {}
    for name in names:
        if name == "deformed_modes":
            deformed_modes(out, progress)
            continue
        rows = []
        for row in table[name]:
            try:
                rows.append(run_row(row, work, progress))
            except Exception as err:   # one failed variant is a row of the table, not a stop
                log.exception("%s = %s failed", name, row.value)
                rows.append({"value": row.value, "error": f"{type(err).__name__}: {err}"})
        conv[name] = {"parameter": PARAMETERS[name], "rows": rows, "note": NOTES[name]}
        write_json(path, conv)
    return conv


PARAMETERS = {
    "structural_mesh": "elements along the root chord",
    "vlm_mesh": "lattice rings (chordwise x spanwise)",
    "time_step": "time steps",
    "time_step_lco": "time steps",
    "wake_length": "wake length",
    "spring_stiffness": "spring stiffness (translation, rotation)",
    "load_transfer": "load transfer",
    "study_resolution": "resolution",
}
