"""The speed-ramp experiment (``aefmu ramp``): the procedure of the paper's Figs. 18–20.

The wing starts at the first speed in its static aeroelastic equilibrium at α. Each speed
is held until the response is steady, then the speed changes to the next one:

* the change takes ``transition_s`` (default 10 ms) along a cycloidal profile, whose rate
  and acceleration vanish at both ends (0: a step). At α ≠ 0 the static load follows
  the speed, and a step of it excites the plate's modes near 300 Hz as well; without
  structural or numerical damping (the paper's β = 0; the average-acceleration rule,
  ρ∞ = 1) they ring on through the
  rest of the ramp, which the coupling pays for with three subiterations a step instead
  of one. Ten milliseconds is short against the flutter period (~65 ms: the low modes
  see nearly the step, 98 % of its residual amplitude at 15 Hz) and long against these
  modes' periods (~3 ms: at most 2 % of it at 260–360 Hz);
* when the speed has been reached a small disturbance is applied — a uniform pressure
  pulse of ``disturbance_pa`` (default 2 Pa) with a half-sine shape over
  ``disturbance_s`` (default 10 ms) on the structure — so that the damping can be fitted
  at every speed, below flutter as well as above; the hold's record is analysed from
  the end of the pulse, and its ``min_dwell`` and ``dwell`` count from the start of the
  change;
* the hold ends when the tip velocity has **decayed** below ``decay_floor_vz`` (default
  5 mm/s; the pulse's response starts at a few cm/s, an LCO of this wing has tenths of
  m/s), or is **damped**: every mode fitted on the tip deflection has a damping ratio of
  at least ``damped_zeta`` (default 0.005), over the whole hold and over its second half,
  and the tip velocity's amplitude falls (:func:`master.signals.postprocess.damped_response`;
  None switches this off; not for a hold that starts in the LCO of the speed before,
  whose amplitude falls toward a smaller limit cycle as a damped response's falls toward
  rest, seen over a few cycles: it ends as decayed, LCO or at the dwell), or has settled
  into an **LCO** whose amplitude changes by less than ``lco_change`` (default 0.5 %) per
  cycle over the last ``lco_cycles`` (default 8) cycles with a tip velocity amplitude of
  at least ``lco_floor_vz`` (default 5 cm/s), or after ``dwell`` seconds (default 2 s);
  near the onset, where the flutter mode's damping is below 0.005 and the response stays
  small, the hold runs to ``dwell``; no verdict is taken before ``min_dwell`` (default
  0.3 s), and then one every
  ``check_interval`` (default 0.02 s, about a third of a cycle: a verdict costs 5–30 ms
  of post-processing, against 1–2 s of wall time for 0.02 s simulated on the paper's
  mesh);
* with ``down`` the speeds are run again from the highest back to the lowest (the
  ``down`` branch), to find LCO hysteresis as wind-tunnel tests do. The down branch ends
  at the first speed where its motion has decayed (or is damped): from there on the wing
  starts every lower speed at rest, as the way up did, so no hysteresis is left to find.

At each speed the summary point has the mean tip deflection, the LCO amplitudes of tip
velocity and deflection (over h), the dominant out-of-plane and in-plane frequencies, and
the damping ratio and frequency of the dominant mode fitted on the transient by the
matrix pencil method. The flutter onset is found where the fitted damping crosses zero
and from the growth of the LCO amplitude (A² linear in U − U_f above a Hopf point).

After each speed the FMU states and the master's history are checkpointed, so that
``aefmu ramp --resume DIR`` continues an interrupted run and gives the same numbers.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from master import signals as pp
from master.experiments.case import NEWTON_TOL_FACTOR, Case, OpenCase, open_case
from master.config import Config
from master.coupling.engine import Coupling, CoupledRun, CouplingSettings, reference_scales
from master.errors import AefmuError, ConfigError
from master.inputs import check_speeds, parse_speeds  # noqa: F401 (parse_speeds re-exported)
from master.experiments.folder import (History, load_checkpoint, save_checkpoint, write_history,
                       write_json)

log = logging.getLogger(__name__)

BRANCHES = ("up", "down")
#: the states of a hold whose motion has died out
AT_REST = ("decayed", "damped")
#: simulated seconds between two progress lines of a hold (and one at its end)
PROGRESS_INTERVAL = 0.1


@dataclass(frozen=True)
class RampOptions:
    """The experiment's schedule and its steady-state rules (see the module docstring)."""

    speeds: tuple[float, ...] = (20.0, 24.0, 28.0)
    down: bool = False
    dwell: float = 2.0
    min_dwell: float = 0.3
    decay_floor_vz: float = 5e-3
    lco_floor_vz: float = 5e-2
    lco_change: float = 0.005
    lco_cycles: int = 8
    damped_zeta: float | None = 0.005
    disturbance_pa: float = 2.0
    disturbance_s: float = 0.01
    check_interval: float = 0.02
    transition_s: float = 0.01
    vtu: bool = False
    vtu_interval: float = 0.01

    def __post_init__(self) -> None:
        object.__setattr__(self, "speeds", check_speeds(self.speeds))
        for name in ("dwell", "min_dwell", "decay_floor_vz", "lco_floor_vz", "lco_change", "disturbance_s",
                     "check_interval", "vtu_interval"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} = {value!r}: must be a finite number > 0")
        if not (isinstance(self.lco_cycles, int) and self.lco_cycles >= 2):
            raise ConfigError(f"lco_cycles = {self.lco_cycles!r}: must be an integer >= 2")
        if self.damped_zeta is not None and not (
                isinstance(self.damped_zeta, (int, float)) and 0.0 < self.damped_zeta < 0.2):
            raise ConfigError(f"damped_zeta = {self.damped_zeta!r}: must lie in (0, 0.2), or "
                              f"be None (off)")
        if self.min_dwell > self.dwell:
            raise ConfigError(f"min_dwell = {self.min_dwell} s must not exceed dwell = "
                              f"{self.dwell} s")
        if not (isinstance(self.transition_s, (int, float)) and math.isfinite(self.transition_s)
                and 0.0 <= self.transition_s < self.min_dwell):
            raise ConfigError(f"transition_s = {self.transition_s!r}: must be a number in "
                              f"[0, min_dwell = {self.min_dwell} s)")
        if not (math.isfinite(self.disturbance_pa) and self.disturbance_pa >= 0):
            raise ConfigError(f"disturbance_pa = {self.disturbance_pa!r}: must be >= 0")

    def schedule(self) -> list[tuple[float, str]]:
        up = [(u, "up") for u in self.speeds]
        down = [(u, "down") for u in reversed(self.speeds[:-1])] if self.down else []
        return up + down


