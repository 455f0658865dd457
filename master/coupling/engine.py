"""Aero–structure coupling: implicit subiterations with rollback, and step rejection.

One coupled step from t over h (serial Gauss–Seidel: aero first, then structure):

1. save both participants' states;
2. predict the interface motion x_0 = (u_z, v_z) at t + h from the accepted history
   (:class:`~master.coupling.predictors.TaylorPredictor`);
3. subiteration k: the aero participant steps with U_inf, u_z, v_z = x_k and returns the
   pressure p_k; the structure steps with p_k and returns x̃_k = (u_z, v_z);
4. the convergence test looks at every transferred field (u_z, v_z, p), each with its
   own relative tolerance and absolute floor: the change between two successive
   subiterations (the paper's criterion; the first subiteration is compared with the
   prediction) or the fixed-point residual x̃_k − x_k (then u_z and v_z decide, and p's
   change is reported: it measures the previous iterate); if it passes the step is
   accepted, else both participants are restored and the next iterate x_(k+1) comes
   from the interface update scheme (constant relaxation, Aitken, IQN-ILS) — or, for
   the ``explicit`` scheme, the step is accepted after one pass.

A step that does not converge within the maximum number of subiterations, that a
participant discards (fmi2Discard), or in which a participant returns a non-finite
value (NaN, inf) in any output the master reads, is rejected: both are restored and the
step is retried at half the size, down to a minimum; the step grows back after
successes. A non-finite output is never accepted, not even by the ``explicit`` scheme.
Where the step cannot be reduced further the run stops with one error naming the time,
the participant and the reason. A participant that raises (an FMU call returning
fmi2Error or fmi2Fatal; a stand-in's exception) is not retried: both are restored where
they can be, the last accepted state is saved, and the run stops with one error naming
the participant, the time and the error (:class:`ParticipantError`). Time is kept on a
drift-free integer grid, t = t0 + n·δ with δ the smallest step allowed, so no rounding
accumulates (:mod:`master.coupling.time_grid`). The coupling loop uses only the
participant interface (:mod:`master.fmi.participants`); it never imports a physics core.
"""

from __future__ import annotations

import collections
import logging
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from master.coupling.acceleration import make_accelerator
from master.coupling.convergence import ConvergenceTest, FieldMeasure
from master.coupling.predictors import PREDICTORS, TaylorPredictor
from master.coupling.time_grid import TimeGrid
from master.coupling.faults import ParticipantError, call as _call, non_finite as _non_finite
from master.coupling.faults import one_line as _one_line
from master.errors import ConfigError, CouplingError
from master.inputs import check_tolerance

log = logging.getLogger(__name__)

METHODS = ("iqn-ils", "aitken", "constant", "explicit")
CRITERIA = ("change", "residual")
FIELDS = ("uz", "vz", "p")
TIP_CHANNELS = ("tip_ux", "tip_uy", "tip_uz", "tip_vz", "tip_az")


