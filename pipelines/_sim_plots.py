"""Figures of ``python -m pipelines.simulate`` (the paper's Figs. 4, 7-12 and a Campbell diagram).

Every function takes plain data arrays (SI units) and returns a
``matplotlib.figure.Figure`` drawn on the Agg canvas, without touching pyplot's
global state (``pipelines._figures.save`` writes one atomically as PNG). No physics here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure

from simulate.sweep import true_runs

from ._figures import figure as _figure

#: Display scale of phase-plot quantities: displacement in nm, velocity in um/s.
_NM = 1e9
_UM = 1e6
_COURSE_TITLES = {
    "theoretical": "theoretical course (Fig. 4a)",
    "real": "approximation of the real course (Fig. 4b)",
}


def pressure_courses(
    alpha: np.ndarray, courses: Mapping[str, np.ndarray], delivery_start: float
) -> Figure:
    """Cylinder pressure over one revolution, one axis per course (Fig. 4a, 4b).

    Parameters
    ----------
    alpha : ndarray (N,)
        Piston angle [rad].
    courses : mapping of str to ndarray (N,)
        Pressure [Pa] for each course name (``"theoretical"``, ``"real"``).
    delivery_start : float
        Piston angle where delivery begins [rad] (marked; delivery lasts half a turn).
    """
    fig = _figure(7.5, 2.6 * len(courses))
    axes = fig.subplots(len(courses), 1, sharex=True, squeeze=False)[:, 0]
    deg = np.degrees(alpha)
    start = math.degrees(delivery_start)
    delivering = np.mod(deg - start, 360.0) < 180.0
    marks = (np.array([start, start + 180.0]) - deg[0]) % 360.0 + deg[0]
    labels = [
        ((deg[i] + deg[j]) / 2, "delivery" if delivering[i] else "suction")
        for mask in (delivering, ~delivering)
        for i, j in true_runs(mask)
        if deg[j] - deg[i] > 30.0
    ]
    for ax, (name, p) in zip(axes, courses.items(), strict=True):
        ax.fill_between(
            deg,
            0,
            1,
            where=delivering,
            transform=ax.get_xaxis_transform(),
            color="C1",
            alpha=0.08,
            lw=0,
        )
        ax.plot(deg, np.asarray(p) / 1e6, color="C0", lw=1.4)
        for s in marks:
            ax.axvline(s, color="0.5", ls=":", lw=0.9)
        for x, text in labels:
            ax.text(
                x,
                0.45,
                text,
                transform=ax.get_xaxis_transform(),
                ha="center",
                fontsize=8,
                color="0.35",
            )
        ax.set_title(_COURSE_TITLES.get(name, name), fontsize=10)
        ax.set_ylabel("pressure p [MPa]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("piston angle alpha [deg]  (shaded: delivery; dotted: its start and end)")
    axes[-1].set_xlim(deg[0], deg[-1])
    axes[-1].set_xticks(np.arange(math.ceil(deg[0] / 45) * 45, deg[-1] + 1e-9, 45))
    fig.suptitle("Cylinder port pressure over one revolution (Fig. 4)", fontsize=11)
    return fig


def acceleration_courses(
    t: np.ndarray, signals: Mapping[str, np.ndarray], title: str = ""
) -> Figure:
    """Acceleration courses, one axis per channel (Fig. 7).

    Parameters
    ----------
    t : ndarray (N,)
        Time [s].
    signals : mapping of str to ndarray (N,)
        Acceleration [m/s^2] per channel label (``"P1 (X)"``).
    title : str
        Figure title.
    """
    fig = _figure(7.5, 1.9 * len(signals) + 0.6)
    axes = fig.subplots(len(signals), 1, sharex=True, squeeze=False)[:, 0]
    for i, (ax, (label, a)) in enumerate(zip(axes, signals.items(), strict=True)):
        ax.plot(np.asarray(t) * 1e3, a, lw=0.8, color=f"C{i}")
        ax.set_ylabel(f"{label}\nacceleration [m/s$^2$]", fontsize=9)
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time t [ms]")
    axes[-1].set_xlim(t[0] * 1e3, t[-1] * 1e3)
    fig.suptitle(title or "Vibration accelerations (Fig. 7)", fontsize=11)
    return fig


def _phase_axis(
    ax, x: np.ndarray, v: np.ndarray, label: str | None, color: str, lw: float = 1.1
) -> None:
    xs, vs = np.append(x, x[0]) * _NM, np.append(v, v[0]) * _UM  # close the loop
    ax.plot(xs, vs, lw=lw, color=color, label=label)


def phase_courses(
    trajectories: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]], title: str = ""
) -> Figure:
    """Phase trajectories over one revolution, one axis per course and point (Figs. 8, 9).

    Courses run down the rows and points across the columns (transposed for more
    than three points).

    Parameters
    ----------
    trajectories : mapping course -> mapping channel label -> (x, v)
        Displacement [m] and velocity [m/s] along the point's axis, sampled over
        exactly one revolution (the loop is closed from the last sample to the first).
    title : str
        Figure title.
    """
    courses = list(trajectories)
    labels = list(next(iter(trajectories.values())))
    wide = len(labels) <= 3  # courses in rows, points in columns; else transposed
    nr, nc = (len(courses), len(labels)) if wide else (len(labels), len(courses))
    fig = _figure(3.2 * nc + 0.4, 2.9 * nr + 0.5)
    axes = fig.subplots(nr, nc, squeeze=False)
    for r, course in enumerate(courses):
        for c, label in enumerate(labels):
            ax = axes[r, c] if wide else axes[c, r]
            x, v = trajectories[course][label]
            _phase_axis(ax, x, v, None, f"C{c}")
            ax.set_title(f"{label}, {course} course", fontsize=9)
            ax.set_xlabel("displacement [nm]", fontsize=9)
            ax.set_ylabel("velocity [µm/s]", fontsize=9)
            ax.grid(alpha=0.3)
    fig.suptitle(title or "Phase trajectories over one revolution (Figs. 8, 9)", fontsize=11)
    return fig


def phase_wear(
    label: str, trajectories: Mapping[float, tuple[np.ndarray, np.ndarray]], title: str = ""
) -> Figure:
    """Phase trajectories at one point for several wear factors, overlaid (Figs. 10-12).

    Parameters
    ----------
    label : str
        Channel label (``"P1 (X)"``).
    trajectories : mapping wear factor [1] -> (x, v)
        Displacement [m] and velocity [m/s] over one revolution.
    title : str
        Figure title.
    """
    fig = _figure(6.0, 5.0)
    ax = fig.subplots()
    n = len(trajectories)
    colors = mpl.colormaps["viridis"](np.linspace(0.0, 0.9, max(n, 2)))
    for i, (factor, (x, v)) in enumerate(trajectories.items()):
        _phase_axis(ax, x, v, f"wear factor {factor:g}", colors[i], lw=1.2)
    ax.set_xlabel(f"{label} displacement [nm]")
    ax.set_ylabel(f"{label} velocity [µm/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, title="C_Sw, K_Sw × factor", title_fontsize=8)
    ax.set_title(title or f"Phase trajectories at {label} under swash-plate wear", fontsize=10)
    return fig


def speed_sweep(
    rpm: np.ndarray,
    order_hz: np.ndarray,
    order_labels: Sequence[str],
    natural_hz: np.ndarray,
    light_hz: np.ndarray,
    rms: Mapping[str, np.ndarray],
    near: np.ndarray,
    near_hits: Sequence[tuple[float, float]] = (),
    operating_rpm: float | None = None,
    title: str = "",
) -> Figure:
    """Campbell diagram (top) and RMS accelerations against speed (bottom).

    Parameters
    ----------
    rpm : ndarray (S,)
        Shaft speeds [rpm].
    order_hz : ndarray (K, S)
        Frequency [Hz] of each piston order at each speed.
    order_labels : sequence of str (K,)
        Labels of the orders (``"7x"``); only some are written on the plot.
    natural_hz : ndarray (13,)
        Undamped natural frequencies [Hz] (thin horizontal lines).
    light_hz : ndarray (S, L)
        Frequencies [Hz] of the lightly damped modes at each speed (highlighted).
    rms : mapping channel label -> ndarray (S,)
        RMS acceleration [m/s^2] at each speed.
    near : ndarray of bool (S,)
        Speeds where a piston order lies within the resonance band of a lightly
        damped mode (shaded in both panels).
    near_hits : sequence of (rpm, Hz)
        Order/mode coincidences to mark on the Campbell diagram.
    operating_rpm : float, optional
        The pump's nominal speed [rpm], drawn as a vertical line.
    title : str
        Figure title.
    """
    fig = _figure(8.0, 8.0)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[1.3, 1.0])
    _campbell_panel(top, rpm, order_hz, order_labels, natural_hz, light_hz, near_hits)
    _rms_panel(top, bottom, rpm, rms, near, operating_rpm)
    fig.suptitle(title or "Speed sweep", fontsize=11)
    return fig


def _campbell_panel(
    top: Any,
    rpm: np.ndarray,
    order_hz: np.ndarray,
    order_labels: Sequence[str],
    natural_hz: np.ndarray,
    light_hz: np.ndarray,
    near_hits: Sequence[tuple[float, float]],
) -> None:
    """The Campbell diagram of ``speed_sweep`` on axes ``top`` (arguments as there)."""
    light = light_hz[np.isfinite(light_hz)]
    f_top = 1.08 * (1.6 * float(light.max()) if light.size else float(np.max(natural_hz)))
    for f in natural_hz:
        if f < f_top:
            top.axhline(f, color="0.55", lw=0.7, ls="--")
    for k, (f, lab) in enumerate(zip(order_hz, order_labels, strict=True)):
        top.plot(rpm, f, color="C0", lw=0.8, alpha=0.7)
        j = int(np.searchsorted(f, f_top))  # label where the order leaves the plot
        if k < 6 or j < len(rpm):
            jj = min(j, len(rpm)) - 1
            if jj >= 0 and f[jj] < f_top and (k < 6 or k % 4 == 3):
                top.annotate(
                    lab,
                    (rpm[jj], f[jj]),
                    fontsize=7,
                    color="C0",
                    xytext=(2, 0),
                    textcoords="offset points",
                    va="center",
                )
    for m in range(light_hz.shape[1]):
        top.plot(
            rpm,
            light_hz[:, m],
            color="C3",
            lw=2.0,
            label="lightly damped modes (zeta < 0.01)" if m == 0 else None,
        )
    if len(near_hits):
        hx, hy = np.asarray(near_hits).T
        top.plot(
            hx,
            hy,
            "o",
            ms=3.5,
            mfc="none",
            mec="k",
            mew=0.8,
            label="order within 2 % of a lightly damped mode",
        )
    top.plot([], [], color="C0", lw=0.8, label="piston orders k n f_shaft")
    top.plot([], [], color="0.55", lw=0.7, ls="--", label="undamped natural frequencies")
    top.set_ylim(0.0, f_top)
    top.set_ylabel("frequency [Hz]")
    top.legend(
        fontsize=7.5,
        loc="lower center",
        bbox_to_anchor=(0.5, 1.0),
        ncol=2,
        frameon=False,
        title="Campbell diagram",
        title_fontsize=9,
    )
    top.grid(alpha=0.25)


def _rms_panel(
    top: Any,
    bottom: Any,
    rpm: np.ndarray,
    rms: Mapping[str, np.ndarray],
    near: np.ndarray,
    operating_rpm: float | None,
) -> None:
    """RMS accelerations against speed on ``bottom``; the resonance bands and the
    operating speed on both panels (``speed_sweep``'s arguments)."""
    for i, (label, r) in enumerate(rms.items()):
        bottom.semilogy(rpm, r, lw=1.2, color=f"C{i}", label=label)
    step = float(rpm[1] - rpm[0]) if len(rpm) > 1 else 1.0
    for i, j in true_runs(np.asarray(near, dtype=bool)):
        for ax in (top, bottom):
            ax.axvspan(rpm[i] - step / 2, rpm[j] + step / 2, color="C3", alpha=0.10, lw=0)
    bottom.axvspan(np.nan, np.nan, color="C3", alpha=0.10, label="near a lightly damped mode")
    if operating_rpm is not None:
        for ax in (top, bottom):
            ax.axvline(
                operating_rpm,
                color="k",
                lw=1.0,
                ls="-.",
                label="operating speed" if ax is bottom else None,
            )
    bottom.set_ylabel("RMS acceleration [m/s$^2$]")
    bottom.set_xlabel("shaft speed [rpm]")
    bottom.set_xlim(rpm[0] - step / 2, rpm[-1] + step / 2)
    bottom.grid(alpha=0.3, which="both")
    bottom.legend(
        fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3, frameon=False
    )
    secax = bottom.secondary_xaxis(
        "top", functions=(lambda x: x * math.pi / 30.0, lambda w: w * 30.0 / math.pi)
    )
    secax.set_xlabel("shaft speed [rad/s]", fontsize=8)
    secax.tick_params(labelsize=7)
