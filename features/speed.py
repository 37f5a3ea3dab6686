"""Shaft-speed estimation from the vibration of an axial piston pump.

:func:`estimate_shaft_hz` (when the speed is not given)
-------------------------------------------------------
An ``n``-piston pump's strongest lines lie at the piston orders ``j n f`` (``f``
the shaft frequency). The estimate has three stages:

1. **Comb search** for the piston frequency ``F = n f`` over the allowed range. A
   Hann-windowed, zero-padded power spectrum is divided by its noise floor (the
   median of blocks of 64 bins), and every bin gets a *line presence* between 0
   (less than 10 dB above the floor) and 1 (more than 40 dB). The score of a
   candidate ``F`` is the mean presence at its first 12 teeth ``j F`` minus the
   largest mean presence at the fractional positions ``(j - r) F``, ``r`` in {1/2,
   1/3, 2/3, 1/4, 3/4}. Counting presence rather than power makes every harmonic
   count, strong or weak; the mean halves the score of ``F/2`` (half of its teeth
   are empty), and the penalty defeats ``2F``, ``3F`` and ``4F``, whose fractional
   positions fall on the lines that they skip. The grid is fine enough for the
   12th tooth to land within a bin of its line; the best score is a plateau around
   the true ``F``, and its centre is taken.
2. **Refinement** by interpolated peaks, harmonic by harmonic (up to 40): each
   present harmonic's peak is located by a parabola through the log power of three
   bins, and ``F`` is the weighted least-squares fit of ``f_j = j F`` (weights: the
   peaks' signal-to-floor ratio), updated after each harmonic so that the next one
   is searched where the fit predicts it. On one second of the model's signal the
   error of ``f`` is about 3e-6 relative (the bias of the interpolation).
3. **Phase slope** (:func:`refine_shaft_hz`): the exact synchronous average
   (:func:`features.synchronous_fit`) of the first and of the second half of the
   recording, at the speed so far. A speed error ``df`` turns the phase of order ``k``
   between the halves by ``2 pi k df t_2`` (``t_2`` the start of the second half); the
   weighted least-squares slope of the wrapped phase differences over the orders
   (weights: the product of the two amplitudes, summed over the channels), taken
   first over the low orders, whose phases cannot wrap, then over all, gives ``df``.
   Twice. On one second of the model's signal the error falls to about 1e-9
   relative. A rectangular least-squares average leaks a mistuned line into its
   neighbours by ``~ k df T`` of its amplitude, and the integration amplifies what
   reaches the low orders by ``1 / k^2``: the loops need this precision.

A recording longer than :data:`COMB_MAX_SAMPLES` samples per channel is searched
(stages 1-3) over its middle ``COMB_MAX_SAMPLES`` samples, and the phase slope (stage 3)
is then taken once more over the whole recording: the comb's grid and spectra grow with
the length (a ten-minute recording needed 7 GB), the phase slope's exact averages do
not (:func:`features.synchronous_fit` works in blocks), and the whole length still
sets the precision.

On a recording of another machine the estimate is still returned (it never
raises for lack of lines); its ``score`` then is low and the caller can flag it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft

from .integrate import complete_revolutions, fit_order, synchronous_fit
from .signals import check_fs

__all__ = [
    "COMB_MAX_SAMPLES",
    "DEFAULT_SHAFT_HZ_RANGE",
    "SpeedEstimate",
    "estimate_shaft_hz",
    "locate_shaft_hz",
    "refine_shaft_hz",
]

#: Shaft frequencies [Hz] searched when the speed is not given: 300 to 6000 rpm.
DEFAULT_SHAFT_HZ_RANGE: tuple[float, float] = (5.0, 100.0)

#: Samples per channel the comb search uses at most (13 s at 20 kHz): the middle of a
#: longer recording, whose whole length then refines the estimate (the module docstring).
COMB_MAX_SAMPLES = 1 << 18

_BLOCK = 64  # bins per block of the noise-floor median
_LO_DB, _HI_DB = 10.0, 40.0  # presence 0 below _LO_DB above the floor, 1 above _HI_DB
_FRACTIONS = (0.5, 1 / 3, 2 / 3, 0.25, 0.75)
_COARSE_TEETH = 12  # piston harmonics in the comb search


@dataclass(frozen=True)
class SpeedEstimate:
    """Result of :func:`estimate_shaft_hz`.

    Attributes
    ----------
    shaft_hz : float
        Estimated shaft frequency [Hz].
    score : float
        Comb score in [-1, 1] of the chosen piston frequency: near 1 when every
        piston harmonic is a clear line (an axial piston pump with ``n`` pistons),
        near 0 when the recording has no such comb.
    n_harmonics : int
        Number of piston harmonics used by the refinement (0: the coarse comb value).
    """

    shaft_hz: float
    score: float
    n_harmonics: int


def _check_n_pistons(n_pistons: int) -> int:
    if isinstance(n_pistons, bool) or int(n_pistons) != n_pistons or n_pistons < 1:
        raise ValueError(f"n_pistons must be a positive integer, got {n_pistons!r}")
    return int(n_pistons)


def _check_range(shaft_hz_range: tuple[float, float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in shaft_hz_range)
    except (TypeError, ValueError):
        raise ValueError(
            f"shaft_hz_range must be (low, high) [Hz], got {shaft_hz_range!r}"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"shaft_hz_range must be 0 < low < high [Hz], got {shaft_hz_range!r}")
    return lo, hi


def _presence(power: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signal-to-floor ratio and line presence in [0, 1] of power spectra (C, M)."""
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


