"""The hours left until a pump reaches its wear limit, from a trend of wear readings.

``forecast_limit(hours, factors, intervals, limit_factor) -> Forecast``.

**Model.** The wear factor grows from 1 at commissioning (``h = 0``) as a power of the
operating hours,

    ln f(h) = ln f_lim (h / L)^p,     L > 0, p > 0,

so ``L`` is the hour at which ``f`` reaches the limit factor ``f_lim`` and ``p`` the shape:
``p = 1`` a constant relative wear rate (``ln f`` linear in hours), ``p > 1`` accelerating
wear, ``p < 1`` running-in that slows down. Growth is monotone by construction and ``f(0) =
1`` holds exactly (the twin is calibrated on the pump as commissioned). Two parameters are
what a dozen noisy readings can determine; this law is the one ``simulate.dataset.history``
draws lives from (``docs/monitor.md`` says what that implies for the benchmark).

**Likelihood.** Each reading ``i`` (the twin's maximum-likelihood factor and 90 %
interval, or a severity model's) gives ``y_i = ln f_i`` with the SD ``s_i = (ln hi - ln lo)
/ (2 z_0.95)`` (the interval read as a normal one in ``ln f``), floored by ``model_error``.
A reading whose interval reaches the top of the range (beyond the limit the vibration stops
changing, the likelihood is flat) only says ``ln f(h_i) >= ln lo_i``: it enters as that
censored observation, ``Phi((ln f(h_i) - ln lo_i) / model_error)``.

**Posterior.** Flat priors on ``p`` in ``[p_min, p_max]`` and on ``ln L`` over ``[ln(h_1 /
10), ln(span_max h_n)]`` (``h_1``, ``h_n`` the first and the last reading's hours after
commissioning), evaluated exactly on a grid (no sampling: the posterior is two-dimensional).
The forecast at the last reading's hours ``h_n`` is the posterior of ``L - h_n``: its median
and its 5 % and 95 % quantiles, clipped at 0 (already beyond the limit).

**When it says nothing.** Fewer than two readings after commissioning give no trend; and
when the readings show too little growth, the upper quantile is set by where the prior's
range ends, not by the data. The check: the 95 % quantile of ``L`` with ``span_max`` and
with ``10 span_max`` must agree within 5 %; otherwise ``hours_to_limit`` is None and
``reason`` says why. A number is never made up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Forecast", "forecast_limit", "naive_forecast"]

_Z90 = 1.6448536269514722  # the 95 % quantile of the standard normal: 90 % two-sided


@dataclass(frozen=True)
class Forecast:
    """The hours left to the wear limit (``forecast_limit``); ``to_dict()`` for JSON.

    Attributes
    ----------
    hours_to_limit : float or None
        Posterior median of the hours from ``at_hours`` until ``f`` reaches the limit
        factor [h] (0: reached); None when the data cannot support a number.
    interval : tuple (lo, hi) or None
        Its 90 % interval [h].
    at_hours : float or None
        The hours of the last reading used [h]: when the forecast is made.
    method : str
        What was fitted.
    reason : str or None
        Why there is no number (None when there is one).
    probability_reached : float or None
        Posterior probability that the limit was reached by ``at_hours`` [1].
    readings : int
        Readings used (after commissioning).
    shape : tuple (median, lo, hi) or None
        The posterior of the shape ``p`` [1].
    curve : dict
        The fitted trend for a figure: ``hours`` [h], ``median``, ``lo``, ``hi`` of ``f``
        [1] (90 % band), out to the forecast's upper end.
    """

    hours_to_limit: float | None
    interval: tuple[float, float] | None
    at_hours: float | None
    method: str
    reason: str | None = None
    probability_reached: float | None = None
    readings: int = 0
    shape: tuple[float, float, float] | None = None
    curve: dict[str, list[float]] = field(default_factory=dict, repr=False)

    def to_dict(self, *, curve: bool = False) -> dict[str, Any]:
        """``hours_to_limit``, ``interval``, ``at_hours``, ``method``, ``reason`` and the rest
        (the fitted ``curve`` only when asked)."""
        out: dict[str, Any] = {
            "hours_to_limit": self.hours_to_limit,
            "interval": None if self.interval is None else list(self.interval),
            "at_hours": self.at_hours,
            "method": self.method,
            "reason": self.reason,
            "probability_reached": self.probability_reached,
            "readings": self.readings,
            "shape": None if self.shape is None else list(self.shape),
        }
        if curve:
            out["curve"] = {k: list(v) for k, v in self.curve.items()}
        return out


METHOD = (
    "Bayesian power law ln f = ln f_lim (h / L)^p (flat priors on p and ln L, exact grid "
    "posterior; the readings' 90 % intervals as normal in ln f, censored beyond the limit)"
)


def _quantile(grid: np.ndarray, weights: np.ndarray, q: float) -> float:
    c = np.cumsum(weights)
    c = c / c[-1]
    return float(np.interp(q, c, grid))


def _observations(
    f: np.ndarray, iv: np.ndarray, top: float, model_error: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(y, s, censored)``: each reading's ``ln f`` [1], its SD [1] and whether its interval
    reaches the top of the range ``top`` (then ``y`` is the interval's lower end)."""
    censored = iv[:, 1] >= 0.999 * top
    y = np.where(censored, np.log(iv[:, 0]), np.log(f))
    s = np.maximum((np.log(iv[:, 1]) - np.log(iv[:, 0])) / (2 * _Z90), model_error)
    # A censored reading's interval spans the flat top: its lower end is the information,
    # held to within the model error.
    s = np.where(censored, model_error, s)
    return y, s, censored