@dataclass(frozen=True)
class CouplingSettings:
    """How a coupled step is iterated and when it is rejected.

    ``tol`` is the relative tolerance of every field; ``floors`` the absolute floors
    (u_z in m, v_z in m/s, p in Pa) below which a change counts as converged whatever the
    field's size. By default (None) each floor is ``tol`` times the field's reference
    scale (:func:`reference_scales`: the plate thickness h, h·2π·20 Hz, the dynamic
    pressure): a field at rest, or one whose size is much below its scale (v_z about a
    static equilibrium), is then converged to ``tol`` of its physical scale rather than
    to round-off. ``max_subiterations`` (``--max-subiterations``): the subiterations a
    step may take before it is rejected (``max_iterations`` in run.json files of older
    versions: :meth:`from_dict`); ``relaxation``: the constant relaxation factor, and the
    first factor of Aitken and IQN-ILS. ``max_halvings``: how often a step may be halved
    before the run stops; ``grow_after``: successes at a reduced step before it is
    doubled again;
    ``stall_limit``: rejected attempts within the last ``stall_window`` accepted steps at
    which the run stops as stalled; it stops as well when those steps together advance
    less than ``stall_window`` full steps / ``stall_slowdown`` (a run that succeeds only
    at small steps, with a failure every few of them, advances too slowly to finish).
    """

    method: str = "iqn-ils"
    tol: float = 1e-6
    criterion: str = "change"
    min_iterations: int = 1
    max_subiterations: int = 25
    floors: tuple[float, float, float] | None = None
    relaxation: float = 0.5
    reuse: int = 8
    filter_limit: float = 1e-2
    predictor: str = "newmark"
    max_halvings: int = 6
    grow_after: int = 8
    stall_limit: int = 100
    stall_window: int = 400
    stall_slowdown: int = 8

    def __post_init__(self) -> None:
        def bad(name, value, rule):
            raise CouplingError(f"{name} = {value!r}: {rule}")
        if self.method not in METHODS:
            bad("method", self.method, f"must be one of {', '.join(METHODS)}")
        if self.predictor not in PREDICTORS:
            bad("predictor", self.predictor, f"must be one of {', '.join(PREDICTORS)}")
        if self.criterion not in CRITERIA:
            bad("criterion", self.criterion, f"must be one of {', '.join(CRITERIA)}")
        try:
            check_tolerance(self.tol)
        except ConfigError as err:
            raise CouplingError(str(err)) from None
        if self.floors is not None and (len(self.floors) != 3 or not all(
                math.isfinite(f) and f >= 0 for f in self.floors)):
            bad("floors", self.floors, "must be three finite numbers >= 0 (uz m, vz m/s, p Pa)")
        for name in ("min_iterations", "max_subiterations", "grow_after", "reuse", "stall_limit",
                     "stall_window", "stall_slowdown"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= (0 if name == "reuse" else 1)):
                bad(name, value, "must be an integer >= " + ("0" if name == "reuse" else "1"))
        if self.min_iterations > self.max_subiterations:
            bad("min_iterations", self.min_iterations,
                f"must not exceed max_subiterations = {self.max_subiterations}")
        if not (isinstance(self.max_halvings, int) and 0 <= self.max_halvings <= 30):
            bad("max_halvings", self.max_halvings, "must be an integer in [0, 30]")
        if not (0.0 < self.relaxation <= 1.0):
            bad("relaxation", self.relaxation, "must lie in (0, 1]")

    #: names recorded in older run.json files -> today's field names
    RENAMED: ClassVar[dict] = {"max_iterations": "max_subiterations"}

    @classmethod
    def from_dict(cls, recorded: dict) -> "CouplingSettings":
        """The settings recorded in a run.json (``dataclasses.asdict`` of them), also one
        written before a field was renamed (:attr:`RENAMED`); ``floors`` back to a tuple."""
        values = {cls.RENAMED.get(k, k): v for k, v in recorded.items()}
        if values.get("floors") is not None:
            values["floors"] = tuple(values["floors"])
        return cls(**values)


@dataclass
class StepRecord:
    """Diagnostics of one accepted step."""

    t: float                    # end of the step, s
    h: float                    # s
    U: float                    # m/s
    iterations: int
    rejections: int             # rejected attempts before this step was accepted
    residuals: dict             # field -> final change (or residual) norm, RMS
    tips: dict                  # tip channel -> value at t
    lift: float                 # N


@dataclass
class CouplingStats:
    steps: int = 0
    iterations: int = 0
    rejections: int = 0
    max_iterations: int = 0
    seconds: dict = field(default_factory=lambda: {"aero": 0.0, "structure": 0.0,
                                                    "exchange": 0.0, "master": 0.0})


#: frequency of the v_z reference scale, Hz (the wing's flutter and LCO frequencies are
#: 15-45 Hz)
REFERENCE_FREQUENCY_HZ = 20.0


def reference_scales(thickness: float, U: float, rho_air: float) -> tuple[float, float, float]:
    """Physical scales of the transferred fields: u_z ~ h (m), v_z ~ h·2π·20 Hz (m/s),
    p ~ ½ρU² (Pa)."""
    return (float(thickness), float(thickness) * 2 * math.pi * REFERENCE_FREQUENCY_HZ,
            0.5 * float(rho_air) * float(U) ** 2)


