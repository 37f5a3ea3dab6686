"""Phase trajectories from acceleration, and the shaft speed when it is not given.

:func:`phase_trajectory` turns one accelerometer channel into one synchronously
averaged revolution of displacement, velocity and acceleration (see
:mod:`features.integrate` for the drift-free integration).

Shaft-speed estimation (:func:`estimate_shaft_hz`)
--------------------------------------------------
An ``n``-piston pump's strongest lines lie at the piston orders ``j n f`` (``f``
the shaft frequency). The estimate has two stages:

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
   error of ``f`` is about 3e-6 relative (the bias of the interpolation), far below
   the ``1 / (K R)`` (~2e-4 for order 196 over 25 revolutions) that the synchronous
   average needs.

On a recording of another machine the estimate is still returned (it never
raises for lack of lines); its ``score`` then is low and the caller can flag it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft

from .descriptors import trajectory_descriptors
from .integrate import (
    complete_revolutions,
    highest_order,
    integrate_orders,
    synchronous_orders,
    synthesize_revolution,
)

__all__ = [
    "DEFAULT_SHAFT_HZ_RANGE",
    "SpeedEstimate",
    "Trajectory",
    "estimate_shaft_hz",
    "phase_trajectory",
    "trajectories",
]

#: Shaft frequencies [Hz] searched when the speed is not given: 300 to 6000 rpm.
DEFAULT_SHAFT_HZ_RANGE: tuple[float, float] = (5.0, 100.0)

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
    harmonics : int
        Number of piston harmonics used by the refinement (0: the coarse comb value).
    """

    shaft_hz: float
    score: float
    harmonics: int


@dataclass(frozen=True)
class Trajectory:
    """One synchronously averaged revolution of a channel.

    Attributes
    ----------
    displacement : ndarray (S,)
        Displacement [m] over one revolution, ``S`` samples uniform in shaft angle
        starting at the angle of the recording's first sample; mean removed.
    velocity : ndarray (S,)
        Velocity [m/s], same samples; mean removed.
    acceleration : ndarray (S,)
        The synchronous average of the acceleration [m/s^2]; mean removed.
    shaft_hz : float
        Shaft frequency used [Hz], given or estimated.
    revolutions : int
        Number of complete revolutions averaged.
    coefficients : ndarray (K + 1,) complex
        Order amplitudes of the averaged acceleration [m/s^2], orders ``0 ... K``
        (``a(theta) = sum_k Re(c_k exp(i k theta))``); ``c_0`` is the recording's mean.
    n_pistons : int
        Number of pistons (times the loop is traced per revolution).
    shaft_hz_estimated : bool
        True when ``shaft_hz`` was estimated from the signal.
    speed_score : float
        The estimate's comb score (see :class:`SpeedEstimate`); NaN when given.
    """

    displacement: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    shaft_hz: float
    revolutions: int
    coefficients: np.ndarray
    n_pistons: int = 7
    shaft_hz_estimated: bool = False
    speed_score: float = float("nan")

    @property
    def samples_per_rev(self) -> int:
        """Number of samples ``S`` of the revolution."""
        return int(self.displacement.size)

    @property
    def max_order(self) -> int:
        """Highest shaft order ``K`` kept."""
        return int(self.coefficients.shape[-1] - 1)

    def descriptors(self, plane: str = "xv", *, n_fourier: int = 3) -> dict[str, float]:
        """:func:`features.trajectory_descriptors` of the ``"xv"`` or ``"va"`` plane."""
        if plane == "xv":
            return trajectory_descriptors(self.displacement, self.velocity,
                                          cycles=self.n_pistons, n_fourier=n_fourier)
        if plane == "va":
            return trajectory_descriptors(self.velocity, self.acceleration, cycles=self.n_pistons,
                                          n_fourier=n_fourier, labels=("v", "a"))
        raise ValueError(f"plane must be 'xv' or 'va', got {plane!r}")


def _check_n_pistons(n_pistons: int) -> int:
    if isinstance(n_pistons, bool) or int(n_pistons) != n_pistons or n_pistons < 1:
        raise ValueError(f"n_pistons must be a positive integer, got {n_pistons!r}")
    return int(n_pistons)


