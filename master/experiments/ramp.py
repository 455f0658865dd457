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
  and the tip velocity's amplitude falls (:func:`master.signals.damped_response`;
  None switches this off; not for a hold that starts in the LCO of the speed before,
  whose amplitude falls toward a smaller limit cycle as a damped response's falls toward
  rest, seen over a few cycles: it ends as decayed, LCO or at the dwell), or has settled
  into an **LCO** whose amplitude changes by less than ``lco_change`` (default 0.5 %) per
  cycle over the last ``lco_cycles`` (default 8) cycles with a tip velocity amplitude of
  at least ``lco_floor_vz`` (default 5 cm/s), or after ``dwell`` seconds (default 1 s);
  near the onset, where the flutter mode's damping is below 0.005 and the response stays
  small, the hold runs to ``dwell``; no verdict is taken before ``min_dwell`` (default
  0.3 s; it and ``dwell`` must hold the change, the pulse and the ``min_record_s``,
  0.28 s, of record after them that a verdict needs), and then one every
  ``check_interval`` (default 0.02 s, about a third of a cycle: a verdict costs 5–30 ms
  of post-processing, against 1–2 s of wall time for 0.02 s simulated on the paper's
  mesh); the verdict, the same for the stopping rule and the hold's summary point, is
  :func:`master.experiments.hold.verdict`;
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
``aefmu ramp --resume DIR`` continues an interrupted run and gives the same numbers. The
checkpoint is verified before anything of it reaches an FMU, and a damaged one is refused
naming its file (:class:`master.experiments.folder.CheckpointError`), as is a state an FMU
cannot restore; an older intact checkpoint (``checkpoint.prev``) is named then, and used
only when asked for (``Ramp.run(resume=True, checkpoint=...)``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import sys
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from master.config import Config
from master.coupling.engine import Coupling, CoupledRun, CouplingSettings, reference_scales
from master.errors import AefmuError, ConfigError, CouplingError, FmuError
from master.experiments import hold
from master.experiments.case import NEWTON_TOL_FACTOR, Case, OpenCase, open_case
from master.experiments.folder import (SPEED_COMPLETED, CheckpointError,  # noqa: F401
                                       History, RunFolder)  # (CheckpointError re-exported)
from master.experiments.hold import AT_REST, summarize_point  # noqa: F401 (re-exported)
from master.experiments.onset import flutter_onsets
from master.files import FileFormatError
from master.inputs import check_speeds, parse_speeds  # noqa: F401 (parse_speeds re-exported)

log = logging.getLogger(__name__)

BRANCHES = ("up", "down")
#: simulated seconds between two progress lines of a hold (and one at its end)
PROGRESS_INTERVAL = 0.1


@dataclass(frozen=True)
class RampOptions:
    """The experiment's schedule and its steady-state rules (see the module docstring).

    ``min_record_s``: the shortest record after the speed change and the pulse that a
    verdict is taken on (default 0.28 s: the record of the committed study's first
    verdicts, 0.3 s into a hold, less the 10 ms change and the 10 ms pulse; four and a
    half periods of the wing's 16 Hz flutter mode, for the three complete cycles of the
    tip velocity and the fit over the record's second half that the damped rule needs).
    ``dwell`` and ``min_dwell`` must hold at least that record (:meth:`shortest_hold`):
    a 0.15 s dwell fitted +0.17 at 23 m/s, past the onset. ``min_dwell`` equal to
    ``dwell`` is a fixed-time hold (``aefmu run``): it ends at ``dwell`` whatever its
    verdict, and may be as short as wished.
    """

    speeds: tuple[float, ...] = (20.0, 24.0, 28.0)
    down: bool = False
    dwell: float = 1.0
    min_dwell: float = 0.3
    min_record_s: float = 0.28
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
        for name in ("dwell", "min_dwell", "min_record_s", "decay_floor_vz", "lco_floor_vz",
                     "lco_change", "disturbance_s", "check_interval", "vtu_interval"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} = {value!r}: must be a finite number > 0")
        if not (isinstance(self.lco_cycles, int) and self.lco_cycles >= 2):
            raise ConfigError(f"lco_cycles = {self.lco_cycles!r}: must be an integer >= 2")
        if self.damped_zeta is not None and not (
                isinstance(self.damped_zeta, (int, float)) and 0.0 < self.damped_zeta < 0.2):
            raise ConfigError(f"damped_zeta = {self.damped_zeta!r}: must lie in (0, 0.2), or "
                              f"be None (off)")
        if not (isinstance(self.transition_s, (int, float)) and math.isfinite(self.transition_s)
                and 0.0 <= self.transition_s < self.min_dwell):
            raise ConfigError(f"transition_s = {self.transition_s!r}: must be a number in "
                              f"[0, min_dwell = {self.min_dwell} s)")
        if not (math.isfinite(self.disturbance_pa) and self.disturbance_pa >= 0):
            raise ConfigError(f"disturbance_pa = {self.disturbance_pa!r}: must be >= 0")
        if self.min_dwell != self.dwell:            # else a fixed-time hold: no verdicts
            shortest = self.shortest_hold()
            why = (f"transition_s {self.transition_s:g} s + disturbance_s "
                   f"{self.disturbance_s:g} s + min_record_s {self.min_record_s:g} s: the "
                   f"speed change, the pulse and the record a verdict and the damping fit "
                   f"need after them")
            for name in ("dwell", "min_dwell"):
                value = getattr(self, name)
                if value < shortest - 1e-9:
                    raise ConfigError(f"{name} = {value:g} s: must be at least "
                                      f"{shortest:.6g} s ({why})")
        if self.min_dwell > self.dwell:
            raise ConfigError(f"min_dwell = {self.min_dwell:g} s: must not exceed dwell = "
                              f"{self.dwell:g} s")

    def shortest_hold(self) -> float:
        """The shortest ``dwell`` and ``min_dwell`` with verdicts, s: the speed change, the
        pulse and ``min_record_s`` after them."""
        return self.transition_s + self.disturbance_s + self.min_record_s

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
        self.folder = RunFolder(self.out)
        self.fmus = fmus
        self.progress = progress
        self.start_equilibrium = start_equilibrium
        self.history = History()
        self.points: list[dict] = []
        self.index = 0                        # next schedule entry
        self.wall_seconds_before = 0.0        # of the runs before a resume
        self._open: OpenCase | None = None
        self._coupling: Coupling | None = None
        self._run: CoupledRun | None = None
        self._pulse = None                    # the current hold's disturbance, f(t) -> Pa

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
        self._coupling = Coupling(oc.aero, oc.structure, oc.n_nodes, self.settings,
                                  scales=reference_scales(oc.thickness, U0, oc.rho_air),
                                  external_pressure=self._disturbance)
        after_step = None
        if self.options.vtu:
            from master.experiments.snapshots import Snapshots
            snapshots = Snapshots(self.out, self.config, self.options.vtu_interval,
                                  oc.n_nodes)
            self._snapshots = snapshots

            def after_step(r):
                snapshots.maybe_write(r.t, oc.structure, oc.aero, r.U, r.h)
        self._run = CoupledRun(self._coupling, h0=oc.aero_dt, on_failure=self._save_failure,
                               after_step=after_step)

    def _disturbance(self, t: float) -> float:
        """The pressure (Pa) the current hold's pulse adds at ``t`` (0 outside a pulse)."""
        return self._pulse(t) if self._pulse is not None else 0.0

    def _save_failure(self, t: float, norms: dict) -> str | None:
        """The participants are back at the last accepted state: save it."""
        try:
            return str(self._checkpoint(failure=True,
                                        reason=f"step at t = {t:.9g} s failed"))
        except Exception as err:  # noqa: BLE001 - reporting the coupling error matters more
            log.error("could not save the last accepted state: %s", err)
            return None

    # -- checkpoints -----------------------------------------------------------------------
    def _checkpoint(self, failure: bool = False, reason: str = SPEED_COMPLETED) -> Path:
        """The FMU states and the master's arrays into the folder's checkpoint (or, with
        ``failure``, its failure state); returns that folder."""
        oc, run = self._open, self._run
        blobs = []
        for participant in (oc.aero, oc.structure):
            token = participant.save()
            try:
                blobs.append(participant.serialize(token))
            finally:
                participant.free(token)
        master = run.checkpoint()
        history = self.history.arrays()
        master.update({f"history.{k}": v for k, v in history.items()})
        meta = {"index": self.index, "points": self.points, "reason": reason,
                "t": run.t, "wall_seconds": self._wall(), "fmu_guids": self._fmu_guids()}
        save = self.folder.save_failure_state if failure else self.folder.save_checkpoint
        return save(blobs[0], blobs[1], master, meta)

    def _fmu_guids(self) -> dict:
        """The GUIDs of the open FMUs (a hash of each build's contents)."""
        return {p.name: p.handle.model_description.guid
                for p in (self._open.aero, self._open.structure) if hasattr(p, "handle")}

    def _resume_from(self, folder: Path, loaded: tuple, same_fmus: bool) -> None:
        """Continue from the checkpoint ``loaded`` from ``folder`` (verified by
        :meth:`RunFolder.resume_checkpoint`); a state an FMU cannot restore, or master
        arrays the run cannot take, is a :class:`CheckpointError` naming the file."""
        aero_blob, structure_blob, master, meta = loaded
        oc, run = self._open, self._run
        saved, now = meta.get("fmu_guids"), self._fmu_guids()
        if saved != now:
            what = (f"{folder}: saved by other FMU builds ({saved or 'not recorded'}, now "
                    f"{now})")
            if same_fmus:
                raise CheckpointMismatch(what)
            log.warning("%s: resuming all the same (the states are checked on restore); "
                        "the results then come from two builds", what)
        for participant, blob, part in ((oc.aero, aero_blob, "aero.state"),
                                        (oc.structure, structure_blob, "structure.state")):
            try:
                token = participant.deserialize(blob)
                try:
                    participant.restore(token)
                finally:
                    participant.free(token)
            except (FmuError, ValueError, KeyError, EOFError, OSError,
                    zipfile.BadZipFile) as err:      # an FMU's, or a stand-in's np.load
                raise self.folder.refusal(
                    f"{folder / part}: the {participant.name} FMU cannot restore it "
                    f"({err})", exclude=folder) from None
        try:
            run.restore(master)
            self.history.load({k[8:]: v for k, v in master.items()
                               if k.startswith("history.")})
        except (KeyError, ValueError, TypeError) as err:
            raise self.folder.refusal(f"{folder / 'master.npz'}: not the arrays of a "
                                      f"ramp's checkpoint ({type(err).__name__}: {err})",
                                      exclude=folder) from None
        self.points = list(meta["points"])
        self.index = int(meta["index"])
        if self.options.vtu:
            self._snapshots.resume_at(run.t)
        self.wall_seconds_before = float(meta.get("wall_seconds", 0.0))

    # -- the experiment --------------------------------------------------------------------
    def _wall(self) -> float:
        return self.wall_seconds_before + (time.perf_counter() - self._t_wall0)

    def run(self, resume: bool = False, same_fmus: bool = False,
            checkpoint: Path | None = None) -> dict:
        """The whole schedule, or its rest from ``out/checkpoint`` with ``resume`` (from the
        checkpoint folder ``checkpoint`` of ``out``, e.g. ``out/checkpoint.prev``, where
        given); with ``same_fmus`` a checkpoint of other FMU builds raises
        :class:`CheckpointMismatch` (else it is a warning). A missing, damaged or mixed
        checkpoint raises :class:`~master.experiments.folder.CheckpointError` before any
        FMU is opened; nothing is restarted in its place."""
        self._t_wall0 = time.perf_counter()
        schedule = self.options.schedule()
        if resume:
            folder = self.folder.checkpoint_folder if checkpoint is None else Path(checkpoint)
            loaded = self.folder.resume_checkpoint(folder)
            if not 0 <= loaded[3]["index"] <= len(schedule):
                raise self.folder.refusal(
                    f"{folder / 'meta.json'}: schedule position {loaded[3]['index']}, the "
                    f"ramp has {len(schedule)} speeds: not this run's checkpoint",
                    exclude=folder)
            self._open_case(None)
            try:
                self._resume_from(folder, loaded, same_fmus)
            except BaseException:
                self._open.close()
                raise
        elif checkpoint is not None:
            raise ValueError("a checkpoint folder is given only with resume=True")
        else:
            self.out.mkdir(parents=True, exist_ok=True)
            self.folder.write_run(self._options_json())
            self._open_case(self._static_start(schedule[0][0]))
            self._coupling.start()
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
                self.folder.write_history(self.history)
                self._checkpoint()
                self.folder.write_summary(self.summary())
                self.folder.write_points(self.points)
        except BaseException as err:
            # a failed or interrupted hold: keep every accepted step in the histories
            # (the checkpoint stays at the last completed speed, for --resume)
            records = self._run.take_records() if self._run is not None else []
            if records:
                branch = BRANCHES.index(schedule[self.index][1])
                for record in records:
                    self.history.append(record, branch)
            self.folder.write_history(self.history)
            if isinstance(err, CouplingError) and self.folder.has_checkpoint() and \
                    err.args and isinstance(err.args[0], str):
                err.args = (f"{err.args[0]}; the checkpoint of the last completed speed is "
                            f"kept: aefmu ramp --resume {self.out}",) + err.args[1:]
            raise
        finally:
            self._open.close()
        summary = self.summary()
        self.folder.write_summary(summary)
        self._plots()
        return summary

    def _hold(self, U: float, branch: str) -> None:
        o, run, h = self.options, self._run, self.history
        coupling = self._coupling
        coupling.reset_acceleration()
        coupling.set_scales(reference_scales(self._open.thickness, U, self._open.rho_air))
        t_start = run.t
        first = len(h)
        before = self.points[-1]["U"] if self.points else None
        transition = o.transition_s if before is not None and before != U else 0.0
        speed = _speed_change(t_start, before, U, transition)
        t_settled = t_start + transition        # U reached: the pulse, then the record
        if o.disturbance_pa > 0:
            self._pulse = _pulse(t_settled, o.disturbance_pa, o.disturbance_s)
        branch_id = BRANCHES.index(branch)
        from_lco = hold.starts_in_lco(self.points)
        verdict = "transient"
        next_check = t_start + max(o.min_dwell, o.check_interval)
        next_report = t_start + PROGRESS_INTERVAL
        while True:
            run.run_until(min(next_check, t_start + o.dwell), speed)
            for record in run.take_records():
                h.append(record, branch_id)
            t = h.array("t", first)
            elapsed = run.t - t_start
            if elapsed >= o.min_dwell - 1e-12:
                verdict = self._verdict(t, h.array("tip_vz", first),
                                        h.array("tip_uz", first), t_settled, from_lco)
            done = verdict in hold.STEADY or elapsed >= o.dwell - 1e-12
            if self.progress and (done or run.t >= next_report - 1e-12):
                next_report = run.t + PROGRESS_INTERVAL
                it = h.array("iterations", first)
                self.progress.report(run.t, U, branch, float(np.mean(it)) if len(it) else 0.0,
                                     self._done_sim(), note=verdict if verdict != "transient"
                                     else "")
            if done:
                break
            next_check += o.check_interval
        self._pulse = None
        tips = {k: h.array(k, first) for k in ("tip_uz", "tip_vz", "tip_ux", "tip_uy")}
        point = summarize_point(h.array("t", first), tips, U, branch,
                                self._open.thickness, t_start, o,
                                h.array("iterations", first), h.array("rejections", first),
                                from_lco, transition)
        self.points.append(point)

    def _done_sim(self) -> float:
        return float(self.history.columns["t"][-1]) if len(self.history) else 0.0

    def _verdict(self, t: np.ndarray, vz: np.ndarray, uz: np.ndarray, t_settled: float,
                 from_lco: bool = False) -> str:
        """The stopping rule: :func:`master.experiments.hold.verdict` on the hold's record
        so far (t (n,) s, tip v_z, u_z (n,)) from the end of the pulse on (the speed was
        reached at ``t_settled``), as its point will be summarised."""
        o = self.options
        record = hold.judged_record(t, {"tip_uz": uz, "tip_vz": vz}, t_settled,
                                    o.disturbance_s, channels=("tip_uz", "tip_vz"))
        if record is None:
            return hold.TRANSIENT
        ta, tips = record
        return hold.verdict(ta, tips["tip_uz"], tips["tip_vz"], o, from_lco).state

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
    folder = RunFolder(out)
    if not folder.is_run():
        raise ConfigError(f"{out}: not a ramp output folder (no run.json); cannot re-analyse")
    saved = load_run_options(out)
    options = saved_options(saved)
    thickness = float(saved["config"]["material"]["thickness"])
    try:
        old_points = folder.points()
        summary = folder.summary()
        h = folder.history()
    except FileFormatError as err:
        raise ConfigError(f"{out}: cannot re-analyse ({type(err).__name__}: {err})") from None
    t = h["t"]
    points = []
    for p in old_points:
        m = (t > p["t_start"] + 1e-12) & (t <= p["t_end"] + 1e-12)
        tips = {k: h[k][m] for k in ("tip_uz", "tip_vz", "tip_ux", "tip_uy")}
        q = summarize_point(t[m], tips, p["U"], p["branch"], thickness, p["t_start"],
                            options, h["iterations"][m], h["rejections"][m],
                            from_lco=hold.starts_in_lco(points),
                            transition=p.get("transition_s", 0.0))
        q["reanalysed"] = True
        points.append(q)
    keys = ("U", "branch", "mean_tip_uz", "tip_vz_amplitude", "tip_uz_amplitude_over_h",
            "frequency_hz", "inplane_frequency_hz", "damping_ratio", "subiterations_mean",
            "rejected_steps")
    summary.update(flutter_onsets(points))
    summary["points"] = [{k: q.get(k) for k in keys} for q in points]
    folder.write_points(points)
    folder.write_summary(summary)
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


def saved_settings(saved: dict) -> CouplingSettings:
    """The CouplingSettings of a ``run.json`` (:func:`load_run_options`), also one written
    before ``max_iterations`` was renamed ``max_subiterations``."""
    return CouplingSettings.from_dict(saved["settings"])


def load_run_options(out: Path) -> dict:
    """The ``run.json`` of the ramp folder ``out``; ConfigError where it has none."""
    folder = RunFolder(out)
    if not folder.is_run():
        raise ConfigError(f"{out}: not a ramp output folder (no run.json); cannot resume")
    return folder.run_options()
