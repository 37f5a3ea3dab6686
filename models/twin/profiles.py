"""The hypotheses' profiles: ``D`` on grids of their factors, and the integrals over them.

The swash plate's ``log f`` on ``[0, log max_factor]`` (``COARSE_STEP``, refined where ``D`` is
within ``REFINE`` of its minimum); another element's ``log x`` on ``[-log 4, log 4]``
(``ELEMENT_STEP``, refined), its anchors at its own optimum (``element_scan``); the swash plate
with another element on a grid around the joint optimum (``joint_profile``); the measurement
hypotheses at ``f = 1`` (``measurement_profiles``). See ``models.twin.identification``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .context import Context
from .hypotheses import ELEMENT_RANGE, SENSOR_GAIN_SD, log_evidence_1d, log_mean_exp

#: Coarse grid step of the swash plate's ``log f`` [1].
COARSE_STEP = 0.2
#: Refine where ``D`` is within this of its minimum (posterior weight e^-15 and more) [1].
REFINE = 30.0
#: Grid step of another element's ``log x`` [1].
ELEMENT_STEP = 0.28
#: Another element changed by more than this (in ``log x``) gets anchors of its own, its
#: change included, for the joint hypothesis' grid [1] (the unit's columns otherwise come from
#: the element as commissioned).
ANCHOR_CHANGE = 0.1
#: The element's anchors are moved to its optimum until it moves by less than this in
#: ``log x`` [1], at most ``ANCHOR_PASSES`` times: the unit's columns ``J`` depend strongly on
#: another element's change where it moves a resonance (measured: bearing 1 x 0.7 with the
#: columns of the element as commissioned puts its optimum at x 0.757 and ``D`` 20 times its
#: value with the columns at x 0.7), so the columns are taken at the optimum they give.
ANCHOR_TOL = 0.01
ANCHOR_PASSES = 3
#: A change of another element enters the joint hypothesis' full grid only where it lowers
#: ``D`` at the swash plate's optimum by more than this (else the likelihood separates) [1].
IMPROVE = 2.0
#: A joint hypothesis whose alternating scans stay this far above the best ``D`` found so far
#: (posterior below e^-30 of the best's) is integrated as if separable, without its full grid
#: [1]: it cannot be the answer, and its grid is most of the time of a recording.
SKIP = 60.0


def steps(lo: float, hi: float, step: float) -> np.ndarray:
    n = max(int(math.ceil((hi - lo) / step)), 1)
    return np.linspace(lo, hi, n + 1)


def refined(evaluate, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``D`` on ``grid``, refined (up to 3 times) where it is within ``REFINE`` of its min."""
    D = evaluate(grid)
    for _ in range(3):
        idx = np.flatnonzero(D - D.min() <= REFINE)
        lo = grid[max(idx[0] - 1, 0)]
        hi = grid[min(idx[-1] + 1, grid.size - 1)]
        inside = (grid >= lo) & (grid <= hi)
        if np.sum(inside) >= 25 or (hi - lo) < 1e-4:
            break
        new = np.setdiff1d(np.linspace(lo, hi, 25), grid)
        if new.size == 0:
            break
        Dn = evaluate(new)
        grid = np.concatenate([grid, new])
        D = np.concatenate([D, Dn])
        order = np.argsort(grid)
        grid, D = grid[order], D[order]
    return grid, D


def lr_interval(grid: np.ndarray, D: np.ndarray, level: float) -> tuple[float, float]:
    """``{x: D(x) - min D <= level}``: its outermost crossings, linearly interpolated."""
    d = D - D.min()
    inside = np.flatnonzero(d <= level)
    i, j = inside[0], inside[-1]
    lo = grid[0] if i == 0 else float(np.interp(level, [d[i], d[i - 1]], [grid[i], grid[i - 1]]))
    hi = (
        grid[-1]
        if j == grid.size - 1
        else float(np.interp(level, [d[j], d[j + 1]], [grid[j], grid[j + 1]]))
    )
    return lo, hi


