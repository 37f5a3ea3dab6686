"""Identification: the swash-plate wear factor of a recording, the calibrated unit held fixed.

For a wear factor ``f`` (``C_Sw``, ``K_Sw`` of the twin times ``f``) the recording's own start
angle, ``p1`` and ``dp`` are fitted (``models.twin.fit.phase_and_load``, then Gauss-Newton),
and the twin's remaining uncertainty is integrated out: with ``L L^T`` the twin's posterior
covariance and ``J`` the whitened derivative of the model in the unit parameters and gains,
the unit's deviation is ``delta = L zeta``, ``zeta ~ N(0, I)``, and to first order

    D(f) = min_{phi, p1, dp, zeta} ||Y - e^{ik phi}(P beta + J L zeta)||^2 + ||zeta||^2
           + log det(I + (J L)^T (J L))

is ``-2 log`` of the marginal likelihood of ``f`` (the calibration's uncertainty widens the
residual covariance to ``I + (J L)(J L)^T``). ``D`` is profiled over ``log f`` on a grid in
``[0, log max_factor]``: coarse, then refined where ``D`` is within ``REFINE`` of its minimum;
``J`` is computed at anchors ``ANCHOR_STEP`` apart in ``log f`` and interpolated between them.
The pressure course is a discrete nuisance with equal prior weights: ``D = -2 log mean_c
exp(-D_c / 2)``.

Reported: ``factor`` the minimiser of ``D``; the 90 % ``interval`` ``{f: D(f) - min D <=
chi2_1(0.90) = 2.706}`` (a likelihood-ratio interval: where the likelihood is flat, beyond
the limit, it reaches ``max_factor``, and it is never narrower than the data allow); the
posterior probability of each grade and of ``f >= limit_factor`` with every grade equally
probable a priori and ``log f`` uniform within each (as the generator draws the wear
factor; a prior uniform in ``log f`` over ``[1, 1e4]`` would give the last grade, wide only
because nothing changes in it, 77 % of the prior mass); ``chi2`` per channel at the best
fit (``chi^2 / dof``); and ``consistent``: the total ``chi^2 / dof`` within
``CONSISTENT_SD`` standard deviations of the chi-square distribution (plus a
``CONSISTENT_RATIO`` allowance for the linearisation), the piston orders above the noise
(``models.twin.data.MIN_SYNCHRONOUS_POWER``) and a positive fitted ``p1``. A recording the
twin cannot explain (another pump, another fault, a moved sensor) fails it. A recording
with no synchronous content at all (no comb of lines at an estimated speed, or nothing at
the piston orders of a given one) is an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from .data import MIN_SYNCHRONOUS_POWER, OrderData, as_signals, order_data
from .fit import phase_and_load

#: Coarse grid step in ``log f`` [1].
COARSE_STEP = 0.2
#: Spacing of the Jacobian anchors in ``log f`` [1].
ANCHOR_STEP = 0.5
#: Refine where ``D`` is within this of its minimum (posterior weight e^-15 and more) [1].
REFINE = 30.0
#: Keep a pressure course after the coarse pass when its ``D`` is within this of the best [1].
COURSE_MARGIN = 60.0
#: ``chi2_1`` quantile of the 90 % likelihood-ratio interval.
LR_90 = 2.705543454095404
#: Consistency: ``chi2/dof <= 1 + CONSISTENT_RATIO + CONSISTENT_SD * sqrt(2 / dof)``.
CONSISTENT_SD = 6.0
CONSISTENT_RATIO = 0.5


@dataclass(frozen=True)
class WearEstimate:
    """What ``Twin.identify`` says about one recording (see the module docstring).

    Attributes
    ----------
    factor : float
        Wear factor of the swash plate [1] (``C_Sw``, ``K_Sw`` x factor), maximum likelihood.
    interval : tuple of float
        90 % likelihood-ratio interval [1].
    grade, grade_probability, probabilities
        The most probable grade, its probability and every grade's [1].
    beyond_limit, beyond_limit_probability
        ``P(f >= limit_factor) >= 0.5`` and that probability.
    limit_factor : float or None
    chi2 : dict of str to float
        ``chi^2 / dof`` per channel at the best fit.
    chi2_total : float
        ``chi^2 / dof`` over all channels.
    consistent : bool
        The residual is what the noise explains (module docstring).
    shaft_hz, shaft_source, speed_score
        The speed used [Hz], "given" or "estimated", and the comb score of an estimate.
    course, p1, dp, start_angle
        The recording's fitted pressure course, ``p1`` [Pa], ``dp`` [Pa] (None for the
        theoretical course) and start angle [rad] (modulo ``2 pi / n``).
    log_factors, deviance
        The profile ``D(log f)`` (grid, ascending).
    """

    factor: float
    interval: tuple[float, float]
    grade: str
    grade_probability: float
    probabilities: dict[str, float]
    beyond_limit: bool
    beyond_limit_probability: float
    limit_factor: float | None
    chi2: dict[str, float]
    chi2_total: float
    consistent: bool
    shaft_hz: float
    shaft_source: str
    speed_score: float | None
    course: str
    p1: float
    dp: float | None
    start_angle: float
    name: str = "recording"
    log_factors: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    deviance: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able data (the profile as lists)."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["interval"] = list(self.interval)
        out["log_factors"] = self.log_factors.tolist()
        out["deviance"] = self.deviance.tolist()
        out["warnings"] = list(self.warnings)
        return out


@dataclass
class _Point:
    deviance: float
    logf: float
    phi: float
    beta: np.ndarray
    zeta: np.ndarray


class _Course:
    """The profile ``D(log f)`` of one recording under one pressure course."""

    def __init__(self, twin, data: OrderData, course: str, L: np.ndarray) -> None:
        self.twin = twin
        self.data = data
        self.course = course
        self.fwd = twin.forward(data.orders)
        w = math.sqrt(2.0) / data.sigma(twin.model_error)
        self.wg = (w * np.exp(twin.log_gains)[:, None]).T  # (H, C)
        self.Y = data.y * w
        self.k = data.orders
        self.L = L
        self.lower = np.array([0.0, 0.0, twin.params.p0])
        self.anchors: dict[int, np.ndarray] = {}
        self.points: dict[tuple[float, bool], _Point] = {}

    def _bases(self, f: float) -> tuple[np.ndarray, tuple]:
        solved = self.fwd.basis(self.data.omega, f, self.course, self.k)
        return solved[0] * self.wg[:, :, None], solved

    def _anchor(self, i: int) -> np.ndarray:
        """``J L`` (H, C, Z) whitened, unrotated, at ``log f = i ANCHOR_STEP``."""
        if i not in self.anchors:
            f = math.exp(i * ANCHOR_STEP)
            P, solved = self._bases(f)
            pl = phase_and_load(P, self.Y, self.k, self.twin.params.n, self.lower)
            Ju = self.fwd.jacobian(self.data.omega, f, self.course, pl.beta, self.k, solved)
            Ju = Ju * self.wg[:, :, None]
            parts = [Ju]
            if self.twin.fit_gains:
                m = P @ pl.beta  # (H, C)
                C = m.shape[1]
                Jg = np.zeros(m.shape + (C,), dtype=complex)
                Jg[:, np.arange(C), np.arange(C)] = m
                parts.append(Jg)
            self.anchors[i] = np.concatenate(parts, axis=2) @ self.L
        return self.anchors[i]

    def jacobian(self, logf: float) -> np.ndarray:
        x = logf / ANCHOR_STEP
        i = int(math.floor(x))
        t = x - i
        if t < 1e-12:
            return self._anchor(i)
        return (1 - t) * self._anchor(i) + t * self._anchor(i + 1)

    def evaluate(self, logf: float, marginal: bool = True) -> _Point:
        """``D(log f)`` (``marginal``), or the plain ``min ||r||^2`` (the unit at its MAP)."""
        key = (logf, marginal)
        if key not in self.points:
            P, _ = self._bases(math.exp(logf))
            Jz = self.jacobian(logf) if marginal else None
            pl = phase_and_load(
                P, self.Y, self.k, self.twin.params.n, self.lower, Jz, refine=marginal
            )
            self.points[key] = _Point(pl.cost + pl.logdet, logf, pl.phi, pl.beta, pl.zeta)
        return self.points[key]

    def residual(self, pt: _Point) -> tuple[np.ndarray, float]:
        """Data chi^2 per channel (C,) at a point, and the parameters it used (p_eff)."""
        P, _ = self._bases(math.exp(pt.logf))
        Jz = self.jacobian(pt.logf)
        rot = np.exp(1j * self.k * pt.phi)[:, None]
        r = self.Y.T - rot * (P @ pt.beta + Jz @ pt.zeta)
        Jf = Jz.reshape(-1, Jz.shape[-1])
        G = (Jf.real.T @ Jf.real) + (Jf.imag.T @ Jf.imag)
        n_load = 2 if self.course == "real" else 1
        p_eff = n_load + 2 + float(np.trace(np.linalg.solve(np.eye(G.shape[0]) + G, G)))
        return np.sum(np.abs(r) ** 2, axis=0), p_eff


def _grid(top: float, step: float) -> np.ndarray:
    n = max(int(math.ceil(top / step)), 1)
    return np.linspace(0.0, top, n + 1)


def _combine(devs: list[np.ndarray]) -> np.ndarray:
    """``-2 log mean_c exp(-D_c / 2)`` (equal prior weight on each course)."""
    D = np.stack(devs)
    m = D.min(axis=0)
    return m - 2.0 * np.log(np.mean(np.exp(-(D - m) / 2.0), axis=0))


def _profile(courses: list[_Course], top: float) -> tuple[np.ndarray, np.ndarray]:
    """``D`` on a coarse grid, refined (up to 4 times) where it is within ``REFINE`` of its min."""

    def deviance(grid: np.ndarray) -> np.ndarray:
        return _combine([np.array([c.evaluate(x).deviance for x in grid]) for c in courses])

    grid = _grid(top, COARSE_STEP)
    D = deviance(grid)
    for _ in range(4):
        idx = np.flatnonzero(D - D.min() <= REFINE)
        lo = grid[max(idx[0] - 1, 0)]
        hi = grid[min(idx[-1] + 1, grid.size - 1)]
        if np.sum((grid >= lo) & (grid <= hi)) >= 25 or (hi - lo) < 1e-4:
            break
        grid = np.unique(np.concatenate([grid, np.linspace(lo, hi, 25)]))
        D = deviance(grid)
    return grid, D


def _interval(grid: np.ndarray, D: np.ndarray, level: float) -> tuple[float, float]:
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


def _minimum(grid: np.ndarray, D: np.ndarray) -> float:
    i = int(np.argmin(D))
    if 0 < i < grid.size - 1:
        x0, x1, x2 = grid[i - 1 : i + 2]
        y0, y1, y2 = D[i - 1 : i + 2]
        den = (x0 - x1) * (x0 - x2) * (x1 - x2)
        a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
        b = (x2**2 * (y0 - y1) + x1**2 * (y2 - y0) + x0**2 * (y1 - y2)) / den
        if a > 0:
            return float(np.clip(-b / (2 * a), x0, x2))
    return float(grid[i])


def _prior(x: np.ndarray, grades: list[tuple[float, float]]) -> np.ndarray:
    """Prior density in ``log f``: every grade equally probable, uniform in ``log f`` within."""
    out = np.zeros_like(x)
    for lo, hi in grades:
        out[(x >= lo) & (x < hi) | ((hi == grades[-1][1]) & (x == hi))] = 1.0 / (hi - lo)
    return out / len(grades)


def _posterior_mass(
    grid: np.ndarray,
    D: np.ndarray,
    edges: list[tuple[float, float]],
    grades: list[tuple[float, float]],
) -> np.ndarray:
    """Posterior mass of each ``[lo, hi)`` in ``log f`` (``_prior`` of the ``grades``)."""
    x = np.linspace(grid[0], grid[-1], 20001)
    p = np.exp(-(np.interp(x, grid, D) - D.min()) / 2.0) * _prior(x, grades)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(x))])
    cdf /= cdf[-1]
    return np.array(
        [np.interp(min(hi, x[-1]), x, cdf) - np.interp(max(lo, x[0]), x, cdf) for lo, hi in edges]
    )


def identify(twin, recording: Any, *, shaft_hz: float | None = None) -> WearEstimate:
    """Wear factor, interval, grade probabilities and consistency of one recording.

    Parameters
    ----------
    twin : Twin
    recording : recording
        As for ``calibrate`` (one recording); it must hold every channel of the twin.
    shaft_hz : float, optional
        Shaft frequency [Hz]; default the recording's own, else estimated from it.

    Raises
    ------
    ValueError
        When a channel of the twin is missing, the samples are unusable or the piston orders
        carry no synchronous content.
    """
    sig = as_signals(recording)
    missing = [c for c in twin.channels if c not in sig.channels]
    if missing:
        raise ValueError(
            f"{sig.name}: has fewer channels than the twin: missing "
            f"{', '.join(missing)} (the twin was calibrated on "
            f"{', '.join(twin.channels)})"
        )
    with threadpool_limits(1):
        data = order_data(
            sig,
            twin.channels,
            twin.params.n,
            twin.max_order,
            shaft_hz=shaft_hz,
            check_content="lenient",
        )
        L = twin.scale_tril()
        top = math.log(twin.max_factor)
        courses = [_Course(twin, data, c, L) for c in twin.courses]
        coarse = _grid(top, COARSE_STEP)
        quick = [min(c.evaluate(x, marginal=False).deviance for x in coarse) for c in courses]
        courses = [
            c
            for c, q in zip(courses, quick, strict=True)
            if q <= min(quick) + COURSE_MARGIN * max(1.0, min(quick) / (2 * data.y.size))
        ]
        grid, D = _profile(courses, top)
    logf = _minimum(grid, D)
    lo, hi = _interval(grid, D, LR_90)
    best_c = min(courses, key=lambda c: c.evaluate(grid[int(np.argmin(D))]).deviance)
    pt = best_c.evaluate(grid[int(np.argmin(D))])
    chi2, p_eff = best_c.residual(pt)
    N = 2 * data.y.size
    dof = max(N - p_eff, 1.0)
    chi2_total = float(np.sum(chi2) / dof)
    per_dof = dof / N * 2 * data.orders.size
    content = float(np.max(data.synchronous_power()))
    consistent = (
        chi2_total <= 1.0 + CONSISTENT_RATIO + CONSISTENT_SD * math.sqrt(2.0 / dof)
        and content >= MIN_SYNCHRONOUS_POWER
        and pt.beta[1] > 0.0
    )
    edges = [(math.log(g.low), math.log(g.high)) for g in twin.grades]
    mass = _posterior_mass(grid, D, edges, edges)
    probs = {g.name: float(p) for g, p in zip(twin.grades, mass, strict=True)}
    g_best = max(probs, key=probs.get)
    lim = twin.limit_factor
    p_beyond = (
        float(_posterior_mass(grid, D, [(math.log(lim), top + 1.0)], edges)[0]) if lim else 0.0
    )
    warnings = []
    if content < MIN_SYNCHRONOUS_POWER:
        warnings.append(
            f"the piston orders of {data.shaft_hz:.4g} Hz carry no more than the "
            f"noise ({content:.3g} x one coefficient's noise power): not this pump?"
        )
    elif pt.beta[1] <= 0.0:
        warnings.append(
            "the fitted delivery pressure p1 is 0: the twin cannot explain this "
            "recording with a positive load"
        )
    if not consistent:
        warnings.append(
            f"the twin does not explain this recording (chi2/dof {chi2_total:.3g}): "
            "another pump, another fault or a moved sensor?"
        )
    if data.shaft_source == "estimated" and (data.speed_score or 0.0) < 0.5:
        warnings.append(
            f"shaft speed estimate {data.shaft_hz:.4g} Hz is uncertain (comb score "
            f"{data.speed_score:.2f})"
        )
    return WearEstimate(
        factor=float(math.exp(logf)),
        interval=(float(math.exp(lo)), float(math.exp(hi))),
        grade=g_best,
        grade_probability=probs[g_best],
        probabilities=probs,
        beyond_limit=p_beyond >= 0.5,
        beyond_limit_probability=p_beyond,
        limit_factor=lim,
        chi2={c: float(x / per_dof) for c, x in zip(twin.channels, chi2, strict=True)},
        chi2_total=chi2_total,
        consistent=bool(consistent),
        shaft_hz=data.shaft_hz,
        shaft_source=data.shaft_source,
        speed_score=data.speed_score,
        course=best_c.course,
        p1=float(pt.beta[1]),
        dp=float(pt.beta[2]) if best_c.course == "real" else None,
        start_angle=pt.phi,
        name=data.name,
        log_factors=grid,
        deviance=D - D.min(),
        warnings=tuple(warnings),
    )
