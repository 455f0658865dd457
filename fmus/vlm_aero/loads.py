"""Pressure jump and integrated loads of a vortex-ring lattice (paper eq. 38, linearised).

Small-disturbance unsteady Bernoulli across the thin wing (Katz & Plotkin 2001, eq. 13.37
with the free stream along x): the pressure difference, lower minus upper, is

    Δp_ij = ρ [ U (Γ_ij − Γ_(i−1)j) / Δc_ij  +  ∂Γ_ij/∂t ],    Γ_(−1)j = 0,

positive pushing towards +z. The quadratic term of eq. 38 and the product of ∂u_z/∂t with
the disturbance velocity are second order and dropped, which keeps the model linear.
The force Δp·A of each panel acts at the midpoint of its ring's leading side (its bound
vortex): with the quarter/three-quarter rule this gives the exact flat-plate lift and
centre of pressure (c/4) in 2-D for any chordwise count, which the panel centroid would
shift aft by a quarter panel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lattice import Lattice


@dataclass(frozen=True)
class Loads:
    """Integrated loads. Moments are right-handed about axes through the lattice's
    moment reference point: pitching about +y (nose up positive, x pointing downstream),
    rolling about +x (positive when the y > 0 side lifts)."""

    lift: float              # N, along +z (for a symmetric lattice: the modelled half)
    CL: float                # lift / (q · lattice area)
    pitching_moment: float   # N·m
    rolling_moment: float    # N·m


def chordwise_difference(lattice: Lattice, gamma: np.ndarray) -> np.ndarray:
    """(n_panels,) Γ_ij − Γ_(i−1)j: the bound vortex strength on each ring's leading side."""
    g = gamma.reshape(lattice.n_chord, lattice.n_span)
    d = g.copy()
    d[1:] -= g[:-1]
    return d.reshape(-1)


def pressure_jump(lattice: Lattice, gamma: np.ndarray, dgamma_dt: np.ndarray, U: float,
                  rho: float) -> np.ndarray:
    """(n_panels,) Δp = p_lower − p_upper in Pa, from Γ (m²/s) and ∂Γ/∂t (m²/s²)."""
    return rho * (U * chordwise_difference(lattice, gamma) / lattice.chord + dgamma_dt)


def integrate_loads(lattice: Lattice, dp: np.ndarray, U: float, rho: float) -> Loads:
    """Lift, CL and moments of the pressure field ``dp`` (n_panels,) Pa."""
    force = dp * lattice.area
    lift = float(force.sum())
    arm = lattice.force_points - lattice.moment_reference
    q = 0.5 * rho * U * U
    return Loads(lift=lift, CL=lift / (q * lattice.total_area),
                 pitching_moment=float(-(force * arm[:, 0]).sum()),
                 rolling_moment=float((force * arm[:, 1]).sum()))
