"""One word for a mode shape (master/flutter/shapes.py)."""

import numpy as np
import pytest

from master.flutter.shapes import describe_mode


def _shape(ux=0.0, uz=1.0, rx=0.0, ry=0.0, n=5):
    """A shape (n, 6) with the same amplitudes at every node."""
    shape = np.zeros((n, 6))
    shape[:, 0], shape[:, 2], shape[:, 3], shape[:, 4] = ux, uz, rx, ry
    return shape


@pytest.mark.parametrize("amplitudes, word", [
    ({"rx": 1.0, "ry": 0.1}, "bending"),
    ({"rx": 0.1, "ry": 1.0}, "torsion"),
    ({"rx": 1.0, "ry": 0.9}, "mixed"),
    ({"ux": 2.0, "uz": 1.0, "rx": 1.0}, "in-plane"),
    ({"ux": 0.9, "uz": 1.0, "rx": 1.0}, "bending"),      # in-plane below half the translation
])
def test_the_word_follows_the_dominant_motion(amplitudes, word):
    assert describe_mode(_shape(**amplitudes)) == word


def test_the_thresholds_are_twice_the_other_slope():
    # slope energies (squares) 2.25 and 2.1 against 1 (above twice), 1.82 (below)
    assert describe_mode(_shape(rx=1.5, ry=1.0)) == "bending"
    assert describe_mode(_shape(rx=1.35, ry=1.0)) == "mixed"
    assert describe_mode(_shape(rx=1.0, ry=1.45)) == "torsion"
    assert describe_mode(_shape(rx=1.0, ry=1.35)) == "mixed"