class Coupling:
    """Implicit (or explicit) coupling of an aero and a structure participant.

    ``aero`` takes inputs ``U_inf``, ``uz``, ``vz`` and has outputs ``p``, ``lift``;
    ``structure`` takes ``p`` and has outputs ``uz``, ``vz``, ``az`` and the tip channels.
    Both carry N interface nodes in the same order. ``scales`` (u_z m, v_z m/s, p Pa)
    set the default absolute floors (see :class:`CouplingSettings`); change them with
    :meth:`set_scales` when the speed changes. ``external_pressure``: an optional
    ``f(t) -> Pa`` (scalar or (N,)) added to the structure's pressure input at the end of
    each step (the ramp's disturbance pulse; None or 0 adds nothing).

    What an experiment needs of it are methods: :meth:`start`, :meth:`set_scales`,
    :meth:`reset_acceleration`, :meth:`checkpoint` and :meth:`restore`.
    """

    def __init__(self, aero, structure, n_nodes: int, settings: CouplingSettings,
                 scales: tuple[float, float, float] = (1e-3, 1e-1, 1e2), *,
                 external_pressure=None) -> None:
        self.aero, self.structure, self.n = aero, structure, int(n_nodes)
        self.settings = settings
        n = self.n
        self._fields = (("uz", slice(0, n)), ("vz", slice(n, 2 * n)))
        self.accelerator = None
        if settings.method != "explicit":
            options = {"constant": {"relaxation": settings.relaxation},
                       "aitken": {"initial_omega": settings.relaxation},
                       "iqn-ils": {"initial_omega": settings.relaxation,
                                   "reuse": settings.reuse,
                                   "singularity_limit": settings.filter_limit},
                       }[settings.method]
            self.accelerator = make_accelerator(settings.method, self._fields, **options)
        self.set_scales(scales)
        self.predictor = TaylorPredictor(n, settings.predictor)
        self.stats = CouplingStats()
        self._clock = _Clock()
        self.external_pressure = external_pressure

    def set_scales(self, scales: tuple[float, float, float]) -> None:
        """The fields' reference scales (u_z m, v_z m/s, p Pa), for the default floors."""
        st = self.settings
        floors = st.floors if st.floors is not None else tuple(st.tol * s for s in scales)
        self.floors = floors
        # p is the aero's answer to the iterate x_k (aero first), p_k = F(x_k): under the
        # residual criterion the iterate's residual decides, and p's change between two
        # passes (which measures the previous pass's x_(k-1), one pass late) is reported
        self.test = ConvergenceTest(
            [FieldMeasure("uz", st.tol, floors[0], st.criterion),
             FieldMeasure("vz", st.tol, floors[1], st.criterion),
             FieldMeasure("p", st.tol, floors[2], "change",
                          decides=st.criterion == "change")],
            min_iterations=st.min_iterations,
            max_iterations=1 if st.method == "explicit" else st.max_subiterations)

    # ---------------------------------------------------------------------------------
    def start(self) -> None:
        """Take the predictor's history from the participants' current outputs."""
        s = self.structure
        self.predictor.reset_motion(s.get("uz"), s.get("vz"), s.get("az"), self.aero.get("p"))

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The arrays a resume needs: the predictor's accepted history (the quasi-Newton
        history is not kept: it is reset at every speed change, see
        :meth:`reset_acceleration`)."""
        return dict(self.predictor.to_arrays())

    def restore(self, arrays) -> None:
        """Take back a :meth:`checkpoint` (extra keys are ignored)."""
        self.predictor.load_arrays(arrays)

    def reset_acceleration(self) -> None:
        """Forget the quasi-Newton history (done at every speed change of a ramp, so that
        a resumed ramp repeats an uninterrupted one exactly)."""
        if self.accelerator is not None:
            self.accelerator.reset()

    def try_step(self, t: float, h: float, U: float):
        """One coupled step from ``t`` over ``h`` at speed ``U``.

        Returns ``(accepted, iterations, norms, outputs)``. When not accepted both
        participants are back at ``t`` (restored); when accepted they are at ``t + h``.
        A step is not accepted where a participant discards it or returns a non-finite
        value in any output the master reads (``norms["reason"]`` names the participant
        and the output). A participant that raises (an FMU call returning fmi2Error or
        fmi2Fatal, a stand-in's exception) raises :class:`ParticipantError`, after both
        participants were restored to ``t`` where they can be (its ``restored``).
        """
        clock, aero, structure, n = self._clock, self.aero, self.structure, self.n
        clock.start()
        saved: list = []                 # the tokens of the start of the step; None: freed
        try:
            for participant in (aero, structure):
                saved.append(_call(participant, "save", participant.save))
            x = np.concatenate(self.predictor.predict(h))
            # the first pass's change is measured against the prediction
            self.test.start_window(previous={"uz": x[:n], "vz": x[n:],
                                             "p": self.predictor.predict_pressure(h)})
            if self.accelerator is not None:
                self.accelerator.start_window()
            norms: dict = {}
            for k in range(1, self.test.max_iterations + 1):
                if k > 1:
                    clock.lap("master")
                    _call(aero, "restore", aero.restore, saved[0])
                    _call(structure, "restore", structure.restore, saved[1])
                    clock.lap("exchange")
                _call(aero, "inputs", aero.set_inputs, {"U_inf": U, "uz": x[:n], "vz": x[n:]})
                clock.lap("exchange")
                ok = _call(aero, "step", aero.advance, t, h)
                clock.lap("aero")
                if not ok:
                    return self._reject(saved, k, norms, f"{aero.name} discarded the step: "
                                        f"{_one_line(aero.last_message())}")
                p = _call(aero, "outputs", aero.get, "p")
                bad = _non_finite(aero, "p", p)
                if bad:
                    return self._reject(saved, k, norms, bad)
                load = self.external_pressure(t + h) if self.external_pressure else 0.0
                _call(structure, "inputs", structure.set_inputs,
                      {"p": p + load if np.any(load) else p})
                clock.lap("exchange")
                ok = _call(structure, "step", structure.advance, t, h)
                clock.lap("structure")
                if not ok:
                    return self._reject(saved, k, norms, f"{structure.name} discarded the "
                                        f"step: {_one_line(structure.last_message())}")
                motion = [_call(structure, "outputs", structure.get, f) for f in ("uz", "vz")]
                bad = _non_finite(structure, "uz", motion[0]) or _non_finite(
                    structure, "vz", motion[1])
                if bad:
                    return self._reject(saved, k, norms, bad)
                x_tilde = np.concatenate(motion)
                clock.lap("exchange")
                report = self.test.check({"uz": x_tilde[:n], "vz": x_tilde[n:], "p": p},
                                         inputs={"uz": x[:n], "vz": x[n:]})
                norms = report.norms()
                if report.reason == "non_finite":
                    return self._reject(saved, k, norms, "non-finite interface values")
                if self.accelerator is not None and np.isfinite(x_tilde).all():
                    # every pass feeds the quasi-Newton history, the converged one too
                    x_next = self.accelerator.update(x, x_tilde)
                clock.lap("master")
                if report.status == "converged" or self.settings.method == "explicit":
                    return self._accept(saved, h, k, norms, p, x_tilde)
                if report.status == "give_up":
                    return self._reject(saved, k, norms, f"not converged in {k} "
                                        f"subiterations")
                x = x_next
            raise AssertionError("unreachable: the test gives up at max_iterations")
        except ParticipantError as err:
            # back to the start of the step, unless saving or restoring was what failed
            err.t, err.h = t, h
            err.restored = err.action not in ("save", "restore") and len(saved) == 2 \
                and self._restore_quietly(saved)
            self._free(saved)
            raise
        except BaseException:
            self._free(saved)
            raise

    def _restore_quietly(self, saved) -> bool:
        """Both participants back to the start of the step; False where one fails."""
        for participant, token in zip((self.aero, self.structure), saved):
            try:
                participant.restore(token)
            except Exception as err:  # noqa: BLE001 - already failing: report the first error
                log.error("%s: could not be restored after the failed step: %s",
                          participant.name, _one_line(str(err)))
                return False
        return True

    def _free(self, saved) -> None:
        """Free the tokens not yet freed (a failing free is logged: the run's numbers do
        not depend on it)."""
        for i, (participant, token) in enumerate(zip((self.aero, self.structure), saved)):
            if token is None:
                continue
            saved[i] = None
            try:
                participant.free(token)
            except Exception as err:  # noqa: BLE001
                log.warning("%s: could not free a saved state: %s", participant.name,
                            _one_line(str(err)))

    def _accept(self, saved, h, k, norms, p, x_tilde):
        s, a = self.structure, self.aero
        outputs = {name: _call(s, "outputs", s.get, name) for name in TIP_CHANNELS}
        outputs["lift"] = _call(a, "outputs", a.get, "lift")
        az = _call(s, "outputs", s.get, "az")
        # a non-finite value in any output read is never accepted
        bad = _non_finite(s, "az", az) or next(filter(None, (
            _non_finite(a if name == "lift" else s, name, value)
            for name, value in outputs.items())), None)
        if bad:
            return self._reject(saved, k, norms, bad)
        self.predictor.accept(h, x_tilde[:self.n], x_tilde[self.n:], az, p)
        self._clock.lap("exchange")
        self._free(saved)
        if self.accelerator is not None:
            self.accelerator.end_window(accepted=True)
        st = self.stats
        st.steps += 1
        st.iterations += k
        st.max_iterations = max(st.max_iterations, k)
        self._clock.lap("master")
        self._clock.stop(st.seconds)
        return True, k, norms, outputs

    def _reject(self, saved, k, norms, reason):
        for participant, token in zip((self.aero, self.structure), saved):
            _call(participant, "restore", participant.restore, token)
        self._free(saved)
        if self.accelerator is not None:
            self.accelerator.end_window(accepted=False)
        self.stats.rejections += 1
        self.stats.iterations += k
        self._clock.lap("exchange")
        self._clock.stop(self.stats.seconds)
        log.info("step rejected after %d subiterations: %s", k, reason)
        return False, k, dict(norms, reason=reason), None


class _Clock:
    """Wall time split into named laps (aero, structure, exchange, master)."""

    def __init__(self) -> None:
        import time
        self._now = time.perf_counter
        self._laps: dict = {}
        self._t = 0.0

    def start(self) -> None:
        self._laps = {}
        self._t = self._now()

    def lap(self, name: str) -> None:
        t = self._now()
        self._laps[name] = self._laps.get(name, 0.0) + (t - self._t)
        self._t = t

    def stop(self, totals: dict) -> None:
        for name, seconds in self._laps.items():
            totals[name] = totals.get(name, 0.0) + seconds
        self._laps = {}


class CoupledRun:
    """The coupled time loop with step rejection, recording every accepted step.

    ``speed(t)`` gives U∞ (m/s) for the step starting at t. ``on_failure(t, norms)`` is
    called when the step cannot be reduced further, before :class:`CouplingError` is
    raised; it returns the path of the saved last accepted state (or None).
    ``after_step(record)``, optional, is called after every accepted step (e.g. VTU
    snapshots).

    An experiment drives it through methods: :meth:`step`, :meth:`run_until`,
    :meth:`take_records` (the accepted steps since the last call), :meth:`checkpoint`
    and :meth:`restore` (the time grid, the stall window and the coupling's arrays).
    """

    def __init__(self, coupling: Coupling, h0: float, t0: float = 0.0, on_failure=None,
                 after_step=None):
        self.coupling = coupling
        settings = coupling.settings
        self.grid = TimeGrid(t0, h0, settings.max_halvings, settings.grow_after)
        self.records: list[StepRecord] = []
        self.on_failure = on_failure
        self.after_step = after_step
        #: (t, h, reason) of the last rejected attempt, for the stall messages
        self._last_rejection: tuple | None = None
        self._recent_rejections: collections.deque = collections.deque(
            maxlen=settings.stall_window)
        self._recent_steps: collections.deque = collections.deque(
            maxlen=settings.stall_window)

    @property
    def t(self) -> float:
        return self.grid.t

    def take_records(self) -> list[StepRecord]:
        """The steps accepted since the last call, oldest first; the run keeps none."""
        records, self.records = self.records, []
        return records

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The arrays a resume needs, to hand back to :meth:`restore`: the coupling's
        (:meth:`Coupling.checkpoint`), the grid's position (``grid``: n, level, successes)
        and the stall window (``stall``: (2, k) step sizes and rejections)."""
        arrays = self.coupling.checkpoint()
        arrays["grid"] = self.grid.position()
        arrays["stall"] = np.array([list(self._recent_steps),
                                    list(self._recent_rejections)], dtype=float)
        return arrays

    def restore(self, arrays) -> None:
        """Continue from a :meth:`checkpoint` (the participants are restored by the
        caller). One written before the stall window was kept starts it empty."""
        self.coupling.restore(arrays)
        self.grid.set_position(arrays["grid"])
        self._recent_steps.clear()
        self._recent_rejections.clear()
        if "stall" in arrays:
            steps, rejections = np.asarray(arrays["stall"], float).reshape(2, -1)
            self._recent_steps.extend(float(h) for h in steps)
            self._recent_rejections.extend(int(r) for r in rejections)

    def step(self, U: float) -> StepRecord:
        """Advance one accepted step at speed U (rejecting and halving as needed)."""
        grid, coupling = self.grid, self.coupling
        rejections = 0
        first = None                  # (h, why) of the first rejected attempt
        while True:
            t, h = grid.t, grid.h
            try:
                accepted, k, norms, outputs = coupling.try_step(t, h, U)
            except ParticipantError as err:
                raise self._stopped(err) from err
            if accepted:
                self._check_stall(t, h, rejections, norms)
                grid.advance()
                record = StepRecord(t=grid.t, h=h, U=U, iterations=k, rejections=rejections,
                                    residuals={f: float(norms.get(f, math.nan))
                                               for f in FIELDS},
                                    tips={c: float(outputs[c]) for c in TIP_CHANNELS},
                                    lift=float(outputs["lift"]))
                self.records.append(record)
                if self.after_step is not None:
                    self.after_step(record)
                return record
            rejections += 1
            why = norms.get("reason", "failed")
            self._last_rejection = (t, h, why)
            if first is None:
                first = (h, why)
            if not grid.halve():
                saved = self.on_failure(t, norms) if self.on_failure else None
                fields = ", ".join(f"{f} {norms[f]:.3g}" for f in FIELDS if f in norms)
                # the first failure is the cause where the smaller steps fail otherwise
                # (a lattice limit, say, that only the halving ran into): another
                # participant or kind of failure, the text before its first colon
                other = first[1].split(":", 1)[0] != why.split(":", 1)[0]
                cause = (f"; the first attempt (h = {first[0]:.3g} s) failed because "
                         f"{first[1]}" if other else "")
                raise CouplingError(
                    f"coupled step at t = {t:.9g} s cannot be completed: the step was "
                    f"halved {grid.max_halvings} times to {h:.3g} s and still "
                    f"{why}{cause}; last residuals: {fields or 'none'}; "
                    f"last accepted state saved in {saved or '(not saved)'}")
            log.info("t = %.6g s: retrying with h = %.3g s", t, grid.h)

    def _stopped(self, err: "ParticipantError") -> CouplingError:
        """The error that ends the run where a participant raised in a step (no retry);
        the last accepted state is saved (``on_failure``) where both participants are
        back at it."""
        if err.restored:
            saved = self.on_failure(err.t, {}) if self.on_failure else None
            where = f"last accepted state saved in {saved or '(not saved)'}"
        else:
            where = ("last accepted state not saved (the participants could not be "
                     "brought back to it)")
        return CouplingError(f"coupled step at t = {err.t:.9g} s (h = {err.h:.3g} s) "
                             f"failed: {err}; {where}")

    def _check_stall(self, t: float, h: float, rejections: int, norms: dict) -> None:
        recent, steps = self._recent_rejections, self._recent_steps
        recent.append(rejections)
        steps.append(h)
        settings = self.coupling.settings
        limit = settings.stall_limit
        full = self.grid.h0 * steps.maxlen
        if len(steps) == steps.maxlen and sum(steps) * settings.stall_slowdown < full:
            saved = self.on_failure(t, norms) if self.on_failure else None
            raise CouplingError(
                f"coupled run stalled at t = {t:.9g} s: the last {len(steps)} accepted "
                f"steps advanced {sum(steps):.3g} s, under 1/{settings.stall_slowdown} of "
                f"{full:.3g} s at the full step ({sum(recent)} rejected attempts among "
                f"them); {self._refusal()}; last accepted state saved in "
                f"{saved or '(not saved)'}")
        if sum(recent) >= limit:
            saved = self.on_failure(t, norms) if self.on_failure else None
            raise CouplingError(
                f"coupled run stalled at t = {t:.9g} s: {sum(recent)} rejected attempts "
                f"within the last {len(recent)} accepted steps (limit {limit}), now at "
                f"h = {h:.3g} s; {self._refusal()}; last accepted state saved in "
                f"{saved or '(not saved)'}")

    def _refusal(self) -> str:
        """What the stall messages say of the steps refused: the last reason."""
        last = self._last_rejection
        if last is None:
            return "an FMU keeps refusing steps (see its log)"
        t, h, why = last
        return f"the last refused attempt (t = {t:.9g} s, h = {h:.3g} s): {why}"

    def run_until(self, t_end: float, speed) -> None:
        """Step until t >= t_end - δ/2 (steps are never cut to hit t_end exactly)."""
        half_tick = 0.5 * self.grid.h0 / self.grid.unit
        while self.grid.t < t_end - half_tick:
            self.step(speed(self.grid.t))