def minimum(grid: np.ndarray, D: np.ndarray) -> float:
    """The minimum of ``D``: the parabola through the lowest grid point and its neighbours
    where they are about evenly spaced (else the grid point itself)."""
    i = int(np.argmin(D))
    if 0 < i < grid.size - 1:
        x0, x1, x2 = grid[i - 1 : i + 2]
        if not 0.5 <= (x2 - x1) / (x1 - x0) <= 2.0:
            return float(x1)
        y0, y1, y2 = D[i - 1 : i + 2]
        den = (x0 - x1) * (x0 - x2) * (x1 - x2)
        a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
        b = (x2**2 * (y0 - y1) + x1**2 * (y2 - y0) + x0**2 * (y1 - y2)) / den
        if a > 0:
            return float(np.clip(-b / (2 * a), x0, x2))
    return float(grid[i])


def mass(grid: np.ndarray, D: np.ndarray, density, edges: list[tuple[float, float]]) -> np.ndarray:
    """Posterior mass of each ``[lo, hi)`` in ``log f`` under the prior ``density``."""
    x = np.linspace(grid[0], grid[-1], 20001)
    p = np.exp(-(np.interp(x, grid, D) - D.min()) / 2.0) * density(x)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(x))])
    cdf /= max(cdf[-1], 1e-300)
    return np.array(
        [np.interp(min(hi, x[-1]), x, cdf) - np.interp(max(lo, x[0]), x, cdf) for lo, hi in edges]
    )


@dataclass
class Profile:
    """A hypothesis' profile: its grid(s), deviance, log evidence and best point."""

    name: str
    log_evidence: float
    grid: np.ndarray  # swash log f (or the element's log x)
    D: np.ndarray  # deviance over grid (for the joint: profiled over the element)
    best_logf: float = 0.0
    element: str | None = None
    best_logx: float = 0.0
    element_grid: np.ndarray | None = None
    element_D: np.ndarray | None = None  # profile over the element's log x
    J_extra: np.ndarray | None = None
    Y: np.ndarray | None = None
    channel: str | None = None
    anchor_change: tuple[str, float] | None = None


def swash_profile(ctx: Context, top: float, density) -> Profile:
    """The swash plate alone: ``D`` over ``log f`` on ``[0, top]``, refined."""
    grid, D = refined(ctx.deviance, steps(0.0, top, COARSE_STEP))
    return Profile("swash_plate", log_evidence_1d(grid, D, density), grid, D, minimum(grid, D))


def element_profile(
    ctx: Context, element: str, logf: float = 0.0, anchor_change=None
) -> tuple[np.ndarray, np.ndarray]:
    R = math.log(ELEMENT_RANGE)
    grid = steps(-R, R, ELEMENT_STEP)

    def evaluate(g):
        return ctx.deviance(
            np.full(len(g), logf),
            [{element: math.exp(x)} for x in g],
            interpolate=False,
            anchor_change=anchor_change,
        )

    return refined(evaluate, grid)


def change_at(element: str, logx: float) -> tuple[str, float] | None:
    """The anchors' change for an element at ``log x`` (None: as commissioned)."""
    return (element, round(math.exp(logx), 4)) if abs(logx) > ANCHOR_CHANGE else None


def same_change(a, b) -> bool:
    if a is None or b is None:
        return a is b
    return abs(math.log(a[1] / b[1])) < ANCHOR_TOL


def element_scan(ctx: Context, element: str, logf: float = 0.0):
    """``element_profile`` with the anchors at the element's own optimum (``ANCHOR_TOL``):
    ``(grid, D, anchor_change)``."""
    change = None
    g, D = element_profile(ctx, element, logf)
    for _ in range(ANCHOR_PASSES):
        new = change_at(element, minimum(g, D))
        if same_change(new, change):
            break
        change = new
        g, D = element_profile(ctx, element, logf, change)
    return g, D, change


