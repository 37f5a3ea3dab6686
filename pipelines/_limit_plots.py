"""Figures of ``python -m pipelines.limit``: the limit measure and the phase trajectories.

Every function takes plain arrays (SI units) and returns a
``matplotlib.figure.Figure`` on the Agg canvas, without pyplot's global state;
(``pipelines._figures.save`` writes one atomically as PNG). No physics here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure

from ._figures import figure as _figure

#: Display scale of phase-plot quantities: displacement in nm, velocity in um/s.
_NM = 1e9
_UM = 1e6
_LIMIT_COLOR = "tab:red"


def _fmt(f: float) -> str:
    return f"{f:g}"


def measure_figure(
    factors: np.ndarray,
    measure: np.ndarray,
    columns: Sequence[str],
    changes: np.ndarray,
    column_limits: Mapping[str, float | None],
    limit: float | None,
    tol: float,
) -> Figure:
    """Loop area against wear factor (log axis, normalised to factor 1) and its change per step.

    Parameters
    ----------
    factors : ndarray (F,)
        Wear factors [1].
    measure : ndarray (F, m)
        Loop areas [m^2/s] per point.
    columns : sequence of str
        Point label of each column.
    changes : ndarray (F-1, m)
        Relative change from each factor to the next [1].
    column_limits : mapping
        Point -> its limit factor (or None).
    limit : float or None
        The overall limit factor.
    tol : float
        The threshold of the rule [1].
    """
    fig = _figure(7.5, 6.5)
    top, bottom = fig.subplots(2, 1, sharex=True)
    colors = mpl.colormaps["tab10"]
    for j, name in enumerate(columns):
        c = colors(j % 10)
        lim = column_limits.get(name)
        top.semilogx(
            factors,
            measure[:, j] / measure[0, j],
            "o-",
            color=c,
            ms=4,
            base=2,
            label=f"{name} (limit {_fmt(lim) if lim else 'none'})",
        )
        bottom.semilogy(
            factors[:-1], np.maximum(changes[:, j], 1e-12), "o-", color=c, ms=4, label=name
        )
        if lim:
            for ax in (top, bottom):
                ax.axvline(lim, color=c, ls=":", lw=1)
    if limit is not None:
        for ax in (top, bottom):
            ax.axvline(limit, color=_LIMIT_COLOR, lw=2, alpha=0.7)
        top.annotate(
            f"limit trajectory\nfactor {_fmt(limit)}",
            xy=(limit, top.get_ylim()[1]),
            xytext=(6, -6),
            textcoords="offset points",
            va="top",
            color=_LIMIT_COLOR,
        )
    bottom.axhline(tol, color="k", ls="--", lw=1, label=f"tol = {tol:g}")
    top.set_ylabel("loop area A(f) / A(1) [1]")
    top.set_title("phase-loop area over one revolution against swash-plate wear")
    top.grid(True, which="both", alpha=0.3)
    top.legend(fontsize="small")
    bottom.set_xscale("log", base=2)
    bottom.set_xlabel("wear factor f (C_Sw and K_Sw times f) [1]")
    bottom.set_ylabel("|A(next f) - A(f)| / A(f) [1]")
    bottom.grid(True, which="both", alpha=0.3)
    bottom.legend(fontsize="small")
    return fig


def _wear_arrows(
    x0: np.ndarray,
    v0: np.ndarray,
    x1: np.ndarray,
    v1: np.ndarray,
    count: int = 4,
    length: float = 0.15,
) -> tuple[list[int], float]:
    """Where to draw the arrows of change, and the factor that makes them visible.

    Picks up to ``count`` samples where the loop moves most, in coordinates
    normalised by the loop's extent, at least 0.15 apart in those coordinates (a
    loop traced several times per revolution repeats its points), and a length
    scale ``k >= 1`` that makes the longest arrow ``length`` of the loop's extent.
    """
    sx, sv = np.ptp(x0) or 1.0, np.ptp(v0) or 1.0
    u, w = x0 / sx, v0 / sv
    d = np.hypot((x1 - x0) / sx, (v1 - v0) / sv)
    picks: list[int] = []
    for i in np.argsort(d)[::-1]:
        if all(math.hypot(u[i] - u[j], w[i] - w[j]) >= 0.15 for j in picks):
            picks.append(int(i))
        if len(picks) == count:
            break
    dmax = float(d.max())
    return picks, (max(1.0, length / dmax) if dmax > 0 else 1.0)


def trajectory_figure(
    loops: Mapping[str, np.ndarray],
    factors: Sequence[float],
    limit: float | None,
    axes: Mapping[str, str],
) -> Figure:
    """Phase trajectories (displacement vs velocity over one revolution) per point.

    Parameters
    ----------
    loops : mapping
        Point -> array (len(factors), 2, S): displacement [m] and velocity [m/s].
    factors : sequence of float
        Wear factor [1] of each loop.
    limit : float or None
        The limit factor; its loop is drawn thick in red, and arrows go from the
        no-wear loop (the first) to it at the extremes of displacement and velocity:
        the direction in which wear moves the trajectory.
    axes : mapping
        Point -> the axis it is read along (for titles).
    """
    n = len(loops)
    fig = _figure(4.6 * n, 4.6)
    axs = np.atleast_1d(fig.subplots(1, n))
    cmap = mpl.colormaps["viridis"]
    k_lim = None if limit is None else int(np.argmin(np.abs(np.asarray(factors) - limit)))
    for ax, (name, arr) in zip(axs, loops.items(), strict=True):
        for i, f in enumerate(factors):
            x, v = arr[i, 0] * _NM, arr[i, 1] * _UM
            if i == k_lim:
                continue
            ax.plot(
                np.append(x, x[0]),
                np.append(v, v[0]),
                lw=1,
                color=cmap(i / max(len(factors) - 1, 1)),
                label=f"f = {_fmt(f)}",
            )
        if k_lim is not None:
            x, v = arr[k_lim, 0] * _NM, arr[k_lim, 1] * _UM
            ax.plot(
                np.append(x, x[0]),
                np.append(v, v[0]),
                lw=2.5,
                color=_LIMIT_COLOR,
                label=f"limit f = {_fmt(factors[k_lim])}",
            )
            x0, v0 = arr[0, 0] * _NM, arr[0, 1] * _UM
            picks, k = _wear_arrows(x0, v0, x, v)
            for j in picks:
                end = (x0[j] + k * (x[j] - x0[j]), v0[j] + k * (v[j] - v0[j]))
                ax.annotate(
                    "",
                    xy=end,
                    xytext=(x0[j], v0[j]),
                    arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 1.5},
                )
            ax.text(
                0.02,
                0.02,
                f"arrows: no wear -> limit, length x {k:.3g}",
                transform=ax.transAxes,
                fontsize="small",
            )
        ax.set_title(f"{name}, {axes.get(name, '').upper()} direction")
        ax.set_xlabel("displacement [nm]")
        ax.set_ylabel("velocity [um/s]")
        ax.grid(True, alpha=0.3)
    axs[0].legend(fontsize="small", loc="best")
    fig.suptitle("phase trajectories over one revolution with swash-plate wear factor f")
    return fig