def _posterior(
    h: np.ndarray,
    y: np.ndarray,
    s: np.ndarray,
    censored: np.ndarray,
    ln_lim: float,
    p_range: tuple[float, float],
    grid: tuple[int, int],
    span: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(p, ln L, w)``: the grid of shape and life and the posterior weights on it (P, L),
    the prior of ``L`` reaching ``span`` times the last reading's hours."""
    from scipy.special import log_ndtr

    p = np.linspace(*p_range, grid[0])
    lnL = np.linspace(math.log(h.min() / 10), math.log(span * float(h.max())), grid[1])
    mu = ln_lim * (h[None, None, :] / np.exp(lnL)[None, :, None]) ** p[:, None, None]
    z = (y - mu) / s
    ll = np.where(censored, log_ndtr(-z), -0.5 * z * z).sum(axis=-1)  # (P, L)
    w = np.exp(ll - ll.max())
    return p, lnL, w / w.sum()


def forecast_limit(
    hours: Sequence[float],
    factors: Sequence[float],
    intervals: Sequence[tuple[float, float]],
    limit_factor: float,
    *,
    max_factor: float | None = None,
    model_error: float = 0.01,
    p_range: tuple[float, float] = (0.3, 5.0),
    span_max: float = 100.0,
    level: float = 0.9,
    grid: tuple[int, int] = (120, 400),
) -> Forecast:
    """Forecast the hours until the wear factor reaches ``limit_factor`` (module docstring).

    Parameters
    ----------
    hours : sequence of float
        Operating hours of each reading since commissioning [h] (commissioning itself,
        ``h = 0``, carries no information and is ignored).
    factors : sequence of float
        Each reading's wear factor [1] (maximum likelihood).
    intervals : sequence of (lo, hi)
        Each reading's 90 % interval of the factor [1].
    limit_factor : float
        The limit [1], ``> 1``.
    max_factor : float, optional
        The top of the range [1]: a reading whose interval reaches it is censored.
    model_error : float
        Floor of a reading's SD in ``ln f`` [1].
    p_range : (float, float)
        Prior range of the shape ``p`` [1].
    span_max : float
        The prior of ``L`` reaches this many times the last reading's hours [1].
    level : float
        Of the reported interval [1].
    grid : (int, int)
        Grid points in ``p`` and ``ln L``.
    """
    h = np.asarray(hours, dtype=float)
    f = np.asarray(factors, dtype=float)
    iv = np.asarray(intervals, dtype=float).reshape(-1, 2)
    if not (h.shape == f.shape and iv.shape[0] == h.size):
        raise ValueError("hours, factors and intervals must have one entry per reading")
    if not (math.isfinite(limit_factor) and limit_factor > 1):
        raise ValueError(f"limit_factor must be > 1, got {limit_factor!r}")
    good = (h > 0) & np.isfinite(h) & np.isfinite(f) & (f > 0) & np.all(iv > 0, axis=1)
    at = float(h[np.isfinite(h)].max()) if np.isfinite(h).any() else None
    if good.sum() < 2:
        return Forecast(
            None,
            None,
            at,
            METHOD,
            reason="fewer than 2 readings after commissioning: no trend",
            readings=int(good.sum()),
        )
    h, f, iv = h[good], f[good], iv[good]
    top = math.inf if max_factor is None else float(max_factor)
    y, s, censored = _observations(f, iv, top, float(model_error))
    h_now = float(h.max())
    ln_lim = math.log(limit_factor)
    p, lnL, w = _posterior(h, y, s, censored, ln_lim, p_range, grid, span_max)
    _, lnL_wide, w_wide = _posterior(h, y, s, censored, ln_lim, p_range, grid, 10 * span_max)
    q_hi = (1 + level) / 2
    L_hi = math.exp(_quantile(lnL, w.sum(axis=0), q_hi))
    L_hi_wide = math.exp(_quantile(lnL_wide, w_wide.sum(axis=0), q_hi))
    n = int(h.size)
    if abs(L_hi_wide / L_hi - 1) > 0.05:
        return Forecast(
            None,
            None,
            h_now,
            METHOD,
            readings=n,
            reason=(
                f"too little wear growth in {n} readings to bound the hours to the limit: "
                f"the {100 * q_hi:.0f} % bound is set by the prior's range (above "
                f"{span_max:g} x the {h_now:.4g} h monitored), not by the data"
            ),
        )
    wL = w.sum(axis=0)
    L_med = math.exp(_quantile(lnL, wL, 0.5))
    L_lo = math.exp(_quantile(lnL, wL, (1 - level) / 2))
    wp = w.sum(axis=1)
    shape = tuple(_quantile(p, wp, q) for q in (0.5, (1 - level) / 2, q_hi))
    reached = float(wL[np.exp(lnL) <= h_now].sum())
    curve = _curve(p, lnL, w, ln_lim, top, max(1.1 * L_hi, 1.05 * h_now), level)
    return Forecast(
        hours_to_limit=max(L_med - h_now, 0.0),
        interval=(max(L_lo - h_now, 0.0), max(L_hi - h_now, 0.0)),
        at_hours=h_now,
        method=METHOD,
        probability_reached=reached,
        readings=n,
        shape=shape,  # type: ignore[arg-type]
        curve=curve,
    )


def _curve(p, lnL, w, ln_lim, top, end, level) -> dict[str, list[float]]:
    """Median and band of ``f(h)`` over ``[0, end]`` [h] from the grid posterior."""
    keep = w > w.max() * 1e-4
    P, LL = np.meshgrid(p, lnL, indexing="ij")
    P, LL, W = P[keep], LL[keep], w[keep]
    W = W / W.sum()
    hours = np.linspace(0.0, end, 60)
    out = {"hours": hours.tolist(), "median": [], "lo": [], "hi": []}
    for hh in hours:
        lf = ln_lim * (hh / np.exp(LL)) ** P if hh > 0 else np.zeros(P.shape)
        order = np.argsort(lf)
        c = np.cumsum(W[order])
        vals = lf[order]
        for key, q in (("median", 0.5), ("lo", (1 - level) / 2), ("hi", (1 + level) / 2)):
            out[key].append(float(min(math.exp(vals[np.searchsorted(c, q * c[-1])]), top)))
    return out


def naive_forecast(hours: Sequence[float], factors: Sequence[float], limit_factor: float) -> float:
    """Hours left [h] by a straight line in ``ln f`` through the last two readings.

    ``inf`` when the last two readings show no growth (the line never reaches the limit);
    0 when the last reading is at or beyond it. The peer of ``benchmarks.monitor``.
    """
    h = np.asarray(hours, dtype=float)
    lf = np.log(np.asarray(factors, dtype=float))
    if h.size < 2:
        return math.inf
    (h1, h2), (y1, y2) = h[-2:], lf[-2:]
    ln_lim = math.log(limit_factor)
    if y2 >= ln_lim:
        return 0.0
    if y2 <= y1 or h2 <= h1:
        return math.inf
    return float((ln_lim - y2) * (h2 - h1) / (y2 - y1))