def joint_profile(
    ctx: Context,
    element: str,
    swash: Profile,
    top: float,
    sw_density,
    el_density,
    bound: float = math.inf,
) -> Profile:
    """The swash plate with ``element``: its marginal likelihood and profiles.

    At the swash plate's own optimum ``x*`` the element's effect ``Delta(x_e) = D(x*, x_e) -
    D(x*, 1)`` is computed on the element's grid. Where no factor of the element improves the
    fit by ``IMPROVE`` (it changed nothing the data show) the marginal likelihood separates:
    ``p(y | swash, element) = p(y | swash) int p(x_e) exp(-Delta / 2) dx_e``. Otherwise the
    optimum may move: ``D`` is computed on a grid over both factors (anchors interpolated, as
    the swash plate's profile), around the joint optimum found by alternating scans, once
    refined where it is within ``REFINE`` of its minimum, and integrated on it, unless the
    scans stay more than ``SKIP`` above ``bound`` (the best ``D`` of the hypotheses computed
    so far): then the product of the two scans' integrals stands for it.
    """
    R = math.log(ELEMENT_RANGE)
    ge = np.unique(np.concatenate([steps(-R, R, ELEMENT_STEP), [0.0]]))
    j0 = int(np.flatnonzero(ge == 0.0)[0])
    xs = swash.best_logf
    changes = [{element: math.exp(v)} if v != 0.0 else None for v in ge]
    De = ctx.deviance(np.full(ge.size, xs), changes)
    delta = De - De[j0]
    name = f"swash_plate+{element}"
    if delta.min() > -IMPROVE:
        wel = el_density(ge) * np.exp(-(delta - delta.min()) / 2.0)
        log_ev = (
            swash.log_evidence
            - delta.min() / 2.0
            + math.log(max(float(np.trapezoid(wel, ge)), 1e-300))
        )
        p = Profile(name, log_ev, swash.grid, swash.D, swash.best_logf)
        p.element, p.best_logx = element, float(ge[np.argmin(De)])
        p.element_grid, p.element_D = ge, De
        return p
    # the optimum moves: alternate scans, then a grid over both factors
    logx = float(ge[np.argmin(De)])
    g_sw = steps(0.0, top, 3 * COARSE_STEP)
    D_sw = ctx.deviance(g_sw, [{element: math.exp(logx)}] * g_sw.size)
    xs = float(g_sw[np.argmin(D_sw)])
    g_el, D_el, change = element_scan(ctx, element, xs)
    if min(float(D_sw.min()), float(D_el.min())) > bound + SKIP:
        m = float(D_el.min())
        log_ev = log_evidence_1d(g_sw, m + D_sw - D_sw.min(), sw_density) + log_evidence_1d(
            g_el, D_el - m, el_density
        )
        p = Profile(name, log_ev, g_sw, m + D_sw - D_sw.min(), xs)
        p.element, p.best_logx = element, minimum(g_el, D_el)
        p.element_grid, p.element_D = g_el, D_el
        p.anchor_change = change
        return p
    return _joint_on_grid(
        ctx, element, (g_sw, D_sw), (g_el, D_el), change, top, sw_density, el_density
    )


def _joint_on_grid(ctx, element, sw_scan, el_scan, change, top, sw_density, el_density):
    """``joint_profile`` where the optimum moves: ``D`` on a grid over both factors around
    the scans' optima (``sw_scan``, ``el_scan``: grid and ``D``), integrated on it."""
    R = math.log(ELEMENT_RANGE)
    (g_sw, D_sw), (g_el, D_el) = sw_scan, el_scan
    name = f"swash_plate+{element}"
    sw_in = g_sw[D_sw - D_sw.min() <= REFINE]
    el_in = g_el[D_el - D_el.min() <= REFINE]
    gs = np.linspace(
        max(0.0, sw_in.min() - 3 * COARSE_STEP), min(top, sw_in.max() + 3 * COARSE_STEP), 9
    )
    ge2 = np.linspace(max(-R, el_in.min() - ELEMENT_STEP), min(R, el_in.max() + ELEMENT_STEP), 7)
    gs, ge2, D2 = joint_grid(ctx, element, gs, ge2, top, change)
    for _ in range(ANCHOR_PASSES - 1):  # the joint optimum's element change, for the anchors
        new = change_at(element, float(ge2[np.unravel_index(np.argmin(D2), D2.shape)[1]]))
        if same_change(new, change):
            break
        change = new
        gs, ge2, D2 = joint_grid(ctx, element, gs, ge2, top, change)
    m = float(D2.min())
    f2 = np.exp(-(D2 - m) / 2.0) * sw_density(gs)[:, None] * el_density(ge2)[None, :]
    inner = np.trapezoid(f2, ge2, axis=1)
    log_ev = -m / 2.0 + math.log(max(float(np.trapezoid(inner, gs)), 1e-300))
    with np.errstate(divide="ignore"):
        marg = m - 2.0 * np.log(np.maximum(inner / max(float(inner.max()), 1e-300), 1e-300))
    i, j = np.unravel_index(np.argmin(D2), D2.shape)
    p = Profile(name, log_ev, gs, marg, float(gs[i]))
    p.element, p.best_logx = element, float(ge2[j])
    p.element_grid, p.element_D = ge2, D2.min(axis=0)
    p.anchor_change = change
    return p


