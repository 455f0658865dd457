"""The interface-update (acceleration) interface, its errors and the per-field scaling.

An accelerator turns one Gauss-Seidel pass of the coupled problem into the next interface
guess. The coupling loop owns everything else (convergence, rollback, step size); an
accelerator knows nothing of FMI, of convergence measures or of time.

Protocol, per time window (macro step)::

    accelerator.start_window()
    for k in 0, 1, ...:
        x_tilde = S(F(x))                       # one pass: aero, then structure
        x_next = accelerator.update(x, x_tilde)  # call it on every pass, even the last
        if converged:
            accelerator.end_window(accepted=True)  # or False if the step is rejected
            break
        x = x_next                               # restore both solvers, retry with x_next

Calling :meth:`Accelerator.update` on the pass that converges (and discarding its
``x_next``) lets a quasi-Newton scheme keep that pass's secant pair for the next windows.
"""

from __future__ import annotations

import logging
import math
import numbers
from abc import ABC, abstractmethod
from typing import Mapping, Sequence

import numpy as np

from master.errors import AefmuError

logger = logging.getLogger(__name__)

Fields = Sequence[tuple[str, slice]]


class AccelerationError(AefmuError, ValueError):
    """A bad option, field layout or interface vector given to an accelerator."""


class AccelerationUsageError(AefmuError, RuntimeError):
    """The accelerator's window protocol was broken (e.g. ``update`` outside a window)."""


def field_slices(sizes: Sequence[tuple[str, int]]) -> tuple[tuple[str, slice], ...]:
    """Contiguous field layout from ``[(name, n_entries), ...]``, in that order.

    Example: ``field_slices([("uz", 614), ("vz", 614)])`` gives
    ``(("uz", slice(0, 614)), ("vz", slice(614, 1228)))``.
    """
    out, start = [], 0
    for name, n in sizes:
        if not (isinstance(n, numbers.Integral) and not isinstance(n, bool) and n >= 1):
            raise AccelerationError(f"field {name!r}: size = {n!r}, must be an integer >= 1")
        out.append((name, slice(start, start + int(n))))
        start += int(n)
    return validate_fields(out)


def validate_fields(fields: Fields) -> tuple[tuple[str, slice], ...]:
    """Check that ``fields`` partitions ``[0, n)`` into named contiguous slices.

    Each entry is ``(name, slice(start, stop))`` with integer bounds, step 1 or None; the
    slices follow each other without gap or overlap starting at 0. Returns them as a tuple.
    """
    try:
        items = [(name, sl) for name, sl in fields]
    except (TypeError, ValueError):
        raise AccelerationError(
            f"fields = {fields!r}: must be a sequence of (name, slice) pairs") from None
    if not items:
        raise AccelerationError("fields is empty: give at least one (name, slice) pair")
    names = [name for name, _ in items]
    if len(set(names)) != len(names):
        raise AccelerationError(f"field names {names!r} must be unique")
    expected_start = 0
    for name, sl in items:
        if not (isinstance(name, str) and name):
            raise AccelerationError(f"field name {name!r}: must be a non-empty string")
        if not isinstance(sl, slice):
            raise AccelerationError(f"field {name!r}: {sl!r} is not a slice")
        ok = (isinstance(sl.start, numbers.Integral) and isinstance(sl.stop, numbers.Integral)
              and sl.step in (None, 1))
        if not ok or sl.start != expected_start or sl.stop <= sl.start:
            raise AccelerationError(
                f"field {name!r}: slice {sl!r} must be slice({expected_start}, stop) with "
                f"integer stop > {expected_start} (fields are contiguous, in order, from 0)")
        expected_start = int(sl.stop)
    return tuple((name, slice(int(sl.start), int(sl.stop))) for name, sl in items)