def estimate_shaft_hz(
    acceleration: np.ndarray,
    fs: float,
    *,
    n_pistons: int = 7,
    shaft_hz_range: tuple[float, float] = DEFAULT_SHAFT_HZ_RANGE,
    max_harmonics: int = 40,
    refine: bool = True,
) -> SpeedEstimate:
    """Estimate the shaft frequency of an ``n_pistons``-piston pump from its vibration.

    Parameters
    ----------
    acceleration : array_like, shape (N,) or (C, N)
        One channel, or several channels recorded together (their evidence is
        combined) [m/s^2].
    fs : float
        Sampling rate [Hz].
    n_pistons : int
        Number of pistons ``n``; the lines searched are at ``j n f``.
    shaft_hz_range : (float, float)
        Shaft frequencies searched [Hz]; the piston frequency ``n f`` must fall below
        ``fs / 2``.
    max_harmonics : int
        Highest piston harmonic tried by the refinement.
    refine : bool
        Refine the estimate by the phase slope (:func:`refine_shaft_hz`, stage 3).

    Returns
    -------
    SpeedEstimate

    Raises
    ------
    ValueError
        On non-finite or constant input, or a range that ``fs`` cannot resolve.
    """
    n = _check_n_pistons(n_pistons)
    lo, hi = _check_range(shaft_hz_range)
    x = np.atleast_2d(np.asarray(acceleration, dtype=float))
    if x.ndim != 2 or x.shape[-1] < 16:
        raise ValueError(f"acceleration must have shape (N,) or (C, N) with N >= 16, got {x.shape}")
    check_fs(fs)
    if not np.all(np.isfinite(x)):
        raise ValueError("acceleration holds NaN or infinite samples")
    N = x.shape[-1]
    if N > COMB_MAX_SAMPLES:  # the comb on the middle, the phase slope on everything
        a = (N - COMB_MAX_SAMPLES) // 2
        est = estimate_shaft_hz(
            x[:, a : a + COMB_MAX_SAMPLES],
            fs,
            n_pistons=n,
            shaft_hz_range=(lo, hi),
            max_harmonics=max_harmonics,
            refine=refine,
        )
        f_hat = est.shaft_hz
        if refine and est.n_harmonics:
            f_ref = refine_shaft_hz(x, fs, f_hat)
            if abs(f_ref / f_hat - 1) < 1e-3:  # a phase slope only corrects, never jumps
                f_hat = f_ref
        return SpeedEstimate(shaft_hz=f_hat, score=est.score, n_harmonics=est.n_harmonics)
    x = x - x.mean(axis=-1, keepdims=True)
    if not np.any(np.abs(x) > 0):
        raise ValueError("acceleration is constant: no shaft speed can be estimated")
    nyq = fs / 2
    F_lo, F_hi = n * lo, min(n * hi, 0.99 * nyq)
    if F_lo >= F_hi:
        raise ValueError(
            f"fs = {fs:g} Hz cannot resolve the first piston order {n} at the lowest "
            f"shaft speed {lo:g} Hz searched"
        )
    nfft = scipy.fft.next_fast_len(2 * N, real=True)
    win = np.hanning(N + 2)[1:-1]
    power = np.abs(scipy.fft.rfft(x * win, n=nfft, axis=-1)) ** 2
    ratio, pres = _presence(power)
    df = fs / nfft
    M = pres.size

    # Stage 1: comb over a grid fine enough that the last tooth lands within a bin of its line.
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
    F_cur = float(0.5 * (F[lo_i] + F[hi_i]))
    F0 = F_cur

    # Stage 2: interpolated peaks, harmonic by harmonic, each predicted from the fit so far.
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
    F_hat = F_cur if used else F0
    if not (F_lo * 0.99 <= F_hat <= F_hi * 1.01):
        F_hat, used = F0, 0
    f_hat = float(F_hat) / n
    if refine and used:
        f_ref = refine_shaft_hz(x, fs, f_hat)
        if abs(f_ref / f_hat - 1) < 1e-3:  # a phase slope only corrects, never jumps
            f_hat = f_ref
    return SpeedEstimate(shaft_hz=f_hat, score=best, n_harmonics=used)