def joint_grid(ctx, element, gs, ge, top: float, anchor_change=None):
    """``D`` on the grid ``gs x ge`` (the swash plate's and the element's ``log`` factor),
    zoomed up to twice onto the points within ``REFINE`` of the minimum (one step of margin;
    two where they reach the box's edge, within the factors' ranges), 11 x 9 points each."""
    R = math.log(ELEMENT_RANGE)

    def evaluate(a, b):
        XS, XE = np.meshgrid(a, b, indexing="ij")
        ch = [{element: math.exp(v)} for v in XE.ravel()]
        return ctx.deviance(XS.ravel(), ch, anchor_change=anchor_change).reshape(XS.shape)

    def span(g, i0, i1, lo_lim, hi_lim):
        step = g[1] - g[0] if g.size > 1 else 0.0
        lo = g[i0] - (2 if i0 == 0 else 1) * step
        hi = g[i1] + (2 if i1 == g.size - 1 else 1) * step
        return max(lo, lo_lim), min(hi, hi_lim)

    D = evaluate(gs, ge)
    for _ in range(2):
        inside = np.argwhere(D - D.min() <= REFINE)
        (i0, j0), (i1, j1) = inside.min(axis=0), inside.max(axis=0)
        if i1 - i0 >= 6 and j1 - j0 >= 5:
            break
        lo_s, hi_s = span(gs, i0, i1, 0.0, top)
        lo_e, hi_e = span(ge, j0, j1, -R, R)
        if not (hi_s > lo_s and hi_e > lo_e):
            break
        gs, ge = np.linspace(lo_s, hi_s, 11), np.linspace(lo_e, hi_e, 9)
        D = evaluate(gs, ge)
    return gs, ge, D


def measurement_profiles(ctx: Context, profiles: dict[str, Profile]) -> None:
    """``sensor_gain``, ``sensor_sign``, ``sensor_gains`` at ``f = 1`` (anchor 0)."""
    J0, m = ctx.anchor(0)
    C = m.shape[1]
    one = [(1.0, None)]
    gain_devs: list[float] = []
    for c in range(C):
        col = np.zeros(m.shape + (1,), dtype=complex)
        col[:, c, 0] = m[:, c] * SENSOR_GAIN_SD
        pl = ctx.batch(one, np.concatenate([J0, col], axis=2))
        gain_devs.append(float(pl.cost[0] + pl.logdet))
    devs = np.array(gain_devs)
    best = int(np.argmin(devs))
    col = np.zeros(m.shape + (1,), dtype=complex)
    col[:, best, 0] = m[:, best] * SENSOR_GAIN_SD
    p = Profile("sensor_gain", log_mean_exp(-devs / 2.0), np.zeros(1), devs[best : best + 1])
    p.J_extra, p.channel = col, ctx.data.channels[best]
    profiles["sensor_gain"] = p
    sign_devs: list[float] = []
    for c in range(C):
        Y = ctx.Y.copy()
        Y[c] = -Y[c]
        pl = ctx.batch(one, J0, Y)
        sign_devs.append(float(pl.cost[0] + pl.logdet))
    devs = np.array(sign_devs)
    best = int(np.argmin(devs))
    Y = ctx.Y.copy()
    Y[best] = -Y[best]
    p = Profile("sensor_sign", log_mean_exp(-devs / 2.0), np.zeros(1), devs[best : best + 1])
    p.Y, p.channel = Y, ctx.data.channels[best]
    profiles["sensor_sign"] = p
    col = (m * SENSOR_GAIN_SD)[:, :, None]
    pl = ctx.batch(one, np.concatenate([J0, col], axis=2))
    d = float(pl.cost[0] + pl.logdet)
    p = Profile("sensor_gains", -d / 2.0, np.zeros(1), np.array([d]))
    p.J_extra = col
    profiles["sensor_gains"] = p