def _speed_change(t0: float, U_from: float | None, U_to: float, duration: float):
    """U∞(t) of a hold starting at ``t0``: from ``U_from`` to ``U_to`` over ``duration``
    along the cycloidal profile s(τ) = τ − sin(2πτ)/(2π), whose rate and acceleration
    vanish at both ends, then ``U_to``; a step where ``duration`` is 0 or there is no
    speed before."""
    if U_from is None or duration <= 0.0 or U_from == U_to:
        return lambda t: U_to

    def speed(t: float) -> float:
        tau = (t - t0) / duration
        if tau >= 1.0:
            return U_to
        tau = max(tau, 0.0)
        return U_from + (U_to - U_from) * (tau - math.sin(2 * math.pi * tau) / (2 * math.pi))
    return speed


def _pulse(t0: float, amplitude: float, duration: float):
    """Half-sine pressure pulse of ``amplitude`` Pa over [t0, t0 + duration]."""
    def load(t: float) -> float:
        s = (t - t0) / duration
        return amplitude * math.sin(math.pi * s) if 0.0 < s < 1.0 else 0.0
    return load


class Progress:
    """One line per check on stderr: time, speed, subiterations per step, wall, ETA."""

    def __init__(self, stream=None, total_sim_s: float | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.total = total_sim_s
        self.t_wall0 = time.perf_counter()

    def report(self, t_sim: float, U: float, branch: str, subit: float, done_sim: float,
               note: str = "") -> None:
        wall = time.perf_counter() - self.t_wall0
        eta = ""
        if self.total and done_sim > 0:
            eta = f", at most {max(0.0, (self.total - done_sim) * wall / done_sim):.0f} s left"
        print(f"t = {t_sim:7.3f} s  U = {U:6.2f} m/s ({branch})  {subit:4.2f} subit/step  "
              f"wall {wall:6.0f} s{eta}{(' ' + note) if note else ''}",
              file=self.stream, flush=True)


def summarize_point(t: np.ndarray, tips: dict, U: float, branch: str, thickness: float,
                    t_start: float, options: RampOptions, iterations: np.ndarray,
                    rejections: np.ndarray, from_lco: bool = False,
                    transition: float = 0.0) -> dict:
    """The summary of one speed hold (the keys of an ``aefmu ramp --json`` point, plus
    ``state``, ``steady_reason``, ``inplane_component``, ``tip_vz_harmonics``,
    ``damping_from``, ``damping_amplitude``, ``landau_saturation``, ``t_start``,
    ``transition_s`` and ``t_end``).

    The samples after the speed change (``transition`` s from ``t_start``) and the
    disturbance pulse that follows it are resampled onto the base step first: rejected
    steps leave a record with halved steps in places. ``from_lco``: the hold started in
    the LCO of the speed before (the previous point's state), so it is not called damped
    (see the module docstring).
    """
    point = {"U": U, "branch": branch, "state": "transient", "steady_reason": "too short",
             "mean_tip_uz": None, "tip_vz_amplitude": None, "tip_uz_amplitude_over_h": None,
             "frequency_hz": None, "inplane_frequency_hz": None, "inplane_component": None,
             "tip_vz_harmonics": None, "damping_ratio": None, "damping_from": None,
             "damping_amplitude": None, "landau_saturation": None,
             "subiterations_mean": float(np.mean(iterations)) if len(iterations) else None,
             "rejected_steps": int(np.sum(rejections)), "t_start": t_start,
             "transition_s": transition, "t_end": float(t[-1]) if len(t) else t_start}
    after = t >= t_start + transition + options.disturbance_s - 1e-12
    if after.sum() < 32:
        return point
    ta = t[after]
    channels = {}
    for name in ("tip_uz", "tip_vz", "tip_ux", "tip_uy"):
        ta_u, channels[name] = pp.resample_uniform(ta, tips[name][after])
    try:
        numbers = pp.speed_point(ta_u, channels["tip_uz"], channels["tip_vz"],
                                 channels["tip_ux"], channels["tip_uy"], thickness,
                                 vz_floor=options.decay_floor_vz,
                                 lco_change=options.lco_change,
                                 min_cycles=options.lco_cycles)
    except pp.PostprocessError as err:
        point["steady_reason"] = str(err)
        return point
    point["state"] = numbers.pop("verdict")
    point.update(numbers)
    if point["state"] == "transient" and not from_lco:
        damped = _damped(ta_u, channels["tip_uz"], channels["tip_vz"], options)
        if damped is not None and damped.damped:
            point["state"], point["steady_reason"] = "damped", damped.reason
    if point["state"] == "decayed" and (point["damping_ratio"] or 0.0) < 0.0:
        point["state"] = "transient"            # below the floor, but growing
        point["steady_reason"] += "; but the fitted mode grows"
    amplitude = point.get("tip_vz_amplitude")
    if point["state"] == "lco" and (amplitude is None or amplitude < options.lco_floor_vz):
        point["state"] = "transient"            # near-neutral and small: not an LCO
        point["steady_reason"] += (f"; but the amplitude is below the LCO floor "
                                   f"{options.lco_floor_vz:g} m/s")
        point["tip_vz_amplitude"] = point["tip_uz_amplitude_over_h"] = None
        point["tip_vz_harmonics"] = None
    return point


def _starts_in_lco(points: list[dict]) -> bool:
    """Whether the next hold starts in a limit cycle: the last hold's state."""
    return bool(points) and points[-1]["state"] == "lco"


def _damped(t: np.ndarray, uz: np.ndarray, vz: np.ndarray,
            options: RampOptions) -> pp.DampedResponse | None:
    """:func:`master.signals.postprocess.damped_response` of a hold's uniformly resampled tip
    records after the pulse; None where the rule is off or the record too short."""
    if options.damped_zeta is None:
        return None
    return _safe(pp.damped_response, t, uz, vz, zeta_min=options.damped_zeta,
                 cycles=options.lco_cycles)


def _growing(t: np.ndarray, y: np.ndarray, cycles: int = 4) -> bool:
    """Whether the per-cycle amplitude of the last ``cycles`` cycles grows."""
    peaks = _safe(pp.cycle_peaks, t, y)
    if peaks is None or peaks.amplitude.size < 3:
        return False
    return pp.amplitude_change_per_cycle(peaks.amplitude[-cycles:]) > 0.0


def _safe(fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except pp.PostprocessError as err:
        log.info("%s: %s", fn.__name__, err)
        return None


def flutter_onsets(points: list[dict]) -> dict:
    """Onset from the damping crossing (up branch) and from the LCO amplitude growth.

    The damping crossing uses the speeds whose hold started near rest: a hold that starts
    inside the LCO of the speed before measures how the motion settles onto the new limit
    cycle, not the linear damping (the von Karman ``springs`` wing at 2 deg on the reduced
    mesh shows +0.016 there) -- unless its damping is the zero-amplitude limit of its
    growth (``damping_from`` "landau", :func:`master.signals.postprocess.landau_fit`), which
    counts whatever amplitude the hold started at. With such a hold the others' damping
    ratios are taken to zero amplitude as well, by the Landau law of that growth: a hold
    fitted at the cycle amplitude A (``damping_amplitude``) has ζ - l A²/ω with l its
    ``landau_saturation`` (a near-neutral hold in a small LCO then reads its linear
    damping, not the damping its own amplitude adds). Where the counted speeds do not
    cross zero but the last of them is already an LCO, the onset lies below it: the
    damping of its last two speeds is extrapolated to zero, accepted up to the next speed
    of the ramp.
    """
    up = [p for p in points if p["branch"] == "up"]
    linear = len(up)
    for i in range(1, len(up)):
        if up[i - 1].get("state") == "lco":
            linear = i + (up[i].get("damping_from") == "landau")
            break
    U = np.array([p["U"] for p in up[:linear]])
    saturation = next((p["landau_saturation"] for p in up[:linear]
                       if p.get("landau_saturation") is not None), None)
    zeta = np.array([_zero_amplitude_damping(p, saturation) for p in up[:linear]])
    freq = np.array([np.nan if p["frequency_hz"] is None else p["frequency_hz"]
                     for p in up[:linear]])
    result = {"flutter_speed": None, "flutter_frequency_hz": None,
              "flutter_speed_from_amplitude": None}
    if np.isfinite(zeta).sum() >= 2:
        crossing = _safe(pp.flutter_onset_from_damping, U, zeta, freq)
        if crossing is not None and crossing.speed is None and up[linear - 1].get("state") \
                == "lco":
            limit = up[linear]["U"] if linear < len(up) else U[-1]
            crossing = _extrapolated_crossing(U, zeta, freq, limit)
        if crossing is not None and crossing.speed is not None:
            result["flutter_speed"] = float(crossing.speed)
            result["flutter_frequency_hz"] = (None if crossing.frequency_hz is None
                                              else float(crossing.frequency_hz))
    lco = [p for p in up if p["state"] == "lco" and p["tip_vz_amplitude"]]
    if len(lco) >= 2:
        fit = _safe(pp.flutter_onset_from_amplitude, np.array([p["U"] for p in lco]),
                    np.array([p["tip_vz_amplitude"] for p in lco]))
        if fit is not None and fit.speed is not None:
            result["flutter_speed_from_amplitude"] = float(fit.speed)
    return result


def _zero_amplitude_damping(point: dict, saturation: float | None) -> float:
    """The point's damping ratio (NaN without one), for a pencil fit at a cycle amplitude
    A less l A²/ω, l = ``saturation``, the Landau saturation of the first growing hold
    counted (None: no correction)."""
    zeta = point["damping_ratio"]
    if zeta is None:
        return np.nan
    amplitude, f = point.get("damping_amplitude"), point.get("frequency_hz")
    if point.get("damping_from") != "pencil" or None in (saturation, amplitude, f):
        return zeta
    return zeta - saturation * amplitude ** 2 / (2.0 * np.pi * f)


def _extrapolated_crossing(U, zeta, freq, limit: float):
    """The zero of the line through the last two finite damping ratios, if it lies between
    the second-last speed and ``limit``; else None."""
    ok = np.flatnonzero(np.isfinite(zeta))
    if ok.size < 2:
        return None
    i, j = ok[-2], ok[-1]
    if not zeta[i] > zeta[j] > 0.0:
        return None
    w = zeta[i] / (zeta[i] - zeta[j])
    speed = U[i] + w * (U[j] - U[i])
    if not U[i] <= speed <= limit:
        return None
    fi = freq[i] + w * (freq[j] - freq[i])
    return pp.FlutterOnset(float(speed), float(fi) if np.isfinite(fi) else None, "damping",
                           f"damping ratio {zeta[i]:+.3g} at {U[i]:.6g} m/s, {zeta[j]:+.3g} "
                           f"at {U[j]:.6g} m/s (an LCO), extrapolated to zero",
                           bracket=(float(U[i]), float(limit)), n_points=int(ok.size))


class CheckpointMismatch(AefmuError):
    """A checkpoint saved with other FMU builds than the ones now open (see
    :meth:`Ramp.run`'s ``same_fmus``)."""


class Ramp:
    """One ramp experiment writing into ``out``; :meth:`run` does the whole schedule."""

    def __init__(self, config: Config, case: Case, options: RampOptions,
                 settings: CouplingSettings, out: Path, *, fmus: dict | None = None,
                 progress: Progress | None = None, start_equilibrium: bool = True) -> None:
        self.config, self.case, self.options, self.settings = config, case, options, settings
        self.out = Path(out)
        self.fmus = fmus
        self.progress = progress
        self.start_equilibrium = start_equilibrium
        self.history = History()
        self.points: list[dict] = []
        self.index = 0                        # next schedule entry
        self.wall_seconds_before = 0.0        # of the runs before a resume
        self._open: OpenCase | None = None
        self._run: CoupledRun | None = None

    # -- set-up ---------------------------------------------------------------------------
    def _options_json(self) -> dict:
        return {"case": dataclasses.asdict(self.case),
                "options": dataclasses.asdict(self.options),
                "settings": dataclasses.asdict(self.settings),
                "config": dataclasses.asdict(self.config),
                "start_equilibrium": self.start_equilibrium,
                "fmus": {k: str(v) for k, v in (self.fmus or {}).items()}}

    def _static_start(self, U0: float):
        if not self.start_equilibrium or self.case.alpha_deg == 0.0:
            return None
        from master.flutter.equilibrium import static_aeroelastic
        solution = static_aeroelastic(self.config, self.case.alpha_deg, U0,
                                      root_bc=self.case.bc, theory=self.case.theory)
        return {"p": solution.p, "uz": solution.uz}

    def _open_case(self, start) -> None:
        U0 = self.options.schedule()[0][0]
        newton_tol = min(self.config.structure.newton_tol,
                         NEWTON_TOL_FACTOR * self.settings.tol)
        self._open = open_case(self.config, self.case, U0, fmus=self.fmus, start=start,
                               newton_tol=newton_tol)
        oc = self._open
        coupling = Coupling(oc.aero, oc.structure, oc.n_nodes, self.settings,
                            scales=reference_scales(oc.thickness, U0, oc.rho_air))
        self._run = CoupledRun(coupling, h0=oc.aero_dt, on_failure=self._save_failure)
        if self.options.vtu:
            from master.experiments.snapshots import Snapshots
            snapshots = Snapshots(self.out, self.config, self.options.vtu_interval,
                                  oc.n_nodes)
            self._snapshots = snapshots
            self._run.after_step = lambda r: snapshots.maybe_write(
                r.t, oc.structure, oc.aero, r.U, r.h)

    def _save_failure(self, t: float, norms: dict) -> str | None:
        """The participants are back at the last accepted state: save it."""
        try:
            folder = self.out / "failure_state"
            self._checkpoint(folder, reason=f"step at t = {t:.9g} s failed")
            return str(folder)
        except Exception as err:  # noqa: BLE001 - reporting the coupling error matters more
            log.error("could not save the last accepted state: %s", err)
            return None

    # -- checkpoints -----------------------------------------------------------------------
    def _checkpoint(self, folder: Path, reason: str = "speed completed") -> None:
        oc, run = self._open, self._run
        blobs = []
        for participant in (oc.aero, oc.structure):
            token = participant.save()
            try:
                blobs.append(participant.serialize(token))
            finally:
                participant.free(token)
        grid = run.grid
        master = dict(run.coupling.predictor.to_arrays())
        master["grid"] = np.array([grid.n, grid.level, grid.successes], dtype=np.int64)
        history = self.history.arrays()
        master.update({f"history.{k}": v for k, v in history.items()})
        meta = {"index": self.index, "points": self.points, "reason": reason,
                "t": grid.t, "wall_seconds": self._wall(), "fmu_guids": self._fmu_guids()}
        save_checkpoint(folder, blobs[0], blobs[1], master, meta)

    def _fmu_guids(self) -> dict:
        """The GUIDs of the open FMUs (a hash of each build's contents)."""
        return {p.name: p.handle.model_description.guid
                for p in (self._open.aero, self._open.structure) if hasattr(p, "handle")}

    def _resume_from(self, folder: Path, same_fmus: bool) -> None:
        aero_blob, structure_blob, master, meta = load_checkpoint(folder)
        oc, run = self._open, self._run
        saved, now = meta.get("fmu_guids"), self._fmu_guids()
        if saved != now:
            what = (f"{folder}: saved by other FMU builds ({saved or 'not recorded'}, now "
                    f"{now})")
            if same_fmus:
                raise CheckpointMismatch(what)
            log.warning("%s: resuming all the same (the states are checked on restore); "
                        "the results then come from two builds", what)
        for participant, blob in ((oc.aero, aero_blob), (oc.structure, structure_blob)):
            token = participant.deserialize(blob)
            try:
                participant.restore(token)
            finally:
                participant.free(token)
        run.coupling.predictor.load_arrays(master)
        n, level, successes = (int(x) for x in master["grid"])
        run.grid.n, run.grid.level, run.grid.successes = n, level, successes
        self.history.load({k[8:]: v for k, v in master.items() if k.startswith("history.")})
        self.points = list(meta["points"])
        self.index = int(meta["index"])
        if self.options.vtu:
            self._snapshots.resume_at(run.grid.t)
        self.wall_seconds_before = float(meta.get("wall_seconds", 0.0))

    # -- the experiment --------------------------------------------------------------------
    def _wall(self) -> float:
        return self.wall_seconds_before + (time.perf_counter() - self._t_wall0)

    def run(self, resume: bool = False, same_fmus: bool = False) -> dict:
        """The whole schedule, or its rest from ``out/checkpoint`` with ``resume``; with
        ``same_fmus`` a checkpoint of other FMU builds raises :class:`CheckpointMismatch`
        (else it is a warning)."""
        self._t_wall0 = time.perf_counter()
        self.out.mkdir(parents=True, exist_ok=True)
        schedule = self.options.schedule()
        if resume:
            self._open_case(None)
            try:
                self._resume_from(self.out / "checkpoint", same_fmus)
            except BaseException:
                self._open.close()
                raise
        else:
            write_json(self.out / "run.json", self._options_json())
            self._open_case(self._static_start(schedule[0][0]))
            self._run.coupling.start()
        try:
            while self.index < len(schedule):
                U, branch = schedule[self.index]
                self._hold(U, branch)
                self.index += 1
                if branch == "down" and self.points[-1]["state"] in AT_REST:
                    if self.index < len(schedule):
                        log.info("down branch at rest at %.2f m/s: the %d lower speed(s) "
                                 "start at rest as on the way up and are not run", U,
                                 len(schedule) - self.index)
                    self.index = len(schedule)
                write_history(self.out, self.history)
                self._checkpoint(self.out / "checkpoint")
                write_json(self.out / "summary.json", self.summary())
                write_json(self.out / "points.json", self.points)
        except BaseException:
            # a failed or interrupted hold: keep every accepted step in the histories
            # (the checkpoint stays at the last completed speed, for --resume)
            if self._run is not None and self._run.records:
                branch = BRANCHES.index(schedule[self.index][1])
                for record in self._run.records:
                    self.history.append(record, branch)
                self._run.records.clear()
            write_history(self.out, self.history)
            raise
        finally:
            self._open.close()
        summary = self.summary()
        write_json(self.out / "summary.json", summary)
        self._plots()
        return summary

    def _hold(self, U: float, branch: str) -> None:
        o, run, h = self.options, self._run, self.history
        coupling = run.coupling
        coupling.reset_acceleration()
        coupling.set_scales(reference_scales(self._open.thickness, U, self._open.rho_air))
        t_start = run.t
        first = len(h)
        before = self.points[-1]["U"] if self.points else None
        transition = o.transition_s if before is not None and before != U else 0.0
        speed = _speed_change(t_start, before, U, transition)
        t_settled = t_start + transition        # U reached: the pulse, then the record
        if o.disturbance_pa > 0:
            coupling.external_pressure = _pulse(t_settled, o.disturbance_pa, o.disturbance_s)
        branch_id = BRANCHES.index(branch)
        from_lco = _starts_in_lco(self.points)
        verdict = "transient"
        next_check = t_start + max(o.min_dwell, o.check_interval)
        next_report = t_start + PROGRESS_INTERVAL
        while True:
            run.run_until(min(next_check, t_start + o.dwell), speed)
            for record in run.records:
                h.append(record, branch_id)
            run.records.clear()
            t = h.array("t", first)
            elapsed = run.t - t_start
            if elapsed >= o.min_dwell - 1e-12:
                verdict = self._verdict(t, h.array("tip_vz", first),
                                        h.array("tip_uz", first), t_settled, from_lco)
            done = verdict in ("decayed", "damped", "lco") or elapsed >= o.dwell - 1e-12
            if self.progress and (done or run.t >= next_report - 1e-12):
                next_report = run.t + PROGRESS_INTERVAL
                it = h.array("iterations", first)
                self.progress.report(run.t, U, branch, float(np.mean(it)) if len(it) else 0.0,
                                     self._done_sim(), note=verdict if verdict != "transient"
                                     else "")
            if done:
                break
            next_check += o.check_interval
        coupling.external_pressure = None
        tips = {k: h.array(k, first) for k in ("tip_uz", "tip_vz", "tip_ux", "tip_uy")}
        point = summarize_point(h.array("t", first), tips, U, branch,
                                self._open.thickness, t_start, o,
                                h.array("iterations", first), h.array("rejections", first),
                                from_lco, transition)
        self.points.append(point)

    def _done_sim(self) -> float:
        return float(self.history.columns["t"][-1]) if len(self.history) else 0.0

    def _verdict(self, t: np.ndarray, vz: np.ndarray, uz: np.ndarray, t_start: float,
                 from_lco: bool = False) -> str:
        o = self.options
        after = t >= t_start + o.disturbance_s - 1e-12
        if after.sum() < 32:
            return "transient"
        result = _safe(pp.steady_state, t[after], vz[after], decay_floor=o.decay_floor_vz,
                       lco_change=o.lco_change, min_cycles=o.lco_cycles)
        if result is None:
            return "transient"
        if result.verdict == "transient" and o.damped_zeta is not None and not from_lco:
            # as summarize_point judges it: on the records resampled onto the base step
            ta, uz_u = pp.resample_uniform(t[after], uz[after])
            damped = _damped(ta, uz_u, pp.resample_uniform(t[after], vz[after])[1], o)
            if damped is not None and damped.damped:
                return "damped"
        if result.verdict == "decayed" and _growing(t[after], vz[after]):
            return "transient"              # small, but growing: not decayed
        if result.verdict == "lco" and result.amplitude < o.lco_floor_vz:
            return "transient"              # near-neutral and small: hold on
        return result.verdict

    def summary(self) -> dict:
        onset = flutter_onsets(self.points)
        keys = ("U", "branch", "mean_tip_uz", "tip_vz_amplitude", "tip_uz_amplitude_over_h",
                "frequency_hz", "inplane_frequency_hz", "damping_ratio",
                "subiterations_mean", "rejected_steps")
        return {"alpha_deg": self.case.alpha_deg, "bc": self.case.bc,
                "theory": self.case.theory, "tol": self.settings.tol,
                "method": self.settings.method, **onset,
                "points": [{k: p.get(k) for k in keys} for p in self.points],
                "wall_seconds": round(self._wall(), 3),
                "simulated_seconds": self._done_sim(), "out": str(self.out)}

    def _plots(self) -> None:
        try:
            from master import plots
            a = self.history.arrays()
            steps = [(p["t_start"], p["U"], p["branch"]) for p in self.points]
            plots.plot_tip_history(self.out / "tip_history.png", a["t"], a["tip_uz"],
                                   a["tip_vz"], self._open.thickness, speed_steps=steps)
            plots.plot_tip_components(self.out / "tip_components.png", a["t"], a["tip_ux"],
                                      a["tip_uy"], a["tip_uz"], self._open.thickness,
                                      speed_steps=steps)
            summary = self.summary()
            plots.plot_lco_vs_speed(self.out / "lco_vs_speed.png", [summary])
            plots.plot_damping_vs_speed(self.out / "damping_vs_speed.png", [summary])
        except ImportError as err:                   # matplotlib is optional
            log.warning("no plots (%s): install aefmu[plots]", err)
        except Exception as err:  # noqa: BLE001 - a failed plot must not lose the results
            log.warning("plotting failed: %s: %s", type(err).__name__, err)


def reanalyse(out: Path) -> dict:
    """Recompute every speed point of a ramp folder from its recorded history with the
    current post-processing, and rewrite ``points.json`` and ``summary.json`` (the
    simulation is not rerun: each hold keeps the length it had). Each point of
    ``points.json`` then says ``"reanalysed": true``. Returns the new summary."""
    out = Path(out)
    if not (out / "run.json").is_file():
        raise ConfigError(f"{out}: not a ramp output folder (no run.json); cannot re-analyse")
    saved = load_run_options(out)
    options = saved_options(saved)
    thickness = float(saved["config"]["material"]["thickness"])
    try:
        old_points = json.loads((out / "points.json").read_text())
        summary = json.loads((out / "summary.json").read_text())
        with np.load(out / "history.npz", allow_pickle=False) as npz:
            h = {k: np.array(npz[k]) for k in npz.files}
    except (OSError, ValueError, KeyError) as err:
        raise ConfigError(f"{out}: cannot re-analyse ({type(err).__name__}: {err})") from None
    t = h["t"]
    points = []
    for p in old_points:
        m = (t > p["t_start"] + 1e-12) & (t <= p["t_end"] + 1e-12)
        tips = {k: h[k][m] for k in ("tip_uz", "tip_vz", "tip_ux", "tip_uy")}
        q = summarize_point(t[m], tips, p["U"], p["branch"], thickness, p["t_start"],
                            options, h["iterations"][m], h["rejections"][m],
                            from_lco=_starts_in_lco(points),
                            transition=p.get("transition_s", 0.0))
        q["reanalysed"] = True
        points.append(q)
    keys = ("U", "branch", "mean_tip_uz", "tip_vz_amplitude", "tip_uz_amplitude_over_h",
            "frequency_hz", "inplane_frequency_hz", "damping_ratio", "subiterations_mean",
            "rejected_steps")
    summary.update(flutter_onsets(points))
    summary["points"] = [{k: q.get(k) for k in keys} for q in points]
    write_json(out / "points.json", points)
    write_json(out / "summary.json", summary)
    return summary


def saved_options(saved: dict) -> RampOptions:
    """The RampOptions of a ``run.json`` (:func:`load_run_options`); a run recorded before
    ``damped_zeta`` existed held every decaying response on, and keeps doing so; one
    recorded before ``transition_s`` stepped the speed at once, and keeps doing so."""
    options = dict(saved["options"])
    options["speeds"] = tuple(options["speeds"])
    options.setdefault("damped_zeta", None)
    options.setdefault("transition_s", 0.0)
    return RampOptions(**options)


def load_run_options(out: Path) -> dict:
    path = Path(out) / "run.json"
    if not path.is_file():
        raise ConfigError(f"{out}: not a ramp output folder (no run.json); cannot resume")
    return json.loads(path.read_text())