def _phase_slope(c1: np.ndarray, c2: np.ndarray, t2: float, f: float) -> float:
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


def refine_shaft_hz(
    signal: np.ndarray, fs: float, shaft_hz: float, *, iterations: int = 2
) -> float:
    """Refine a shaft-frequency estimate [Hz] by the phase slope between two halves.

    Parameters
    ----------
    signal : array_like, shape (N,) or (C, N)
        Channels recorded together [any unit].
    fs : float
        Sampling rate [Hz].
    shaft_hz : float
        The estimate to refine [Hz]; it must be within about ``1 / (2 k_max T)`` of the
        truth for the orders that carry the signal (the comb stage of
        :func:`estimate_shaft_hz` is).
    iterations : int
        Passes (each uses the speed of the previous one).

    Returns
    -------
    float
        The refined shaft frequency [Hz]; the input when the recording holds fewer than
        two complete revolutions per half.

    Notes
    -----
    See the module docstring (stage 3). Each pass costs two exact synchronous averages
    of half the recording.
    """
    x = np.atleast_2d(np.asarray(signal, dtype=float))
    N = x.shape[-1]
    h = N // 2
    f = float(shaft_hz)
    for _ in range(int(iterations)):
        if complete_revolutions(h, fs, f) < 2:
            return f
        max_order = fit_order(fs, f, h / fs)
        if max_order < 1:
            return f
        c1 = synchronous_fit(x[:, :h], fs, f, max_order).coefficients
        c2 = synchronous_fit(x[:, h : 2 * h], fs, f, max_order).coefficients
        f = f + _phase_slope(c1, c2, h / fs, f)
    return f


#: The window's strongest bin is the shaft's once-per-revolution line when it holds this many
#: times the median power of ``[f/2, 3f/2]`` [1] (7.8 dB). White noise alone (3 channels,
#: 1 s at 20 kHz, 5 % window at 25 Hz) gives a median of 1.7, a 99th percentile of 4.3 and
#: a largest value of 4.9 in 200 draws; the once-per-revolution lines of the recordings in
#: ``../shared/realdata`` stand 9 to 800 times above that floor.
_ONE_X_PROMINENCE = 6.0


