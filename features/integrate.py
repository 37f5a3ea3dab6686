"""Drift-free integration of acceleration by time-synchronous averaging in the order domain.

A real accelerometer gives acceleration only. Integrating it in the time domain
drifts (any offset or low-frequency noise grows linearly, then quadratically), so
velocity and displacement are obtained from the *synchronous average* instead:

1. Take the ``R`` complete revolutions of the recording (shaft frequency ``f`` [Hz],
   ``R = floor(N f / fs)``).
2. Compute the one-sided complex amplitude ``c_k`` of every shaft order ``k = 0 ...
   K`` of their average, i.e. the Fourier coefficients of one averaged revolution,
   ``a(theta) = sum_k Re(c_k exp(i k theta))``.
3. Integrate in the order domain: ``v_k = c_k / (i k Omega)``, ``x_k = c_k / (i k
   Omega)^2`` with ``Omega = 2 pi f``. Order 0 is dropped: this is the high-pass of
   the method, and the loops it gives are mean-removed. No other filter is applied.

This is the time-synchronous average (resampling to the angle domain and averaging
the revolutions) computed without an interpolation step: the average's order-``k``
coefficient is the Fourier integral of the signal over the ``R`` revolutions at the
exact frequency ``k f``, which the chirp-z transform evaluates for all orders at once
(``O(N log N)``). The revolutions are weighted by a Hann window ``sin^2(pi t / (R
T))``: it vanishes at both ends, so the fractional sample where the ``R``-th
revolution ends does not matter, and it puts the spectral zeros of the average on
every other shaft order. Leakage of the strong piston orders into weak low orders,
which the integration amplifies by ``1 / k^2``, drops from about 1e-4 (plain average)
to about 1e-8 of the strong line; white noise passes with 1.5 times the variance of a
plain average (the window's equivalent noise bandwidth).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.fft

__all__ = [
    "complete_revolutions",
    "highest_order",
    "integrate_orders",
    "synchronous_average",
    "synchronous_orders",
    "synthesize_revolution",
]


def complete_revolutions(n_samples: int, fs: float, shaft_hz: float) -> int:
    """Number ``R = floor(n_samples * shaft_hz / fs)`` of complete revolutions in a recording.

    Parameters
    ----------
    n_samples : int
        Samples in the recording.
    fs : float
        Sampling rate [Hz].
    shaft_hz : float
        Shaft frequency [Hz].
    """
    # The tiny relative slack keeps an exact integer (e.g. 25 revolutions in 1 s at 25 Hz)
    # from being floored to one less by rounding in the product.
    return int(math.floor(n_samples * shaft_hz / fs * (1 + 1e-12)))


class _OrderPlan:
    """Hann-weighted transform at orders ``-K ... K`` by Bluestein's chirp-z algorithm.

    Evaluates ``Z_m = sum_j w_j z_j exp(-i (m - K) step j)`` for ``m = 0 ... 2K`` and
    rows of ``n`` complex samples, with ``w_j = sin^2(pi j / length)``: with ``m j =
    (m^2 + j^2 - (m - j)^2) / 2`` the sum is a convolution with the chirp
    ``exp(i step d^2 / 2)``, done by FFTs of length ``L >= n + 2K``. Every factor comes
    from one chirp table ``c_d = exp(-i step d^2 / 2)``, so building a plan costs about
    ``n + K`` complex exponentials; plans are cached per (``n``, ``K``, ``step``,
    ``length``), i.e. per shaft speed and recording length.
    """

    def __init__(self, n: int, max_order: int, step: float, length: float) -> None:
        K, M = max_order, 2 * max_order + 1
        d = np.arange(max(n + K, M), dtype=np.int64)
        c = np.exp(-0.5j * step * (d * d).astype(float))  # d^2 exact in int64
        j = np.arange(n)
        w = np.sin(np.pi * j / length) ** 2
        self.weight_sum = float(w.sum())
        # exp(-i (m-K) step j) = exp(i step K^2/2) c_{|j-K|} c_m conj(c_{|m-j|})
        self.pre = w * c[np.abs(j - K)]
        self.post = np.exp(0.5j * step * K * K) * c[:M]
        self.L = scipy.fft.next_fast_len(n + M - 1)
        h = np.zeros(self.L, dtype=complex)
        h[:M] = np.conj(c[:M])
        h[self.L - (n - 1):] = np.conj(c[n - 1:0:-1])
        self.H = scipy.fft.fft(h)
        self.M = M

    def __call__(self, z: np.ndarray) -> np.ndarray:
        Y = scipy.fft.fft(z * self.pre, n=self.L, axis=-1)
        Y *= self.H
        return scipy.fft.ifft(Y, axis=-1)[..., : self.M] * self.post


@functools.lru_cache(maxsize=32)
def _plan(n: int, max_order: int, step: float, length: float) -> _OrderPlan:
    return _OrderPlan(n, max_order, step, length)


def synchronous_orders(
    signal: np.ndarray,
    fs: float,
    shaft_hz: float,
    max_order: int,
    *,
    min_revolutions: int = 2,
) -> tuple[np.ndarray, int]:
    """Complex amplitudes of shaft orders ``0 ... max_order`` of the synchronous average.

    Parameters
    ----------
    signal : array_like, shape (N,) or (C, N)
        One or several channels sampled together at ``fs`` [any unit, e.g. m/s^2].
    fs : float
        Sampling rate [Hz].
    shaft_hz : float
        Shaft frequency [Hz].
    max_order : int
        Highest shaft order ``K`` kept; ``K * shaft_hz`` must lie below ``fs / 2``.
    min_revolutions : int
        Fewest complete revolutions accepted.

    Returns
    -------
    coefficients : numpy.ndarray, complex, shape (K + 1,) or (C, K + 1)
        ``c_k`` such that one averaged revolution is ``sum_k Re(c_k exp(i k theta))``,
        ``theta`` the shaft angle from the first sample; ``c_0`` is the (real) mean.
    revolutions : int
        ``R``, the number of complete revolutions averaged.

    Raises
    ------
    ValueError
        If the inputs are not finite, the recording is shorter than
        ``min_revolutions`` revolutions, or ``max_order`` is not below Nyquist.
    """
    x = np.asarray(signal, dtype=float)
    if x.ndim not in (1, 2) or x.shape[-1] == 0:
        raise ValueError(f"signal must have shape (N,) or (C, N) with N > 0, got {x.shape}")
    if not (math.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be a positive sampling rate [Hz], got {fs!r}")
    if not (math.isfinite(shaft_hz) and shaft_hz > 0):
        raise ValueError(f"shaft_hz must be a positive frequency [Hz], got {shaft_hz!r}")
    if isinstance(max_order, bool) or int(max_order) != max_order or max_order < 1:
        raise ValueError(f"max_order must be a positive integer, got {max_order!r}")
    max_order = int(max_order)
    if max_order * shaft_hz >= fs / 2:
        raise ValueError(
            f"fs = {fs:g} Hz is too low for shaft order {max_order} at {shaft_hz:.4g} Hz "
            f"({max_order * shaft_hz:.1f} Hz is not below fs/2 = {fs / 2:g} Hz)"
        )
    if not np.all(np.isfinite(x)):
        raise ValueError("signal holds NaN or infinite samples")
    N = x.shape[-1]
    R = complete_revolutions(N, fs, shaft_hz)
    if R < max(1, min_revolutions):
        raise ValueError(
            f"recording of {N / fs:.4g} s holds {N * shaft_hz / fs:.3g} revolutions at "
            f"{shaft_hz:.4g} Hz; at least {min_revolutions} complete revolutions are needed"
        )
    length = R * fs / shaft_hz  # samples in R revolutions (not an integer in general)
    n = min(int(math.floor(length)) + 1, N)
    seg = x[..., :n]
    mean = seg.mean(axis=-1, keepdims=True)  # conditioning only; added back below
    plan = _plan(n, max_order, 2 * math.pi * shaft_hz / fs, length)
    flat = (seg - mean).reshape(-1, n)
    rows = flat.shape[0]
    # Two real channels per complex transform: with z = y1 + i y2 and Z its transform at
    # orders -K..K, Y1(k) = (Z(k) + conj Z(-k)) / 2 and Y2(k) = (Z(k) - conj Z(-k)) / 2i.
    if rows % 2:
        flat = np.vstack([flat, np.zeros((1, n))])
    Z = plan(flat[0::2] + 1j * flat[1::2])
    pos, neg = Z[:, max_order:], np.conj(Z[:, max_order::-1])
    Y = np.empty((flat.shape[0], max_order + 1), dtype=complex)
    Y[0::2] = 0.5 * (pos + neg)
    Y[1::2] = -0.5j * (pos - neg)
    Y = Y[:rows].reshape(*x.shape[:-1], max_order + 1)
    sw = plan.weight_sum
    c = 2.0 * Y / sw
    c[..., 0] = Y[..., 0].real / sw + mean[..., 0]
    return c, R


def integrate_orders(coefficients: np.ndarray, shaft_hz: float, times: int = 1) -> np.ndarray:
    """Integrate order coefficients ``times`` times: ``c_k / (i k Omega)^times``, order 0 dropped.

    Parameters
    ----------
    coefficients : array_like, complex, shape (..., K + 1)
        One-sided order amplitudes (as from :func:`synchronous_orders`) of a
        quantity in [u], orders ``0 ... K`` along the last axis.
    shaft_hz : float
        Shaft frequency [Hz]; ``Omega = 2 pi shaft_hz`` [rad/s].
    times : int
        1 for velocity from acceleration, 2 for displacement; 0 only removes the mean.

    Returns
    -------
    numpy.ndarray
        Coefficients in [u s^times]; order 0 is zero (the mean-removing high-pass).
    """
    if times not in (0, 1, 2):
        raise ValueError(f"times must be 0, 1 or 2, got {times!r}")
    c = np.asarray(coefficients, dtype=complex)
    k = np.arange(c.shape[-1])
    factor = np.zeros(k.size, dtype=complex)
    factor[1:] = (1j * k[1:] * 2 * math.pi * shaft_hz) ** (-times)
    return c * factor


def synthesize_revolution(coefficients: np.ndarray, samples_per_rev: int) -> np.ndarray:
    """Sample ``sum_k Re(c_k exp(i k theta))`` at ``samples_per_rev`` angles ``2 pi j / S``.

    Parameters
    ----------
    coefficients : array_like, complex, shape (..., K + 1)
        One-sided order amplitudes, ``c_0`` the mean.
    samples_per_rev : int
        ``S``; must exceed ``2 K`` so that every order is represented exactly.

    Returns
    -------
    numpy.ndarray, shape (..., S)
    """
    c = np.asarray(coefficients, dtype=complex)
    K = c.shape[-1] - 1
    if samples_per_rev <= 2 * K:
        raise ValueError(f"samples_per_rev = {samples_per_rev} must exceed 2 * max_order = {2 * K}")
    spec = c * (samples_per_rev / 2.0)
    spec[..., 0] = c[..., 0].real * samples_per_rev
    return np.fft.irfft(spec, n=samples_per_rev, axis=-1)


def synchronous_average(
    signal: np.ndarray,
    fs: float,
    shaft_hz: float,
    *,
    samples_per_rev: int = 1024,
    max_order: int | None = None,
    min_revolutions: int = 2,
) -> tuple[np.ndarray, int]:
    """One averaged revolution sampled uniformly in shaft angle (the classical TSA).

    Parameters
    ----------
    signal : array_like, shape (N,) or (C, N)
        Samples at ``fs`` [any unit].
    fs : float
        Sampling rate [Hz].
    shaft_hz : float
        Shaft frequency [Hz].
    samples_per_rev : int
        ``S``, samples of the averaged revolution.
    max_order : int, optional
        Highest order kept; default the highest below both ``fs / 2`` and ``S / 2``.
    min_revolutions : int
        Fewest complete revolutions accepted.

    Returns
    -------
    average : numpy.ndarray, shape (S,) or (C, S)
        The averaged revolution, starting at the shaft angle of the first sample.
    revolutions : int
    """
    if max_order is None:
        max_order = min(highest_order(fs, shaft_hz), (samples_per_rev - 1) // 2)
    c, R = synchronous_orders(signal, fs, shaft_hz, max_order, min_revolutions=min_revolutions)
    return synthesize_revolution(c, samples_per_rev), R


def highest_order(fs: float, shaft_hz: float) -> int:
    """The highest shaft order strictly below the Nyquist frequency ``fs / 2`` [Hz]."""
    k = int(math.floor(fs / (2 * shaft_hz)))
    if k * shaft_hz >= fs / 2:
        k -= 1
    return k
