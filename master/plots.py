"""Figures of the ramp experiment and the study (PNG, matplotlib): figures only.

Every function writes one PNG and returns its path. matplotlib is imported inside the
functions, and figures are drawn on a :class:`matplotlib.figure.Figure` with its own Agg
canvas: no pyplot, no backend switch, nothing global is touched, so a caller's own
matplotlib set-up (an interactive backend, rc settings) is left alone.

Speed-dependent figures take ramp summaries: mappings in the shape of ``aefmu ramp --json``
(``alpha_deg``, ``bc``, ``theory``, ``flutter_speed``, ``flutter_frequency_hz``,
``flutter_speed_from_amplitude``, ``points`` with ``U``, ``branch``, ``tip_vz_amplitude``,
``frequency_hz``, ``damping_ratio``…), one per curve; an optional ``label`` names the curve
(default "theory, bc, α = …°"). A None value is a point that does not apply and is skipped.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from master.errors import AefmuError

log = logging.getLogger(__name__)

#: figure width (inches) and dots per inch of every PNG
WIDTH_IN, DPI = 7.0, 130
SPEED_LABEL = "free-stream speed $U_\\infty$ (m/s)"


class PlotError(AefmuError, ValueError):
    """Data handed to a plot is malformed, or matplotlib is missing."""


def _figure(n_rows: int, height_per_row: float = 2.3, sharex: bool = True):
    """(figure, axes list) on an Agg canvas of its own."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:                                 # pragma: no cover
        raise PlotError("plots need matplotlib: install aefmu[plots] "
                        "(pip install 'matplotlib>=3.5')") from exc
    fig = Figure(figsize=(WIDTH_IN, 0.9 + height_per_row * n_rows), dpi=DPI,
                 layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, 1, sharex=sharex, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig, list(axes)


def _save(fig, path) -> Path:
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise PlotError(f"path must end in .png: got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    log.info("wrote %s", path)
    return path


def _series(name: str, values, n: int | None = None) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.ndim != 1:
        raise PlotError(f"{name} must be 1-D: got shape {a.shape}")
    if n is not None and a.size != n:
        raise PlotError(f"{name} must have the length of t ({n}): got {a.size}")
    if not np.all(np.isfinite(a)):
        i = int(np.argmax(~np.isfinite(a)))
        raise PlotError(f"{name} must be finite: {name}[{i}] = {a[i]}")
    return a


def _thickness(h) -> float:
    try:
        v = float(h)
    except (TypeError, ValueError):
        raise PlotError(f"thickness must be a number in m: got {h!r}") from None
    if not np.isfinite(v) or v <= 0.0:
        raise PlotError(f"thickness must be finite and > 0 m: got {h!r}")
    return v


def _speed_steps(steps) -> list[tuple[float, float, str]]:
    """[(t_start s, U m/s, branch)] from (t, U) or (t, U, branch) items, checked."""
    out = []
    for k, step in enumerate(steps or ()):
        if len(step) not in (2, 3):
            raise PlotError(f"speed_steps[{k}] must be (t_start, U) or (t_start, U, branch):"
                            f" got {step!r}")
        t0, u = float(step[0]), float(step[1])
        branch = str(step[2]) if len(step) == 3 else "up"
        if not (np.isfinite(t0) and np.isfinite(u)):
            raise PlotError(f"speed_steps[{k}] must be finite: got {step!r}")
        if out and t0 <= out[-1][0]:
            raise PlotError(f"speed_steps must start at increasing times: step {k} at "
                            f"{t0} s after {out[-1][0]} s")
        out.append((t0, u, branch))
    return out


def _mark_speed_steps(axes, steps, t_end: float) -> None:
    """Dashed lines at the speed steps; the speeds on a top axis, mid-dwell."""
    if not steps:
        return
    for ax in axes:
        for t0, _, _ in steps:
            ax.axvline(t0, color="0.45", lw=0.8, ls="--", zorder=0)
    starts = [s[0] for s in steps]
    ends = starts[1:] + [max(t_end, starts[-1])]
    mids = [0.5 * (a + b) for a, b in zip(starts, ends)]
    labels = [f"{u:g}" + ("↓" if branch == "down" else "") for _, u, branch in steps]
    top = axes[0].secondary_xaxis("top")
    top.set_xticks(mids, labels, fontsize=7 if len(steps) > 10 else 8,
                   rotation=90 if len(steps) > 14 else 0)
    top.tick_params(length=0)
    top.set_xlabel("$U_\\infty$ (m/s)" + ("; ↓ ramp down" if any(
        s[2] == "down" for s in steps) else ""), fontsize=8)


def plot_tip_history(path, t, tip_uz, tip_vz, thickness, speed_steps=None, *,
                     title: str | None = None) -> Path:
    """Tip deflection over thickness and tip velocity against time, speed steps marked.

    t (n,) s; tip_uz (n,) m; tip_vz (n,) m/s; thickness h in m; speed_steps: sequence of
    (t_start s, U m/s) or (t_start, U, branch), the times each speed was set. Returns path.
    """
    t = _series("t", t)
    uz, vz = _series("tip_uz", tip_uz, t.size), _series("tip_vz", tip_vz, t.size)
    h = _thickness(thickness)
    steps = _speed_steps(speed_steps)
    fig, (a1, a2) = _figure(2)
    a1.plot(t, uz / h, lw=0.8, color="C0")
    a1.set_ylabel("tip $u_z/h$ (–)")
    a2.plot(t, vz, lw=0.8, color="C3")
    a2.set_ylabel("tip $v_z$ (m/s)")
    a2.set_xlabel("time $t$ (s)")
    _mark_speed_steps([a1, a2], steps, float(t[-1]))
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_tip_components(path, t, tip_ux, tip_uy, tip_uz, thickness, speed_steps=None, *,
                        title: str | None = None) -> Path:
    """u_z/h, u_x/h, u_y/h of the tip against time in three stacked panels (the layout of
    the paper's Figs. 18–20). t (n,) s; tip displacements (n,) m; thickness h in m;
    speed_steps as in :func:`plot_tip_history`. Returns path."""
    t = _series("t", t)
    comps = [("tip_uz", tip_uz, "$u_z/h$"), ("tip_ux", tip_ux, "$u_x/h$"),
             ("tip_uy", tip_uy, "$u_y/h$")]
    h = _thickness(thickness)
    steps = _speed_steps(speed_steps)
    fig, axes = _figure(3, height_per_row=2.0)
    for k, (ax, (name, values, label)) in enumerate(zip(axes, comps)):
        ax.plot(t, _series(name, values, t.size) / h, lw=0.7, color=f"C{k}")
        ax.set_ylabel(f"tip {label} (–)")
    axes[-1].set_xlabel("time $t$ (s)")
    _mark_speed_steps(axes, steps, float(t[-1]))
    if title:
        fig.suptitle(title)
    return _save(fig, path)


# --------------------------------------------------------------------------- against U

def _case_label(case: Mapping) -> str:
    if case.get("label"):
        return str(case["label"])
    parts = [str(case[k]) for k in ("theory", "bc") if case.get(k) is not None]
    if case.get("alpha_deg") is not None:
        parts.append(f"α = {float(case['alpha_deg']):g}°")
    return ", ".join(parts) or "case"


def _points(case: Mapping, k: int) -> list[Mapping]:
    if not isinstance(case, Mapping) or not isinstance(case.get("points"), Sequence):
        raise PlotError(f"cases[{k}] must be a ramp summary with a 'points' list: got "
                        f"{type(case).__name__}")
    for j, p in enumerate(case["points"]):
        if not isinstance(p, Mapping) or p.get("U") is None:
            raise PlotError(f"cases[{k}].points[{j}] must be a mapping with 'U': got {p!r}")
    return list(case["points"])


def _branch_xy(points, value) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{branch: (U, v)} in the order run, points whose value is None left out."""
    out: dict[str, tuple[list, list]] = {}
    for p in points:
        v = value(p)
        if v is None or not np.isfinite(v):
            continue
        u_list, v_list = out.setdefault(str(p.get("branch") or "up"), ([], []))
        u_list.append(float(p["U"]))
        v_list.append(float(v))
    return {b: (np.array(u), np.array(v)) for b, (u, v) in out.items()}


# the down branch under the up one: a filled circle shows inside an open square
BRANCH_STYLE = {"up": dict(ls="-", marker="o", mfc=None, ms=4, zorder=3),
                "down": dict(ls="--", marker="s", mfc="none", ms=6, zorder=2)}


def _plot_branches(ax, points, value, color) -> set:
    drawn = set()
    for branch, (u, v) in _branch_xy(points, value).items():
        style = BRANCH_STYLE.get(branch, BRANCH_STYLE["up"])
        kw = dict(ls=style["ls"], marker=style["marker"], ms=style["ms"], lw=1.2,
                  color=color, zorder=style["zorder"])
        if style["mfc"] is not None:
            kw["mfc"] = style["mfc"]
        ax.plot(u, v, **kw)
        drawn.add(branch)
    return drawn


def _mark_onsets(axes, case, color) -> set:
    drawn = set()
    for key, ls in (("flutter_speed", ":"), ("flutter_speed_from_amplitude", "-.")):
        u = case.get(key)
        if u is not None and np.isfinite(u):
            for ax in axes:
                ax.axvline(float(u), color=color, ls=ls, lw=1.0)
            drawn.add(key)
    return drawn


def _legend(fig, axes, cases_drawn, branches, onsets) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, lw=2, label=lab) for lab, c in cases_drawn]
    if "down" in branches:
        handles += [Line2D([], [], color="0.3", marker="o", ls="-", label="ramp up"),
                    Line2D([], [], color="0.3", marker="s", mfc="none", ls="--",
                           label="ramp down")]
    if "flutter_speed" in onsets:
        handles.append(Line2D([], [], color="0.3", ls=":", label="onset (damping = 0)"))
    if "flutter_speed_from_amplitude" in onsets:
        handles.append(Line2D([], [], color="0.3", ls="-.", label="onset (A² fit)"))
    axes[0].legend(handles=handles, fontsize=7, loc="best", framealpha=0.85)


def _speed_figure(path, cases, panels, title) -> Path:
    """One panel per (value function, y label); one colour per case."""
    if isinstance(cases, Mapping) or not isinstance(cases, Sequence) or not cases:
        raise PlotError("cases must be a non-empty sequence of ramp summaries")
    fig, axes = _figure(len(panels))
    drawn, branches, onsets = [], set(), set()
    for k, case in enumerate(cases):
        points = _points(case, k)
        color = f"C{k % 10}"
        for ax, (value, _) in zip(axes, panels):
            branches |= _plot_branches(ax, points, value, color)
        onsets |= _mark_onsets(axes, case, color)
        drawn.append((_case_label(case), color))
    for ax, (_, ylabel) in zip(axes, panels):
        ax.set_ylabel(ylabel)
    axes[-1].set_xlabel(SPEED_LABEL)
    _legend(fig, axes, drawn, branches, onsets)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def _get(key):
    return lambda p: p.get(key)


def plot_lco_vs_speed(path, cases, *, title: str | None = None) -> Path:
    """LCO tip-velocity amplitude (m/s) and LCO frequency (Hz) against U (the paper's
    Figs. 5–14 layout): one colour per case, ramp-up and ramp-down branches drawn
    differently, flutter onsets as vertical lines. cases: ramp summaries. Returns path."""
    return _speed_figure(path, cases, [(_get("tip_vz_amplitude"), "LCO tip $v_z$ amplitude (m/s)"),
                                       (_get("frequency_hz"), "LCO frequency (Hz)")], title)


def plot_normalised_amplitude(path, cases, thickness, *, title: str | None = None) -> Path:
    """Normalised LCO amplitude v_amp/(ω h), ω = 2π·frequency_hz, against U (the paper's
    Figs. 15–17): for a sinusoidal tip motion it is the deflection amplitude over h.
    cases: ramp summaries; thickness h in m. Returns path."""
    h = _thickness(thickness)

    def normalised(p):
        v, f = p.get("tip_vz_amplitude"), p.get("frequency_hz")
        if v is None or f is None or not f > 0:
            return None
        return float(v) / (2.0 * np.pi * float(f) * h)

    return _speed_figure(path, cases, [(normalised, "$v_{amp}/(\\omega h)$ (–)")], title)


def plot_damping_vs_speed(path, cases, *, title: str | None = None) -> Path:
    """Damping ratio (–) and frequency (Hz) of the dominant mode against U, with the zero
    line and the onsets. cases: ramp summaries (``damping_ratio``, ``frequency_hz`` per
    point), or ``aefmu flutter --json`` summaries (``damping_ratios``, ``frequencies_hz``
    lists per point: every mode drawn as dots, the least damped joined). Returns path."""
    if isinstance(cases, Mapping) or not isinstance(cases, Sequence) or not cases:
        raise PlotError("cases must be a non-empty sequence of ramp or flutter summaries")
    fig, (a1, a2) = _figure(2)
    drawn, branches, onsets = [], set(), set()
    for k, case in enumerate(cases):
        points = _points(case, k)
        color = f"C{k % 10}"
        if any("damping_ratios" in p for p in points):
            _plot_modes(a1, a2, points, color, k)
        else:
            branches |= _plot_branches(a1, points, _get("damping_ratio"), color)
            branches |= _plot_branches(a2, points, _get("frequency_hz"), color)
        onsets |= _mark_onsets([a1, a2], case, color)
        drawn.append((_case_label(case), color))
    a1.axhline(0.0, color="k", lw=0.8)
    a1.set_ylabel("damping ratio $\\zeta$ (–)")
    a2.set_ylabel("frequency (Hz)")
    a2.set_xlabel(SPEED_LABEL)
    _legend(fig, [a1, a2], drawn, branches, onsets)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def _plot_modes(a1, a2, points, color, k) -> None:
    u_all, z_all, f_all, u_min, z_min, f_min = [], [], [], [], [], []
    for j, p in enumerate(points):
        z = np.asarray(p.get("damping_ratios") or [], dtype=float)
        f = np.asarray(p.get("frequencies_hz") or [], dtype=float)
        if z.shape != f.shape:
            raise PlotError(f"cases[{k}].points[{j}]: damping_ratios and frequencies_hz "
                            f"differ in length ({z.size} and {f.size})")
        ok = np.isfinite(z) & np.isfinite(f)
        z, f = z[ok], f[ok]
        if z.size == 0:
            continue
        u_all += [float(p["U"])] * z.size
        z_all += z.tolist()
        f_all += f.tolist()
        i = int(np.argmin(z))
        u_min.append(float(p["U"]))
        z_min.append(z[i])
        f_min.append(f[i])
    a1.plot(u_all, z_all, ".", ms=3, color=color, alpha=0.5)
    a2.plot(u_all, f_all, ".", ms=3, color=color, alpha=0.5)
    a1.plot(u_min, z_min, "-", lw=1.2, color=color)
    a2.plot(u_min, f_min, "-", lw=1.2, color=color)


def plot_flutter_vs_alpha(path, cases, *, title: str | None = None) -> Path:
    """Flutter speed (m/s) and frequency (Hz) against the angle of attack (the paper's
    Figs. 3–4): cases are ramp or flutter summaries, grouped into one curve per
    (label, theory, bc) and sorted by ``alpha_deg``; a case without an onset is left out.
    Colour by theory, line style and marker by root condition.
    Returns path."""
    if isinstance(cases, Mapping) or not isinstance(cases, Sequence) or not cases:
        raise PlotError("cases must be a non-empty sequence of ramp or flutter summaries")
    groups: dict[tuple, list[tuple[float, float, float]]] = {}
    for k, case in enumerate(cases):
        if not isinstance(case, Mapping) or case.get("alpha_deg") is None:
            raise PlotError(f"cases[{k}] must be a summary with 'alpha_deg'")
        key = (case.get("label"), case.get("theory"), case.get("bc"))
        u, f = case.get("flutter_speed"), case.get("flutter_frequency_hz")
        groups.setdefault(key, []).append(
            (float(case["alpha_deg"]), np.nan if u is None else float(u),
             np.nan if f is None else float(f)))
    # colour per theory, line and marker per root condition: coinciding curves stay visible
    theories = list(dict.fromkeys(key[1] for key in groups))
    bcs = list(dict.fromkeys(key[2] for key in groups))
    styles = [dict(ls="-", marker="o", ms=5, mfc=None), dict(ls="--", marker="s", ms=7,
                                                            mfc="none")]
    fig, (a1, a2) = _figure(2)
    for k, ((label, theory, bc), rows) in enumerate(groups.items()):
        a, u, f = np.array(sorted(rows)).T
        st = styles[bcs.index(bc) % 2]
        style = dict(color=f"C{theories.index(theory) % 10}" if label is None else f"C{k % 10}",
                     marker=st["marker"], ms=st["ms"], ls=st["ls"], lw=1.2,
                     label=label or ", ".join(str(x) for x in (theory, bc) if x is not None))
        if st["mfc"] is not None:
            style["mfc"] = st["mfc"]
        a1.plot(a[np.isfinite(u)], u[np.isfinite(u)], **style)
        a2.plot(a[np.isfinite(f)], f[np.isfinite(f)], **style)
    a1.set_ylabel("flutter speed (m/s)")
    a2.set_ylabel("flutter frequency (Hz)")
    a2.set_xlabel("angle of attack $\\alpha$ (deg)")
    a1.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    return _save(fig, path)
