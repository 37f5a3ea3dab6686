"""The argument checks and comb-search stages of :func:`features.speed_estimate.estimate_shaft_hz`.

Private to :mod:`features.speed_estimate` (and :mod:`features.speed`), whose docstring
describes the method: the line presence of a power spectrum (:func:`presence`), the comb
over the piston frequency (stage 1, :func:`comb_search`), the interpolated peaks harmonic by
harmonic (stage 2, :func:`interpolated_peaks`) and the phase slope between two halves
(stage 3, :func:`phase_slope`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .signals import check_fs

_BLOCK = 64  # bins per block of the noise-floor median
_LO_DB, _HI_DB = 10.0, 40.0  # presence 0 below _LO_DB above the floor, 1 above _HI_DB
_FRACTIONS = (0.5, 1 / 3, 2 / 3, 0.25, 0.75)
_COARSE_TEETH = 12  # piston harmonics in the comb search


def check_n_pistons(n_pistons: int) -> int:
    if isinstance(n_pistons, bool) or int(n_pistons) != n_pistons or n_pistons < 1:
        raise ValueError(f"n_pistons must be a positive integer, got {n_pistons!r}")
    return int(n_pistons)


def check_range(shaft_hz_range: tuple[float, float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in shaft_hz_range)
    except (TypeError, ValueError):
        raise ValueError(
            f"shaft_hz_range must be (low, high) [Hz], got {shaft_hz_range!r}"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"shaft_hz_range must be 0 < low < high [Hz], got {shaft_hz_range!r}")
    return lo, hi


def checked_channels(acceleration: Any, fs: float) -> np.ndarray:
    """The channels (C, N) as float64 (no copy when they are), or ``ValueError``."""
    x = np.atleast_2d(np.asarray(acceleration, dtype=float))
    if x.ndim != 2 or x.shape[-1] < 16:
        raise ValueError(f"acceleration must have shape (N,) or (C, N) with N >= 16, got {x.shape}")
    check_fs(fs)
    if not np.all(np.isfinite(x)):
        raise ValueError("acceleration holds NaN or infinite samples")
    return x


def power_of_two_scaled(x: np.ndarray) -> np.ndarray:
    """``x`` times the exact power of two that brings its peak into [0.5, 1): exact in binary
    floating point, so that what is computed from it is scale-free (no overflow or underflow
    in its spectra at any magnitude float64 holds)."""
    peak = float(np.max(np.abs(x)))
    return np.ldexp(x, -int(np.frexp(peak)[1])) if peak > 0 else x


def stacked_channels(signals: Any) -> np.ndarray:
    """The channels (C, N) of a recording, a mapping ``{name: samples}`` or an array."""
    chans = getattr(signals, "channels", signals)
    if isinstance(chans, Mapping):
        return np.stack([np.asarray(v, dtype=float).ravel() for v in chans.values()])
    return np.atleast_2d(np.asarray(chans, dtype=float))


def presence(power: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signal-to-floor ratio [1] and line presence in [0, 1] of power spectra (C, M)."""
    C, M = power.shape
    nb = max(1, M // _BLOCK)
    blocks = power[:, : nb * _BLOCK].reshape(C, nb, -1)
    med = np.median(blocks, axis=-1)  # (C, nb)
    centres = (np.arange(nb) + 0.5) * (M / nb)
    floor = np.stack([np.interp(np.arange(M), centres, m) for m in med])
    tiny = np.finfo(float).tiny
    peak = power.max(axis=-1, keepdims=True)
    floor = np.maximum(floor, np.maximum(peak * 1e-30, tiny))  # noiseless: numerical floor
    ratio = (power / floor).mean(axis=0)
    db = 10 * np.log10(np.maximum(ratio, tiny))
    pres = np.clip((db - _LO_DB) / (_HI_DB - _LO_DB), 0.0, 1.0)
    # A line is present at a bin when it is present at the bin or a neighbour.
    pres = np.maximum(pres, np.maximum(np.roll(pres, 1), np.roll(pres, -1)))
    return ratio, pres


def comb_search(
    pres: np.ndarray, df: float, F_lo: float, F_hi: float, nyq: float
) -> tuple[float, float]:
    """Stage 1: the piston frequency [Hz] of the best comb score, and that score [1].

    Parameters
    ----------
    pres : ndarray (M,)
        Line presence per bin (:func:`presence`).
    df : float
        Bin width [Hz].
    F_lo, F_hi : float
        Piston frequencies searched [Hz].
    nyq : float
        Nyquist frequency [Hz].
    """
    M = pres.size
    # A grid fine enough that the last tooth lands within a bin of its line.
    n_teeth = int(max(1, min(_COARSE_TEETH, math.floor(0.95 * nyq / F_lo))))
    step = df / n_teeth
    F = np.arange(F_lo, F_hi + step, step)
    j = np.arange(1, n_teeth + 1, dtype=float)

    def mean_presence(offset: float) -> np.ndarray:
        f = np.outer(F, j - offset)  # (G, n_teeth)
        valid = f < 0.95 * nyq
        idx = np.minimum(np.rint(f / df).astype(np.int64), M - 1)
        vals = np.where(valid, pres[idx], 0.0)
        return vals.sum(axis=1) / np.maximum(valid.sum(axis=1), 1)

    score = mean_presence(0.0) - np.max([mean_presence(r) for r in _FRACTIONS], axis=0)
    i = int(np.argmax(score))
    best = float(score[i])
    # The best score is a plateau (every tooth within the dilated line): take its centre.
    top = score >= best - 1e-9
    lo_i, hi_i = i, i
    while lo_i > 0 and top[lo_i - 1]:
        lo_i -= 1
    while hi_i < F.size - 1 and top[hi_i + 1]:
        hi_i += 1
    return float(0.5 * (F[lo_i] + F[hi_i])), best


def interpolated_peaks(
    ratio: np.ndarray, pres: np.ndarray, F0: float, df: float, nyq: float, max_harmonics: int
) -> tuple[float, int]:
    """Stage 2: the piston frequency [Hz] fitted to the interpolated peaks, and their count.

    Each harmonic ``j`` up to ``max_harmonics`` is searched where the fit so far predicts
    it (starting from ``F0`` [Hz]); a parabola through the log ratio of three bins places
    its peak, and the fit of ``f_j = j F`` is weighted by the peak's signal-to-floor
    ratio. With no present harmonic, ``F0`` and 0.
    """
    M = pres.size
    F_cur = F0
    num = den = 0.0
    used = 0
    logr = np.log(np.maximum(ratio, np.finfo(float).tiny))
    for jj in range(1, max_harmonics + 1):
        f = jj * F_cur
        if f >= 0.95 * nyq:
            break
        b = int(round(f / df))
        lo_b, hi_b = max(b - 2, 1), min(b + 3, M - 1)
        if lo_b >= hi_b:
            break
        p = lo_b + int(np.argmax(ratio[lo_b:hi_b]))
        if pres[p] < 0.5 or p <= 0 or p >= M - 1:
            continue
        y0, y1, y2 = logr[p - 1], logr[p], logr[p + 1]
        d = y0 - 2 * y1 + y2
        delta = 0.5 * (y0 - y2) / d if d < 0 else 0.0
        fk = (p + float(np.clip(delta, -0.5, 0.5))) * df
        wgt = min(float(ratio[p]), 1e6)
        num += wgt * jj * fk
        den += wgt * jj * jj
        used += 1
        F_cur = num / den
    return (F_cur if used else F0), used


def phase_slope(c1: np.ndarray, c2: np.ndarray, t2: float, f: float) -> float:
    """Speed error [Hz] from the order coefficients (C, L + 1) of two halves starting 0, t2 [s]."""
    k = np.arange(c1.shape[-1])
    # The second half's angle reference is its own first sample: undo the nominal turn.
    ratio = c2 * np.conj(c1) * np.exp(-2j * math.pi * k * f * t2)
    w = np.abs(ratio).sum(axis=0)
    z = ratio.sum(axis=0)  # channels combined with their amplitude weights
    phi = np.angle(z)
    w[0] = 0.0
    if not np.any(w > 0):
        return 0.0
    # Low orders first (their phase cannot wrap for any error the comb stage leaves),
    # then every order, each time around the slope predicted so far.
    df = 0.0
    for top in (min(k[-1], 20), k[-1]):
        m = (k >= 1) & (k <= top) & (w > 0)
        if not m.any():
            continue
        pred = 2 * math.pi * k[m] * df * t2
        res = np.angle(np.exp(1j * (phi[m] - pred)))
        kk = 2 * math.pi * k[m] * t2
        df += float(np.sum(w[m] * kk * res) / np.sum(w[m] * kk * kk))
    return df


def one_x_or_comb(
    P: np.ndarray, df: float, f0: float, lo: float, hi: float, fs: float, comb_orders: int
) -> float | None:
    """Steps 1-2 of :func:`features.speed_estimate.locate_shaft_hz`: the shaft frequency [Hz] in
    ``[lo, hi]`` of a normalised power spectrum ``P`` (bins of ``df`` [Hz]), or None when
    the window holds fewer than three bins."""
    f = np.arange(P.size) * df
    inw = (f >= lo) & (f <= hi)
    if inw.sum() < 3:
        return None
    Pw = P[inw]
    med = float(np.median(P[(f >= 0.5 * f0) & (f <= 1.5 * f0)]))
    i = int(np.argmax(Pw))
    if med > 0 and Pw[i] >= ONE_X_PROMINENCE * med:
        return float(f[inw][i])
    K = max(1, min(int(comb_orders), int((0.95 * fs / 2) // hi)))
    step = df / K
    grid = np.arange(lo, hi + step, step)
    score = np.zeros(grid.size)
    for k in range(1, K + 1):
        idx = np.minimum(np.rint(k * grid / df).astype(np.int64), P.size - 1)
        band = P[(f >= k * lo) & (f <= k * hi)]
        m = float(np.median(band)) if band.size else 0.0
        if m > 0:  # log: the number of orders with a line counts, not the strongest one
            score += np.log1p(P[idx] / m)
    return float(grid[int(np.argmax(score))])


#: The window's strongest bin is the shaft's once-per-revolution line when it holds this many
#: times the median power of ``[f/2, 3f/2]`` [1] (7.8 dB). White noise alone (3 channels,
#: 1 s at 20 kHz, 5 % window at 25 Hz) gives a median of 1.7, a 99th percentile of 4.3 and
#: a largest value of 4.9 in 200 draws; the once-per-revolution lines of the recordings in
#: ``../shared/realdata`` stand 9 to 800 times above that floor.
ONE_X_PROMINENCE = 6.0