def locate_shaft_hz(
    signal: np.ndarray,
    fs: float,
    nominal_hz: float,
    *,
    tolerance: float = 0.05,
    comb_orders: int = 40,
) -> float:
    """The shaft frequency [Hz] of any rotating machine, from a nominal value within ``tolerance``.

    A set point (a speed on a name plate or in a file name) is a starting value: an
    induction motor runs a few percent below its synchronous speed, by a slip that
    changes with the load. The shaft's lines are searched within ``nominal_hz (1 +-
    tolerance)``:

    1. the **once-per-revolution line** (unbalance; nearly every rotating machine has
       one): the strongest bin of the zero-padded Hann spectrum (all channels, each
       normalised by its power) in the window, when it stands at least 6 times (7.8 dB)
       above the median of ``[f/2, 3f/2]``;
    2. else the **comb**: the frequency ``g`` in the window that maximises ``sum_k log(1 +
       P(k g) / m_k)``, ``k = 1 ... comb_orders``, ``m_k`` the median power of order ``k``'s
       own window (a machine with no line at order 1, such as a piston pump whose lines are
       at the piston orders; the logarithm counts how many orders hold a line, so one
       strong line that some order of a wrong ``g`` happens to meet does not win);
    3. the phase slope between the two halves (:func:`refine_shaft_hz`), kept when it
       stays within the window.

    Supply-frequency lines (the electrical family of a motor's synchronous speed, a few
    percent above the shaft) have no line at the shaft's order 1, so step 1 does not take
    them; keep ``tolerance`` below the slip plus the set point's error when it can be
    told, and give a measured speed (a tachometer) where there is one.

    Parameters
    ----------
    signal : array_like, shape (N,) or (C, N)
        Channels recorded together [any unit].
    fs : float
        Sampling rate [Hz].
    nominal_hz : float
        The nominal shaft frequency [Hz].
    tolerance : float
        Relative half-width of the search window [1]; 0 returns ``nominal_hz``.
    comb_orders : int
        Orders of the comb of step 2.

    Returns
    -------
    float
        The shaft frequency [Hz].
    """
    f0 = float(nominal_hz)
    if not (math.isfinite(f0) and f0 > 0):
        raise ValueError(f"nominal_hz must be a positive frequency [Hz], got {nominal_hz!r}")
    if not (math.isfinite(tolerance) and 0 <= tolerance < 0.5):
        raise ValueError(f"tolerance must be in [0, 0.5), got {tolerance!r}")
    if tolerance == 0:
        return f0
    x = np.atleast_2d(np.asarray(signal, dtype=float))
    x = x - x.mean(axis=-1, keepdims=True)
    N = x.shape[-1]
    lo, hi = f0 * (1 - tolerance), f0 * (1 + tolerance)
    if hi >= fs / 2:
        raise ValueError(f"nominal shaft frequency {f0:.4g} Hz is not below fs/2 = {fs / 2:g} Hz")
    nfft = scipy.fft.next_fast_len(8 * N, real=True)
    win = np.hanning(N + 2)[1:-1]
    P = np.abs(scipy.fft.rfft(x * win, n=nfft, axis=-1)) ** 2
    total = P.sum(axis=-1, keepdims=True)
    P = (P / np.where(total > 0, total, 1.0)).sum(axis=0)
    df = fs / nfft
    f = np.arange(P.size) * df
    inw = (f >= lo) & (f <= hi)
    if inw.sum() < 3:
        return f0
    Pw = P[inw]
    med = float(np.median(P[(f >= 0.5 * f0) & (f <= 1.5 * f0)]))
    i = int(np.argmax(Pw))
    if med > 0 and Pw[i] >= _ONE_X_PROMINENCE * med:
        g = float(f[inw][i])
    else:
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
        g = float(grid[int(np.argmax(score))])
    r = refine_shaft_hz(x, fs, g)
    r = refine_shaft_hz(x, fs, r) if lo <= r <= hi else r
    return float(r) if lo <= r <= hi else g
