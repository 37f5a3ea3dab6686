"""What may have changed since commissioning: the twin's hypotheses, their priors, the integrals.

Each hypothesis ``h`` says which part of the pump (or of its measurement) changed; its
marginal likelihood ``p(y | h) = int p(y | h, x) p(x | h) dx`` integrates over that part's
factor ``x`` with the hypothesis' prior, and the posterior is ``P(h | y) ~ P(h) p(y | h)``
(``posterior``). ``-2 log p(y | h, x)`` is the deviance ``D`` of ``models.twin.identification``
(every recording's nuisance, the unit's remaining uncertainty and the gain drift already
integrated out), computed on grids in ``log x``.

* ``none``: nothing changed (the recording is the pump as commissioned).
* ``swash_plate``: ``C_Sw``, ``K_Sw`` x ``f``; every grade equally probable, ``log f`` uniform
  within it (as the generator draws it).
* ``bearing1`` ... ``separator_spring``: that element's ``C``, ``K`` x ``x``
  (``simulate.element_wear``); ``log x`` uniform on ``[-log 4, log 4]``.
* ``swash_plate+<element>``: both, the two priors independent.
* ``sensor_gain``: one channel's gain (which one: equally probable), ``log g ~ N(0,
  SENSOR_GAIN_SD^2)``; ``sensor_sign``: one channel's sign; ``sensor_gains``: every channel's
  gain by a common factor, ``log g ~ N(0, SENSOR_GAIN_SD^2)``.
* ``speed_fluctuation``: nothing in the pump; the shaft speed fluctuated in the recording.

The measurement hypotheses say the pump is unchanged: they are evaluated at ``f = 1``. Every
hypothesis already allows a gain drift of each channel and of all together (``DRIFT_SD``,
``COMMON_SD``): ``sensor_gain`` and ``sensor_gains`` are changes beyond that drift.
``speed_fluctuation`` is not a likelihood: the recording's speed fluctuation is measured and
undone before anything else (``features.tracking``), and when it was significant the mass of
``none`` is given to it (the pump did not change; the reading moved because the speed did).

``PRIORS`` are the defaults: the swash plate (the element the model was built to diagnose)
and no change at all share 60 %, the other elements alone 15 %, the swash plate with one of
them 12 %, the measurement 13 %. The separator spring is in the list but this model cannot
see it (``K_P`` is 5.6e-4 of ``n K_Hz`` beside it: ``docs/model.md``); its likelihood is that
of ``none``, so it only ever shares ``none``'s mass in proportion to its prior.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: The other elements (``simulate.WEAR_ELEMENTS`` but the swash plate).
ELEMENTS: tuple[str, ...] = (
    "bearing1",
    "bearing2",
    "bearing3",
    "valve_plate",
    "piston_cylinder",
    "separator_spring",
)
#: The measurement hypotheses.
MEASUREMENT: tuple[str, ...] = ("sensor_gain", "sensor_sign", "sensor_gains", "speed_fluctuation")
#: Range of another element's factor [1]: ``log x`` uniform on ``[-log R, log R]``.
ELEMENT_RANGE = 4.0
#: Prior SD of a channel's log gain drift since commissioning, in every hypothesis [1].
DRIFT_SD = 0.1
#: Prior SD of a common log gain drift of all channels, in every hypothesis [1].
COMMON_SD = 0.1
#: Prior SD of the log gain of ``sensor_gain`` / ``sensor_gains`` [1].
SENSOR_GAIN_SD = 0.5


def default_priors(elements: Sequence[str] = ELEMENTS) -> dict[str, float]:
    """``PRIORS`` for the given elements (module docstring), summing to 1."""
    out = {"none": 0.30, "swash_plate": 0.30}
    for e in elements:
        out[e] = 0.15 / len(elements)
    for e in elements:
        out[f"swash_plate+{e}"] = 0.12 / len(elements)
    for m in MEASUREMENT:
        out[m] = 0.13 / len(MEASUREMENT)
    total = sum(out.values())
    return {k: v / total for k, v in out.items()}


#: Prior probability of each hypothesis.
PRIORS: dict[str, float] = default_priors()


def log_mean_exp(values: np.ndarray, weights: np.ndarray | None = None) -> float:
    """``log sum_i w_i exp(v_i)`` (weights summing to 1), computed stably."""
    v = np.asarray(values, dtype=float)
    w = np.full(v.shape, 1.0 / v.size) if weights is None else np.asarray(weights, dtype=float)
    m = float(np.max(v))
    return m + math.log(float(np.sum(w * np.exp(v - m))))


def log_evidence_1d(grid: np.ndarray, D: np.ndarray, density) -> float:
    """``log int exp(-D(x)/2) p(x) dx`` on a grid (``D`` interpolated linearly, 4001 points)."""
    x = np.linspace(grid[0], grid[-1], 4001)
    Dx = np.interp(x, grid, D)
    p = density(x)
    m = float(np.min(Dx))
    f = np.exp(-(Dx - m) / 2.0) * p
    return -m / 2.0 + math.log(max(float(np.trapezoid(f, x)), 1e-300))


def uniform_density(lo: float, hi: float):
    """The density of ``U(lo, hi)`` in ``log x`` as a function."""

    def density(x: np.ndarray) -> np.ndarray:
        return np.where((x >= lo) & (x <= hi), 1.0 / (hi - lo), 0.0)

    return density


def grade_density(edges: Sequence[tuple[float, float]]):
    """Every grade ``[lo, hi)`` (in ``log f``) equally probable, uniform within it."""
    edges = list(edges)

    def density(x: np.ndarray) -> np.ndarray:
        out = np.zeros_like(x)
        for lo, hi in edges:
            inside = (x >= lo) & (x < hi) | ((hi == edges[-1][1]) & (x == hi))
            out[inside] = 1.0 / (hi - lo)
        return out / len(edges)

    return density


def posterior(log_evidence: dict[str, float], priors: dict[str, float]) -> dict[str, float]:
    """``P(h | y)`` from ``log p(y | h)`` and ``P(h)`` (hypotheses without evidence: 0)."""
    names = [h for h in log_evidence if priors.get(h, 0.0) > 0]
    logs = np.array([math.log(priors[h]) + log_evidence[h] for h in names])
    m = float(np.max(logs))
    w = np.exp(logs - m)
    w /= w.sum()
    out = {h: 0.0 for h in priors}
    out.update({h: float(p) for h, p in zip(names, w, strict=True)})
    return out
