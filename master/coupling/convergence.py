"""Convergence of the coupling subiterations: one measure per transferred field.

Each transferred field (u_z, v_z, p, ...) has its own :class:`FieldMeasure`, and a
:class:`ConvergenceTest` requires all of them to pass (as preCICE combines its measures
and Kratos CoSimulation's ``and`` criterion does). A measure is one of

- ``"change"``: ``||y_k - y_{k-1}||``, the change of the field's values between two
  successive subiterations: the criterion of Attar, Dowell & White ("Modeling Delta Wing
  Limit-Cycle Oscillations Using a High-Fidelity Structural Model", Journal of Aircraft),
  whose subiterations continue until every transferred quantity changes by less than a
  tolerance between two successive iterations. It needs two subiterations of a window;
- ``"residual"``: ``||y_k - x_k||``, the fixed-point residual of an iterated field, the
  output ``y_k`` of a pass against the input ``x_k`` that produced it.

Both pass when ``norm <= max(rel_tol * ||y_k||, abs_floor)``. The norm is the RMS over the
field's entries, ``||a|| = sqrt(mean(a**2))``: relative tests are unchanged by that choice
(both sides scale alike), and the absolute floor becomes a per-entry quantity in the
field's own unit (e.g. 1e-9 m) that means the same whatever the mesh size, where a 2-norm
floor would tighten as the mesh is refined. The floor decides fields whose values are
(near) zero, e.g. a wing at rest at zero incidence, where a relative test alone never
passes.

Usage per window::

    test.start_window()
    report = test.check({"uz": uz, "vz": vz, "p": p}, inputs={"uz": uz_in, "vz": vz_in})
    report.status   # "converged", "continue" or "give_up"
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from master.errors import AefmuError

KINDS = ("change", "residual")
STATUSES = ("converged", "continue", "give_up")


class ConvergenceSetupError(AefmuError, ValueError):
    """A convergence measure or test built with a bad value, or fed malformed values."""


def rms(a: np.ndarray) -> float:
    """Root mean square of the entries of a (0 for an empty array)."""
    return math.sqrt(float(np.dot(a, a)) / a.size) if a.size else 0.0


def _finite_number(name: str, value, lo: float, strict: bool) -> float:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and (value > lo if strict else value >= lo)
    if not ok:
        raise ConvergenceSetupError(
            f"{name} = {value!r}: must be a finite number {'>' if strict else '>='} {lo}")
    return float(value)


def _integer(name: str, value, lo: int) -> int:
    if not (isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= lo):
        raise ConvergenceSetupError(f"{name} = {value!r}: must be an integer >= {lo}")
    return int(value)


@dataclass(frozen=True)
class FieldMeasure:
    """The convergence measure of one transferred field.

    name : the field's name (key of the values given to :meth:`ConvergenceTest.check`).
    rel_tol : relative tolerance, > 0 (the user's ``--tol``).
    abs_floor : absolute floor of the RMS norm, >= 0, in the field's unit.
    kind : ``"change"`` (between two successive subiterations) or ``"residual"``.
    decides : whether the field must pass for the subiterations to converge (True), or is
        only reported (False).
    """

    name: str
    rel_tol: float
    abs_floor: float = 0.0
    kind: str = "change"
    decides: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ConvergenceSetupError(f"name = {self.name!r}: must be a non-empty string")
        _finite_number(f"{self.name}: rel_tol", self.rel_tol, 0.0, strict=True)
        _finite_number(f"{self.name}: abs_floor", self.abs_floor, 0.0, strict=False)
        if self.kind not in KINDS:
            raise ConvergenceSetupError(f"{self.name}: kind = {self.kind!r}: must be one of "
                                        f"{', '.join(KINDS)}")

    def evaluate(self, value: np.ndarray, reference: np.ndarray | None) -> "FieldReport":
        """Judge ``value`` against ``reference`` (previous value, or input for a residual).

        value, reference : (n_f,) arrays. ``reference=None`` (no previous subiteration
        for a ``change`` measure) gives a NaN norm that does not pass.
        """
        magnitude = rms(value)
        threshold = max(self.rel_tol * magnitude, self.abs_floor)
        if reference is None:
            norm = math.nan
        else:
            norm = rms(value - reference)
        if math.isnan(norm):
            ratio, passed = math.nan, False
        elif threshold > 0.0:
            ratio = norm / threshold
            passed = norm <= threshold
        else:  # zero field with no floor: only an exact repeat passes
            ratio = 0.0 if norm == 0.0 else math.inf
            passed = norm == 0.0
        return FieldReport(self.name, self.kind, norm, magnitude, threshold, ratio, passed)


@dataclass(frozen=True)
class FieldReport:
    """One field's verdict in one subiteration.

    norm : RMS of the change or residual (NaN when not yet available).
    magnitude : RMS of the field's values.
    threshold : max(rel_tol * magnitude, abs_floor).
    ratio : norm / threshold (passes when <= 1; NaN when not available).
    """

    name: str
    kind: str
    norm: float
    magnitude: float
    threshold: float
    ratio: float
    passed: bool


@dataclass(frozen=True)
class ConvergenceReport:
    """The verdict of one subiteration over all fields.

    iteration : 1-based subiteration count within the window.
    status : ``"converged"`` (every deciding field passes and at least ``min_iterations``
        done), ``"give_up"`` (``max_iterations`` reached without it, or non-finite
        values) or ``"continue"``.
    reason : for ``give_up``, ``"max_iterations"`` or ``"non_finite"``; else "".
    fields : one :class:`FieldReport` per measure, in the test's order.
    """

    iteration: int
    status: str
    reason: str
    fields: tuple[FieldReport, ...]

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def all_passed(self) -> bool:
        return all(f.passed for f in self.fields)

    def norms(self) -> dict[str, float]:
        """Field name -> RMS norm of its change or residual."""
        return {f.name: f.norm for f in self.fields}

    def ratios(self) -> dict[str, float]:
        """Field name -> norm / threshold."""
        return {f.name: f.ratio for f in self.fields}

    def as_dict(self) -> dict:
        """Plain dict for the per-step diagnostics."""
        return {"iteration": self.iteration, "status": self.status, "reason": self.reason,
                "fields": {f.name: {"kind": f.kind, "norm": f.norm, "ratio": f.ratio,
                                    "threshold": f.threshold, "passed": f.passed}
                           for f in self.fields}}


class ConvergenceTest:
    """All-of combination of per-field measures, with a minimum and maximum count.

    measures : one :class:`FieldMeasure` per field (unique names), at least one.
    min_iterations : subiterations before ``converged`` may be said, >= 1.
    max_iterations : subiterations after which ``give_up`` is said, >= min_iterations.
    """

    def __init__(self, measures: Sequence[FieldMeasure], min_iterations: int = 1,
                 max_iterations: int = 50):
        measures = tuple(measures)
        if not measures:
            raise ConvergenceSetupError("measures is empty: give one FieldMeasure per field")
        for m in measures:
            if not isinstance(m, FieldMeasure):
                raise ConvergenceSetupError(f"measure {m!r} is not a FieldMeasure")
        if not any(m.decides for m in measures):
            raise ConvergenceSetupError("no measure decides: at least one field must pass")
        names = [m.name for m in measures]
        if len(set(names)) != len(names):
            raise ConvergenceSetupError(f"measure names {names!r} must be unique")
        self.measures = measures
        self.min_iterations = _integer("min_iterations", min_iterations, 1)
        self.max_iterations = _integer("max_iterations", max_iterations, 1)
        if self.max_iterations < self.min_iterations:
            raise ConvergenceSetupError(
                f"max_iterations = {max_iterations!r}: must be >= min_iterations = "
                f"{min_iterations!r}")
        self.iteration = 0
        self._previous: dict[str, np.ndarray] = {}

    def start_window(self, previous: Mapping[str, np.ndarray] | None = None) -> None:
        """Forget the previous subiterations (a new step or a retry of one).

        ``previous`` (field -> values) stands in for the subiteration before the first:
        the coupling passes its prediction, so that the first pass's change is measured
        against the predicted values and a well-predicted step can converge in one pass.
        """
        self.iteration = 0
        self._previous = {} if previous is None else {
            name: self._vector(f"previous[{name!r}]", v, name).copy()
            for name, v in previous.items()}

    def check(self, values: Mapping[str, np.ndarray],
              inputs: Mapping[str, np.ndarray] | None = None) -> ConvergenceReport:
        """Judge this subiteration.

        values : field name -> (n_f,) values produced by this pass (every measured field;
            other keys are ignored).
        inputs : field name -> (n_f,) input of this pass, for ``residual`` measures.
        """
        arrays, references = {}, {}
        for m in self.measures:
            if m.name not in values:
                raise ConvergenceSetupError(f"values has no field {m.name!r} "
                                            f"(given: {sorted(values)})")
            y = self._vector(f"values[{m.name!r}]", values[m.name], m.name)
            arrays[m.name] = y
            if m.kind == "residual":
                if inputs is None or m.name not in inputs:
                    raise ConvergenceSetupError(
                        f"field {m.name!r} has a residual measure: give inputs[{m.name!r}]")
                x = self._vector(f"inputs[{m.name!r}]", inputs[m.name], m.name, y.shape)
                references[m.name] = x
            else:
                references[m.name] = self._previous.get(m.name)
        self.iteration += 1
        self._previous = {name: y.copy() for name, y in arrays.items()}
        finite = all(np.all(np.isfinite(a)) for a in arrays.values()) and all(
            np.all(np.isfinite(r)) for r in references.values() if r is not None)
        if not finite:
            reports = tuple(FieldReport(m.name, m.kind, math.nan, math.nan, math.nan,
                                        math.nan, False) for m in self.measures)
            return ConvergenceReport(self.iteration, "give_up", "non_finite", reports)
        reports = tuple(m.evaluate(arrays[m.name], references[m.name]) for m in self.measures)
        passed = all(r.passed for r, m in zip(reports, self.measures) if m.decides)
        if passed and self.iteration >= self.min_iterations:
            status, reason = "converged", ""
        elif self.iteration >= self.max_iterations:
            status, reason = "give_up", "max_iterations"
        else:
            status, reason = "continue", ""
        return ConvergenceReport(self.iteration, status, reason, reports)

    def _vector(self, label: str, v, name: str, shape: tuple | None = None) -> np.ndarray:
        a = np.asarray(v, dtype=float)
        if a.ndim != 1:
            raise ConvergenceSetupError(f"{label} has shape {a.shape}: must be 1-D")
        expected = shape if shape is not None else (
            self._previous[name].shape if name in self._previous else None)
        if expected is not None and a.shape != expected:
            raise ConvergenceSetupError(f"{label} has shape {a.shape}, expected {expected}")
        return a
