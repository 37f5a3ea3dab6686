"""The shaft speed estimated from a recording's vibration, when it is not given.

:func:`estimate_shaft_hz` (a piston pump: the comb of piston orders) and
:func:`locate_shaft_hz` (any rotating machine, from a nominal speed), both refined by the
phase slope of :func:`refine_shaft_hz`. The rule that decides when to estimate (a given
speed, else a tachometer, else this estimate) is :func:`features.speed.resolve_shaft_hz`;
the comb's argument checks and search stages are :mod:`features._comb`.

:func:`estimate_shaft_hz`
-------------------------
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
   Twice (:func:`refine_shaft_hz`, ``iterations=2``). On one second of the model's
   signal the error falls to about 1e-9 relative. A rectangular least-squares average
   leaks a mistuned line into its neighbours by ``~ k df T`` of its amplitude, and the
   integration amplifies what reaches the low orders by ``1 / k^2``: the loops need
   this precision.

The estimate is scale-free: the channels searched are first multiplied by the exact power
of two that brings their peak into [0.5, 1) (any magnitude float64 holds gives the same
speed).
The one excerpt rule: a recording longer than :data:`COMB_MAX_SAMPLES` samples per channel
is searched (stages 1-3) over its middle ``COMB_MAX_SAMPLES`` samples, and the phase
slope (stage 3) is then taken once more over the whole recording: the comb's grid and
spectra grow with the length (a ten-minute recording needed 7 GB), the phase slope's
exact averages do not (:func:`features.synchronous_fit` works in blocks), and the whole
length still sets the precision.

On a recording of another machine the estimate is still returned (it never
raises for lack of lines); its ``score`` then is low and the caller can flag it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft

from ._comb import (
    check_n_pistons,
    check_range,
    checked_channels,
    comb_search,
    interpolated_peaks,
    one_x_or_comb,
    phase_slope,
    power_of_two_scaled,
    presence,
)
from .integrate import complete_revolutions, fit_order, synchronous_fit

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


def _phase_slope_kept(x: np.ndarray, fs: float, f_hat: float) -> float:
    """The phase-slope refinement of ``f_hat`` [Hz] when it only corrects (< 1e-3)."""
    f_ref = refine_shaft_hz(x, fs, f_hat)
    return f_ref if abs(f_ref / f_hat - 1) < 1e-3 else f_hat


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
    n = check_n_pistons(n_pistons)
    lo, hi = check_range(shaft_hz_range)
    x = checked_channels(acceleration, fs)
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
            f_hat = _phase_slope_kept(x, fs, f_hat)
        return SpeedEstimate(shaft_hz=f_hat, score=est.score, n_harmonics=est.n_harmonics)
    x = power_of_two_scaled(x)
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
    ratio, pres = presence(power)
    df = fs / nfft
    F0, best = comb_search(pres, df, F_lo, F_hi, nyq)  # stage 1
    F_hat, used = interpolated_peaks(ratio, pres, F0, df, nyq, max_harmonics)  # stage 2
    if not (F_lo * 0.99 <= F_hat <= F_hi * 1.01):
        F_hat, used = F0, 0
    f_hat = float(F_hat) / n
    if refine and used:  # stage 3
        f_hat = _phase_slope_kept(x, fs, f_hat)
    return SpeedEstimate(shaft_hz=f_hat, score=best, n_harmonics=used)


def refine_shaft_hz(
    signal: np.ndarray,
    fs: float,
    shaft_hz: float,
    *,
    iterations: int = 2,
    window: tuple[float, float] | None = None,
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
    window : (float, float), optional
        Shaft frequencies [Hz] the refinement must stay within: a pass that leaves
        them returns ``shaft_hz`` unrefined.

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
        f = f + phase_slope(c1, c2, h / fs, f)
        if window is not None and not (window[0] <= f <= window[1]):
            return float(shaft_hz)
    return f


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
    3. the phase slope between the two halves (:func:`refine_shaft_hz`, four passes that
       stay within the window, else ``g``).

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
    g = one_x_or_comb(P, fs / nfft, f0, lo, hi, fs, comb_orders)  # steps 1-2
    if g is None:
        return f0
    return float(refine_shaft_hz(x, fs, g, iterations=4, window=(lo, hi)))  # step 3