def _check_range(shaft_hz_range: tuple[float, float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in shaft_hz_range)
    except (TypeError, ValueError):
        raise ValueError(
            f"shaft_hz_range must be (low, high) [Hz], got {shaft_hz_range!r}") from None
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
        Most piston harmonics used in the comb and the refinement.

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
    if not (math.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be a positive sampling rate [Hz], got {fs!r}")
    if not np.all(np.isfinite(x)):
        raise ValueError("acceleration holds NaN or infinite samples")
    N = x.shape[-1]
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
    K = int(max(1, min(_COARSE_TEETH, math.floor(0.95 * nyq / F_lo))))
    step = df / K
    F = np.arange(F_lo, F_hi + step, step)
    j = np.arange(1, K + 1, dtype=float)

    def mean_presence(offset: float) -> np.ndarray:
        f = np.outer(F, j - offset)  # (G, K)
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
    return SpeedEstimate(shaft_hz=float(F_hat) / n, score=best, harmonics=used)


def _resolve_orders(fs: float, shaft_hz: float, n: int, max_order: int | None) -> int:
    if n * shaft_hz >= fs / 2:
        raise ValueError(
            f"fs = {fs:g} Hz is too low for the first piston order {n} at shaft speed "
            f"{shaft_hz:.4g} Hz ({n * shaft_hz:.1f} Hz is not below fs/2 = {fs / 2:g} Hz)"
        )
    if max_order is None:
        return highest_order(fs, shaft_hz)
    if isinstance(max_order, bool) or int(max_order) != max_order or max_order < n:
        raise ValueError(f"max_order must be an integer >= n_pistons = {n}, got {max_order!r}")
    return int(max_order)


def default_samples_per_rev(max_order: int) -> int:
    """The smallest power of two above ``4 * max_order``.

    With ``S > 4 K`` samples the second moments of the loop (products of up to four
    band-limited factors) are integrated exactly.
    """
    return 1 << int(4 * max_order).bit_length()


def trajectories(
    acceleration: np.ndarray,
    fs: float,
    shaft_hz: float,
    *,
    max_order: int,
    samples_per_rev: int,
    min_revolutions: int = 2,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Displacement, velocity, acceleration revolutions (C, S) and order amplitudes (C, K + 1).

    The vectorised core of :func:`phase_trajectory` for channels recorded together
    at a known shaft frequency ``shaft_hz`` [Hz]; ``acceleration`` (C, N) in
    [m/s^2] at ``fs`` [Hz]. Returns ``(x, v, a, coefficients, revolutions)``.
    """
    c, R = synchronous_orders(acceleration, fs, shaft_hz, max_order,
                              min_revolutions=min_revolutions)
    a = synthesize_revolution(integrate_orders(c, shaft_hz, 0), samples_per_rev)
    v = synthesize_revolution(integrate_orders(c, shaft_hz, 1), samples_per_rev)
    x = synthesize_revolution(integrate_orders(c, shaft_hz, 2), samples_per_rev)
    return x, v, a, c, R


def phase_trajectory(
    acceleration: np.ndarray,
    fs: float,
    shaft_hz: float | None = None,
    *,
    n_pistons: int = 7,
    max_order: int | None = None,
    samples_per_rev: int | None = None,
    shaft_hz_range: tuple[float, float] = DEFAULT_SHAFT_HZ_RANGE,
    min_revolutions: int = 2,
) -> Trajectory:
    """One synchronously averaged revolution of displacement, velocity and acceleration.

    Parameters
    ----------
    acceleration : array_like, shape (N,)
        Acceleration [m/s^2] sampled at ``fs``.
    fs : float
        Sampling rate [Hz].
    shaft_hz : float, optional
        Shaft frequency [Hz]; estimated with :func:`estimate_shaft_hz` when None.
    n_pistons : int
        Number of pistons ``n`` (the loop is traced ``n`` times per revolution).
    max_order : int, optional
        Highest shaft order kept; default: every order below ``fs / 2``.
    samples_per_rev : int, optional
        Samples of the revolution; default the smallest power of two above
        ``4 * max_order``.
    shaft_hz_range : (float, float)
        Range searched when estimating the speed [Hz].
    min_revolutions : int
        Fewest complete revolutions accepted.

    Returns
    -------
    Trajectory

    Raises
    ------
    ValueError
        For NaN or infinite samples, a constant signal, a recording shorter than
        ``min_revolutions`` revolutions, or ``fs`` too low for the first piston order
        ``n`` (or for ``max_order``).
    """
    n = _check_n_pistons(n_pistons)
    x = np.asarray(acceleration, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"acceleration must be one channel of shape (N,), got {x.shape}")
    if not (isinstance(fs, int | float | np.number) and math.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be a positive sampling rate [Hz], got {fs!r}")
    check_signal(x)
    estimated = shaft_hz is None
    score = float("nan")
    if estimated:
        est = estimate_shaft_hz(x, fs, n_pistons=n, shaft_hz_range=shaft_hz_range)
        shaft_hz, score = est.shaft_hz, est.score
    elif not (math.isfinite(shaft_hz) and shaft_hz > 0):
        raise ValueError(f"shaft_hz must be a positive frequency [Hz], got {shaft_hz!r}")
    shaft_hz = float(shaft_hz)
    R = complete_revolutions(x.size, fs, shaft_hz)
    if R < min_revolutions:
        raise ValueError(
            f"recording of {x.size / fs:.4g} s holds {x.size * shaft_hz / fs:.3g} revolutions "
            f"at {shaft_hz:.4g} Hz; at least {min_revolutions} complete revolutions are needed"
        )
    K = _resolve_orders(fs, shaft_hz, n, max_order)
    S = default_samples_per_rev(K) if samples_per_rev is None else int(samples_per_rev)
    d, v, a, c, R = trajectories(x, fs, shaft_hz, max_order=K, samples_per_rev=S,
                                 min_revolutions=min_revolutions)
    return Trajectory(displacement=d, velocity=v, acceleration=a, shaft_hz=shaft_hz,
                      revolutions=R, shaft_hz_estimated=estimated, speed_score=score,
                      n_pistons=n, coefficients=c)


def check_signal(x: np.ndarray) -> None:
    """Raise ``ValueError`` for non-finite samples or a constant signal (1-D or rows of 2-D)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        raise ValueError("signal is empty")
    if not np.all(np.isfinite(x)):
        bad = int(np.count_nonzero(~np.isfinite(x)))
        raise ValueError(f"signal holds {bad} NaN or infinite sample(s)")
    span = np.ptp(x, axis=-1)
    scale = np.max(np.abs(x), axis=-1)
    if np.any(span <= 1e-12 * scale) or np.any(span == 0):
        raise ValueError("signal is constant (no vibration to analyse)")
