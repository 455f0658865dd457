"""Branch tracking and crossings (master/flutter/tracking.py): crossings interpolated in the
growth rate, the primary branch, and a branch's continuity by MAC or by isolation."""

import numpy as np

from master.flutter.tracking import SpeedPoint, _solve_branches, all_crossings, primary_branch


def test_crossings_are_interpolated_growth_rate_zeros():
    pts = [SpeedPoint(U=U, z=np.exp(np.array([g, -1.0]) * 1e-3 + 1j * 0.1), vectors=None,
                         shapes=None, structure=None, residual=0.0, dt=1e-3)
           for U, g in ((10.0, -2.0), (12.0, 2.0), (14.0, -1.0))]
    c = all_crossings(pts)
    assert [(x["branch"], x["direction"]) for x in c] == [(1, 1), (1, -1)]
    np.testing.assert_allclose([x["U"] for x in c], [11.0, 12.0 + 2 * 2 / 3])
    np.testing.assert_allclose(c[0]["frequency_hz"], 0.1 / (2 * np.pi * 1e-3))



def test_primary_branch_is_the_one_that_becomes_most_unstable():
    # branch 1: a near-neutral 90 Hz branch that crosses first (growth +-0.5 1/s); branch
    # 2: a 15 Hz branch that crosses later and becomes strongly unstable (growth 30 1/s)
    dt = 5e-4
    rows = ((10.0, -0.5, -20.0), (12.0, 0.5, -10.0), (14.0, 0.4, 10.0), (16.0, 0.3, 30.0))
    w = 2 * np.pi * np.array([90.0, 15.0])
    pts = [SpeedPoint(U=U, z=np.exp((np.array([g1, g2]) + 1j * w) * dt), vectors=None,
                         shapes=None, structure=None, residual=0.0, dt=dt)
           for U, g1, g2 in rows]
    c = all_crossings(pts)
    assert [x["branch"] for x in c] == [1, 2]           # the weak branch crosses first
    assert primary_branch(pts, c) == 1                # index 1: the 15 Hz branch
    np.testing.assert_allclose(c[1]["U"], 13.0)


class _StandInSystem:
    """What _solve_branches asks of an AeroelasticSystem: solve_eigen and s.physical."""

    def __init__(self, solutions):
        self.solutions, self.failure = solutions, ""
        self.s = type("S", (), {"n_modes": 4, "physical": staticmethod(lambda q: q)})()

    def solve_eigen(self, z0, aero_scale=1.0):
        z, x = self.solutions[complex(z0)]
        return z, np.asarray(x, complex), 0.0


def test_branch_tracking_accepts_an_isolated_branch_whose_shape_changed():
    guesses = [0.99 + 0.05j, 0.9 + 0.4j, 0.5 + 0.8j, 0.1 + 0.99j]
    previous = np.eye(4, dtype=complex)
    # branch 1 keeps its shape; branch 2's shape turns away (MAC 0) but its eigenvalue
    # moves by 1e-5, far less than 0.1 of its 0.5 distance to the nearest other guess
    solutions = {complex(guesses[0]): (guesses[0] + 1e-6, previous[0]),
                 complex(guesses[1]): (guesses[1] + 1e-5, previous[3]),
                 complex(guesses[2]): (guesses[2], previous[2]),
                 complex(guesses[3]): (guesses[3], previous[3])}
    out = _solve_branches(_StandInSystem(solutions), guesses, previous)
    assert out is not None and out[0][1] == guesses[1] + 1e-5
    # the same shape change with a neighbour close by (a possible swap) is refused
    close = [guesses[0], guesses[0] + 2e-4, guesses[2], guesses[3]]
    solutions = {complex(close[0]): (close[0], previous[0]),
                 complex(close[1]): (close[1] + 1e-4, previous[3]),
                 complex(close[2]): (close[2], previous[2]),
                 complex(close[3]): (close[3], previous[3])}
    system = _StandInSystem(solutions)
    assert _solve_branches(system, close, previous) is None
    assert system.failure == "branch 2 changed shape (MAC 0.000 < 0.6)"
