"""One word for a mode shape: the labels of the flutter analysis's modal bases and of
``aefmu modes``."""

from __future__ import annotations

import numpy as np


def describe_mode(shape: np.ndarray) -> str:
    """One word for a mode shape (n_nodes, 6).

    ``in-plane`` where in-plane translation dominates; otherwise by the slope energy:
    ``bending`` where the spanwise slope (rx = dw/dy) holds over twice the chordwise one
    (ry = -dw/dx), ``torsion`` where the chordwise slope holds over twice the spanwise
    one, ``mixed`` between.
    """
    translation = np.sum(shape[:, :3] ** 2)
    if np.sum(shape[:, :2] ** 2) > 0.5 * translation:
        return "in-plane"
    spanwise, chordwise = np.sum(shape[:, 3] ** 2), np.sum(shape[:, 4] ** 2)
    if spanwise > 2 * chordwise:
        return "bending"
    if chordwise > 2 * spanwise:
        return "torsion"
    return "mixed"
