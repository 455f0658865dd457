"""Extrapolation of the interface motion from the accepted history (the paper's Taylor
series), used as the first iterate of every coupled step.

With the structure's nodal u_z, v_z and a_z at the end of the last accepted step t_n,

    u_z(t_n + h) ≈ u_z + h v_z + h²/2 a_z,        v_z(t_n + h) ≈ v_z + h a_z   (order 2)

and with the jerk estimated from the last two accepted accelerations,
j = (a_n − a_(n−1)) / h_(n−1),

    u_z += h³/6 j,                                  v_z += h²/2 j                (order 3).

The pressure the aero model will return is extrapolated linearly from its last two
accepted values; it only serves as the reference of the first subiteration's change test.
"""

from __future__ import annotations

import numpy as np

PREDICTOR_ORDERS = (2, 3)


class TaylorPredictor:
    """Accepted interface history and its Taylor extrapolation (arrays (n_nodes,))."""

    def __init__(self, n_nodes: int, order: int = 3) -> None:
        if order not in PREDICTOR_ORDERS:
            raise ValueError(f"predictor order = {order!r}: must be one of "
                             f"{', '.join(map(str, PREDICTOR_ORDERS))}")
        self.order = order
        z = np.zeros(n_nodes)
        self.uz, self.vz, self.az = z.copy(), z.copy(), z.copy()
        self.az_prev = z.copy()
        self.p, self.p_prev = z.copy(), z.copy()
        self.h_prev = 0.0                  # step of the last accepted step (0: none yet)
        self.h_prev2 = 0.0

    def accept(self, h: float, uz, vz, az, p) -> None:
        """Record the state at the end of an accepted step of size ``h``."""
        self.az_prev, self.p_prev = self.az, self.p
        self.uz, self.vz, self.az = (np.array(a, float) for a in (uz, vz, az))
        self.p = np.array(p, float)
        self.h_prev2, self.h_prev = self.h_prev, float(h)

    def reset_motion(self, uz, vz, az, p) -> None:
        """Start a history (at t0, or after a restart): no accelerations history yet."""
        self.uz, self.vz, self.az = (np.array(a, float) for a in (uz, vz, az))
        self.az_prev = self.az.copy()
        self.p = np.array(p, float)
        self.p_prev = self.p.copy()
        self.h_prev = self.h_prev2 = 0.0

    def predict(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """(u_z, v_z) predicted at t_n + h."""
        uz = self.uz + h * self.vz + 0.5 * h * h * self.az
        vz = self.vz + h * self.az
        if self.order == 3 and self.h_prev2 > 0.0:
            jerk = (self.az - self.az_prev) / self.h_prev
            uz = uz + (h ** 3 / 6.0) * jerk
            vz = vz + 0.5 * h * h * jerk
        return uz, vz

    def predict_pressure(self, h: float) -> np.ndarray:
        if self.h_prev2 > 0.0:
            return self.p + (h / self.h_prev) * (self.p - self.p_prev)
        return self.p.copy()

    # checkpoints --------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"uz": self.uz, "vz": self.vz, "az": self.az, "az_prev": self.az_prev,
                "p": self.p, "p_prev": self.p_prev,
                "h": np.array([self.h_prev, self.h_prev2])}

    def load_arrays(self, arrays) -> None:
        for key in ("uz", "vz", "az", "az_prev", "p", "p_prev"):
            value = np.array(arrays[key], float)
            if value.shape != self.uz.shape:
                raise ValueError(f"predictor history {key} has shape {value.shape}, "
                                 f"expected {self.uz.shape}")
            setattr(self, key, value)
        self.h_prev, self.h_prev2 = (float(x) for x in np.asarray(arrays["h"], float))