def check_real(option: str, value, lo: float, hi: float, lo_open: bool = True,
               hi_open: bool = False) -> float:
    """``value`` as a float inside the interval (lo, hi] (openness per flags), else raise."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    ok = ok and math.isfinite(value)
    ok = ok and (value > lo if lo_open else value >= lo)
    ok = ok and (value < hi if hi_open else value <= hi)
    if not ok:
        interval = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
        raise AccelerationError(f"{option} = {value!r}: must be a finite number in {interval}")
    return float(value)


def check_integer(option: str, value, lo: int) -> int:
    """``value`` as an int >= lo, else raise."""
    if not (isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= lo):
        raise AccelerationError(f"{option} = {value!r}: must be an integer >= {lo}")
    return int(value)


class FieldScaling:
    """Diagonal preconditioner: one weight per field, applied to residuals before any norm.

    The interface mixes fields of different units (u_z in m, v_z in m/s): an unscaled
    least-squares problem or dot product is dominated by whichever field has the largest
    numbers. Each field's entries are multiplied by ``1 / scale_f``.

    ``scaling``:

    - ``"residual"``: ``scale_f`` = RMS of the field's residual at the first pass of a
      window (see :meth:`from_residual`). Only the ratios between the fields' scales
      matter, so the scales are refreshed only when those ratios move by more than
      ``REFRESH_RATIO`` (a QR built on the old ones stays valid otherwise). A field whose
      residual is exactly zero keeps its previous scale (1.0 before any is known);
    - ``"none"``: all scales 1;
    - a mapping ``{field name: typical magnitude}`` (every field, each finite and > 0):
      fixed scales.
    """

    KINDS = ("residual", "none")
    # refresh "residual" scales when their ratios change by more than this factor: the
    # least-squares solution barely changes within it, and each refresh costs a new QR
    REFRESH_RATIO = 2.0

    def __init__(self, fields: Fields, scaling: str | Mapping[str, float] = "residual"):
        self.fields = validate_fields(fields)
        self.size = self.fields[-1][1].stop
        names = [name for name, _ in self.fields]
        if isinstance(scaling, str):
            if scaling not in self.KINDS:
                raise AccelerationError(
                    f"scaling = {scaling!r}: must be one of {', '.join(map(repr, self.KINDS))} "
                    f"or a mapping from each field name ({', '.join(names)}) to a scale > 0")
            self.kind = scaling
            scales = np.ones(len(names))
        elif isinstance(scaling, Mapping):
            if set(scaling) != set(names):
                raise AccelerationError(
                    f"scaling keys {sorted(scaling)!r}: must be exactly the field names "
                    f"{names!r}")
            scales = np.array([check_real(f"scaling[{name!r}]", scaling[name], 0.0, math.inf,
                                          hi_open=True) for name in names])
            self.kind = "fixed"
        else:
            raise AccelerationError(f"scaling = {scaling!r}: must be 'residual', 'none' or a "
                                    "mapping from field name to scale")
        self._scales = scales
        self.weights = self._expand(scales)
        self._known = False

    def _expand(self, scales: np.ndarray) -> np.ndarray:
        """Per-entry weights (n,) from per-field scales (n_fields,)."""
        counts = [sl.stop - sl.start for _, sl in self.fields]
        return np.repeat(1.0 / scales, counts)

    @property
    def scales(self) -> dict[str, float]:
        """Current scale of each field (its unit's typical magnitude)."""
        return {name: float(s) for (name, _), s in zip(self.fields, self._scales)}

    def from_residual(self, residual: np.ndarray) -> bool:
        """Update ``"residual"`` scales from a first-pass residual (n,); True if changed.

        The first call sets them; later calls only when the ratio between two fields'
        scales has moved by more than ``REFRESH_RATIO``.
        """
        if self.kind != "residual":
            return False
        new = self._scales.copy()
        for i, (name, sl) in enumerate(self.fields):
            rms = math.sqrt(float(np.dot(residual[sl], residual[sl])) / (sl.stop - sl.start))
            if rms > 0.0:
                new[i] = rms
            else:
                logger.debug("field %s: zero first-pass residual, keeping scale %g",
                             name, new[i])
        if self._known:
            change = new / self._scales
            if change.max() <= self.REFRESH_RATIO * change.min():
                return False
        self._known = True
        if np.array_equal(new, self._scales):
            return False
        self._scales = new
        self.weights = self._expand(new)
        return True

    def save(self) -> tuple:
        """The current scales, for :meth:`restore` (e.g. when a window is rejected)."""
        return self._scales.copy(), self._known

    def restore(self, saved: tuple) -> bool:
        """Return to scales from :meth:`save`; True if they differ from the current ones."""
        scales, known = saved
        changed = not np.array_equal(scales, self._scales)
        self._scales, self._known = scales.copy(), known
        if changed:
            self.weights = self._expand(self._scales)
        return changed

    def reset(self) -> None:
        """Back to unit scales for ``"residual"`` (fixed scales stay)."""
        self._known = False
        if self.kind == "residual":
            self._scales = np.ones(len(self.fields))
            self.weights = self._expand(self._scales)


class Accelerator(ABC):
    """Base of every interface-update scheme; see the module docstring for the protocol.

    Diagnostics after each :meth:`update`:

    - ``iterations``: passes seen in the current window;
    - ``last_relaxation``: the relaxation factor used by the last update, or None for a
      quasi-Newton step;
    - ``columns``: secant columns in use (0 for relaxation schemes);
    - ``dropped_columns``: columns the filter dropped in the current window (0 if none).
    """

    method: str = ""

    def __init__(self, fields: Fields):
        self.fields = validate_fields(fields)
        self.size = self.fields[-1][1].stop
        self._in_window = False
        self.iterations = 0
        self.last_relaxation: float | None = None
        self.columns = 0
        self.dropped_columns = 0

    # ----------------------------------------------------------------- protocol
    def start_window(self) -> None:
        """Open a time window (a macro step or a retry of one)."""
        if self._in_window:
            raise AccelerationUsageError(
                "start_window() called twice: close the window with end_window() first")
        self._in_window = True
        self.iterations = 0
        self.dropped_columns = 0
        self._start_window()

    def update(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        """Next interface guess from the pass ``x -> x_tilde = S(F(x))``.

        x, x_tilde: (n,) interface vectors, the fields concatenated as in ``fields``.
        Neither input is modified or kept by reference. Returns a new (n,) array.
        """
        if not self._in_window:
            raise AccelerationUsageError("update() outside a window: call start_window()")
        x = self._checked("x", x)
        x_tilde = self._checked("x_tilde", x_tilde)
        x_next = self._update(x, x_tilde)
        self.iterations += 1
        if not np.all(np.isfinite(x_next)):
            raise AccelerationError(
                f"{self.method}: the update is not finite (iteration {self.iterations})")
        return x_next

    def end_window(self, accepted: bool) -> None:
        """Close the window: ``accepted`` keeps what it learnt, otherwise it is discarded."""
        if not self._in_window:
            raise AccelerationUsageError("end_window() without start_window()")
        self._in_window = False
        self._end_window(bool(accepted))

    def reset(self) -> None:
        """Forget every window (as if newly built); closes an open window."""
        self._in_window = False
        self.iterations = 0
        self.last_relaxation = None
        self.columns = 0
        self.dropped_columns = 0
        self._reset()

    def diagnostics(self) -> dict:
        """The per-pass diagnostics as a plain dict (for the per-step records)."""
        return {"method": self.method, "iterations": self.iterations,
                "relaxation": self.last_relaxation, "columns": self.columns,
                "dropped_columns": self.dropped_columns}

    # ----------------------------------------------------------------- helpers
    def _checked(self, name: str, v) -> np.ndarray:
        a = np.asarray(v, dtype=float)
        if a.shape != (self.size,):
            raise AccelerationError(
                f"{name} has shape {a.shape}, expected ({self.size},) for fields "
                f"{[f for f, _ in self.fields]}")
        if not np.all(np.isfinite(a)):
            bad = [f for f, sl in self.fields if not np.all(np.isfinite(a[sl]))]
            raise AccelerationError(f"{name} has non-finite entries in field(s) {bad}")
        return a

    # ----------------------------------------------------------------- to implement
    def _start_window(self) -> None:
        """Hook: a window opens."""

    @abstractmethod
    def _update(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        """Hook: return a new array; never write into x or x_tilde."""

    def _end_window(self, accepted: bool) -> None:
        """Hook: a window closes."""

    def _reset(self) -> None:
        """Hook: forget everything."""
