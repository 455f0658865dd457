"""The flutter onset of a ramp from its speed points: where the fitted damping of the
holds crosses zero (the up branch), and from the growth of the LCO amplitude (A² linear
in U − U_f above a Hopf point)."""

from __future__ import annotations

import numpy as np

from master import signals as pp
from master.experiments.hold import safely


def flutter_onsets(points: list[dict]) -> dict:
    """Onset from the damping crossing (up branch) and from the LCO amplitude growth.

    The damping crossing uses the speeds whose hold started near rest: a hold that starts
    inside the LCO of the speed before measures how the motion settles onto the new limit
    cycle, not the linear damping (the von Karman ``springs`` wing at 2 deg on the reduced
    mesh shows +0.016 there) -- unless its damping is the zero-amplitude limit of its
    growth (``damping_from`` "landau", :func:`master.signals.landau_fit`), which
    counts whatever amplitude the hold started at. With such a hold the others' damping
    ratios are taken to zero amplitude as well, by the Landau law of that growth: a hold
    fitted at the cycle amplitude A (``damping_amplitude``) has ζ - l A²/ω with l its
    ``landau_saturation`` (a near-neutral hold in a small LCO then reads its linear
    damping, not the damping its own amplitude adds). Where the counted speeds do not
    cross zero but the last of them is already an LCO, the onset lies below it: the
    damping of its last two speeds is extrapolated to zero, accepted up to the next speed
    of the ramp.
    """
    up = [p for p in points if p["branch"] == "up"]
    linear = len(up)
    for i in range(1, len(up)):
        if up[i - 1].get("state") == "lco":
            linear = i + (up[i].get("damping_from") == "landau")
            break
    U = np.array([p["U"] for p in up[:linear]])
    saturation = next((p["landau_saturation"] for p in up[:linear]
                       if p.get("landau_saturation") is not None), None)
    zeta = np.array([_zero_amplitude_damping(p, saturation) for p in up[:linear]])
    freq = np.array([np.nan if p["frequency_hz"] is None else p["frequency_hz"]
                     for p in up[:linear]])
    result = {"flutter_speed": None, "flutter_frequency_hz": None,
              "flutter_speed_from_amplitude": None}
    if np.isfinite(zeta).sum() >= 2:
        crossing = safely(pp.flutter_onset_from_damping, U, zeta, freq)
        if crossing is not None and crossing.speed is None and up[linear - 1].get("state") \
                == "lco":
            limit = up[linear]["U"] if linear < len(up) else U[-1]
            crossing = _extrapolated_crossing(U, zeta, freq, limit)
        if crossing is not None and crossing.speed is not None:
            result["flutter_speed"] = float(crossing.speed)
            result["flutter_frequency_hz"] = (None if crossing.frequency_hz is None
                                              else float(crossing.frequency_hz))
    lco = [p for p in up if p["state"] == "lco" and p["tip_vz_amplitude"]]
    if len(lco) >= 2:
        fit = safely(pp.flutter_onset_from_amplitude, np.array([p["U"] for p in lco]),
                    np.array([p["tip_vz_amplitude"] for p in lco]))
        if fit is not None and fit.speed is not None:
            result["flutter_speed_from_amplitude"] = float(fit.speed)
    return result


def _zero_amplitude_damping(point: dict, saturation: float | None) -> float:
    """The point's damping ratio (NaN without one), for a pencil fit at a cycle amplitude
    A less l A²/ω, l = ``saturation``, the Landau saturation of the first growing hold
    counted (None: no correction)."""
    zeta = point["damping_ratio"]
    if zeta is None:
        return np.nan
    amplitude, f = point.get("damping_amplitude"), point.get("frequency_hz")
    if point.get("damping_from") != "pencil" or None in (saturation, amplitude, f):
        return zeta
    return zeta - saturation * amplitude ** 2 / (2.0 * np.pi * f)


def _extrapolated_crossing(U, zeta, freq, limit: float):
    """The zero of the line through the last two finite damping ratios, if it lies between
    the second-last speed and ``limit``; else None."""
    ok = np.flatnonzero(np.isfinite(zeta))
    if ok.size < 2:
        return None
    i, j = ok[-2], ok[-1]
    if not zeta[i] > zeta[j] > 0.0:
        return None
    w = zeta[i] / (zeta[i] - zeta[j])
    speed = U[i] + w * (U[j] - U[i])
    if not U[i] <= speed <= limit:
        return None
    fi = freq[i] + w * (freq[j] - freq[i])
    return pp.FlutterOnset(float(speed), float(fi) if np.isfinite(fi) else None, "damping",
                           f"damping ratio {zeta[i]:+.3g} at {U[i]:.6g} m/s, {zeta[j]:+.3g} "
                           f"at {U[j]:.6g} m/s (an LCO), extrapolated to zero",
                           bracket=(float(U[i]), float(limit)), n_points=int(ok.size))
