"""The analytic references of the signal tests (tests/synthetic.py), checked: the closed
form of the Stuart–Landau oscillator against scipy's solve_ivp."""

from __future__ import annotations

import numpy as np

from synthetic import SL, SL_R, stuart_landau


def test_stuart_landau_closed_form_matches_numerical_integration():
    from scipy.integrate import solve_ivp

    s, l, c, om = SL["sigma"], SL["l"], SL["c"], SL["omega"]

    def rhs(_, u):
        z = u[0] + 1j * u[1]
        dz = (s + 1j * om) * z - (l + 1j * c) * abs(z) ** 2 * z
        return [dz.real, dz.imag]

    t = np.linspace(0.0, 8.0, 401)
    r0 = 1e-3 * SL_R
    sol = solve_ivp(rhs, (0.0, 8.0), [r0, 0.0], t_eval=t, rtol=1e-11, atol=1e-16,
                    method="DOP853")
    assert np.max(np.abs(sol.y[0] - stuart_landau(t, r0))) < 1e-7 * SL_R
