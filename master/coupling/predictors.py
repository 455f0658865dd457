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
PREDICTORS = ("taylor2", "taylor3", "newmark")


class TaylorPredictor:
    """Accepted interface history and its Taylor extrapolation (arrays (n_nodes,))."""

    def __init__(self, n_nodes: int, order: int | str = 3) -> None:
        kind = {2: "taylor2", 3: "taylor3"}.get(order, order)
        if kind not in PREDICTORS:
            raise ValueError(f"predictor = {order!r}: must be one of {', '.join(PREDICTORS)}")
        self.kind = kind
        self.order = 2 if kind == "taylor2" else 3
        z = np.zeros(n_nodes)
        self.uz, self.vz, self.az = z.copy(), z.copy(), z.copy()
        self.az_prev = z.copy()
        self.az_prev2 = z.copy()
        self.h_prev3 = 0.0
        self.p, self.p_prev = z.copy(), z.copy()
        self.h_prev = 0.0                  # step of the last accepted step (0: none yet)
        self.h_prev2 = 0.0

    def accept(self, h: float, uz, vz, az, p) -> None:
        """Record the state at the end of an accepted step of size ``h``."""
        self.az_prev2, self.az_prev, self.p_prev = self.az_prev, self.az, self.p
        self.uz, self.vz, self.az = (np.array(a, float) for a in (uz, vz, az))
        self.p = np.array(p, float)
        self.h_prev3, self.h_prev2, self.h_prev = self.h_prev2, self.h_prev, float(h)

    def reset_motion(self, uz, vz, az, p) -> None:
        """Start a history (at t0, or after a restart): no accelerations history yet."""
        self.uz, self.vz, self.az = (np.array(a, float) for a in (uz, vz, az))
        self.az_prev = self.az.copy()
        self.az_prev2 = self.az.copy()
        self.p = np.array(p, float)
        self.p_prev = self.p.copy()
        self.h_prev = self.h_prev2 = self.h_prev3 = 0.0

    def predict(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """(u_z, v_z) predicted at t_n + h."""
        if self.kind == "newmark":
            a = self._extrapolated_acceleration(h)
            return (self.uz + h * self.vz + 0.25 * h * h * (self.az + a),
                    self.vz + 0.5 * h * (self.az + a))
        uz = self.uz + h * self.vz + 0.5 * h * h * self.az
        vz = self.vz + h * self.az
        if self.order == 3 and self.h_prev2 > 0.0:
            jerk = (self.az - self.az_prev) / self.h_prev
            uz = uz + (h ** 3 / 6.0) * jerk
            vz = vz + 0.5 * h * h * jerk
        return uz, vz

    def _extrapolated_acceleration(self, h: float) -> np.ndarray:
        """a_z(t_n + h) by the Lagrange polynomial through the last three accepted
        accelerations (fewer at the start of a history)."""
        if self.h_prev2 <= 0.0:
            return self.az.copy()
        t0, t1, t2 = 0.0, -self.h_prev, -self.h_prev - self.h_prev2
        if self.h_prev3 <= 0.0:
            return self.az + (h / self.h_prev) * (self.az - self.az_prev)
        w0 = (h - t1) * (h - t2) / ((t0 - t1) * (t0 - t2))
        w1 = (h - t0) * (h - t2) / ((t1 - t0) * (t1 - t2))
        w2 = (h - t0) * (h - t1) / ((t2 - t0) * (t2 - t1))
        return w0 * self.az + w1 * self.az_prev + w2 * self.az_prev2

    def predict_pressure(self, h: float) -> np.ndarray:
        if self.h_prev2 > 0.0:
            return self.p + (h / self.h_prev) * (self.p - self.p_prev)
        return self.p.copy()

    # checkpoints --------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"uz": self.uz, "vz": self.vz, "az": self.az, "az_prev": self.az_prev,
                "az_prev2": self.az_prev2, "p": self.p, "p_prev": self.p_prev,
                "h": np.array([self.h_prev, self.h_prev2, self.h_prev3])}

    def load_arrays(self, arrays) -> None:
        for key in ("uz", "vz", "az", "az_prev", "az_prev2", "p", "p_prev"):
            value = np.array(arrays[key], float)
            if value.shape != self.uz.shape:
                raise ValueError(f"predictor history {key} has shape {value.shape}, "
                                 f"expected {self.uz.shape}")
            setattr(self, key, value)
        self.h_prev, self.h_prev2, self.h_prev3 = (float(x) for x in
                                                   np.asarray(arrays["h"], float))
