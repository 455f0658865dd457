"""The coupling's drift-free time grid: t = t0 + n·δ with δ = h0 / 2**max_halvings and n
an integer, so no rounding accumulates over a run; the current step h0 / 2**level is
halved after a rejection and doubled back after ``grow_after`` successes, on a multiple
of the larger step."""

from __future__ import annotations

import math

import numpy as np

from master.errors import CouplingError


class TimeGrid:
    """Drift-free time: t = t0 + n·δ with δ = h0 / 2**max_halvings and n an integer."""

    def __init__(self, t0: float, h0: float, max_halvings: int, grow_after: int = 8) -> None:
        if not (math.isfinite(h0) and h0 > 0.0):
            raise CouplingError(f"step = {h0!r}: must be finite and > 0 (s)")
        self.t0, self.h0, self.max_halvings = float(t0), float(h0), int(max_halvings)
        self.grow_after = int(grow_after)
        self.unit = 1 << self.max_halvings      # ticks in one full step
        self.n = 0                               # ticks since t0
        self.level = 0                           # current step = h0 / 2**level
        self.successes = 0

    @property
    def t(self) -> float:
        return self.t0 + self.n * (self.h0 / self.unit)

    @property
    def h(self) -> float:
        return self.h0 / (1 << self.level)

    def time_at(self, n: int) -> float:
        return self.t0 + n * (self.h0 / self.unit)

    def ticks(self) -> int:
        return self.unit >> self.level

    def advance(self) -> None:
        self.n += self.ticks()
        self.successes += 1
        if self.level and self.successes >= self.grow_after \
                and self.n % (self.unit >> (self.level - 1)) == 0:
            self.level -= 1
            self.successes = 0

    def halve(self) -> bool:
        if self.level >= self.max_halvings:
            return False
        self.level += 1
        self.successes = 0
        return True

    # checkpoints --------------------------------------------------------------------------
    def position(self) -> np.ndarray:
        """(n, level, successes) as int64 (3,): what a resume needs of the grid."""
        return np.array([self.n, self.level, self.successes], dtype=np.int64)

    def set_position(self, position) -> None:
        """Go back to a :meth:`position`."""
        n, level, successes = (int(x) for x in np.asarray(position).reshape(-1))
        if not 0 <= level <= self.max_halvings or n < 0 or successes < 0:
            raise CouplingError(f"time grid position {(n, level, successes)}: outside this "
                                f"grid (level 0..{self.max_halvings}, n and successes >= 0)")
        self.n, self.level, self.successes = n, level, successes
