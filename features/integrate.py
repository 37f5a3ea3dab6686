"""Drift-free integration of acceleration by time-synchronous averaging in the order domain.

A real accelerometer gives acceleration only. Integrating it in the time domain
drifts (any offset or low-frequency noise grows linearly, then quadratically), so
velocity and displacement are obtained from the *synchronous average* instead:

1. Take the ``R`` complete revolutions of the recording (shaft frequency ``f`` [Hz],
   ``R = floor(N f / fs)``).
2. Fit every shaft order below the Nyquist frequency to them by least squares
   (:func:`synchronous_fit`), and keep the one-sided complex amplitudes ``c_k`` of
   orders ``k = 0 ... max_order``: one averaged revolution is ``a(theta) = sum_k Re(c_k exp(i k
   theta))``.
3. Integrate in the order domain: ``v_k = c_k / (i k 2 pi f)``, ``x_k = c_k / (i k 2
   pi f)^2``. Order 0 is dropped: this is the high-pass of
   the method, and the loops it gives are mean-removed. No other filter is applied.

The exact synchronous average
-----------------------------
With ``theta_j = Delta j`` (``Delta = 2 pi f / fs``) over the ``n`` samples of the ``R``
revolutions, the model ``y_j = sum_{|k| <= L} z_k exp(i k theta_j)`` (``z_{-k} =
conj(z_k)``, ``L`` the highest order at least two frequency bins below ``fs / 2``) is
fitted by least squares: ``G z = b`` with ``b_m = sum_j y_j exp(-i m theta_j)`` (all
``2L + 1`` sums at once by a chirp-z transform, ``O(n log n)``) and the Gram matrix
``G_mk = g(k - m)``, ``g(d) = sum_j exp(i d Delta j)``, a Hermitian Toeplitz matrix known
in closed form. Over whole revolutions ``G`` is ``n I`` plus terms of order one (its
condition number is about 1.1), so conjugate gradients with FFT products converge to
round-off in a few iterations. Then ``c_0 = z_0`` and ``c_k = 2 z_k``.

This is the time-synchronous average (resampling to the angle domain and averaging
the revolutions) without its approximations: no interpolation, and no leakage between
shaft orders (every order below Nyquist is in the model, so a strong piston order does
not spill into a weak one, which the integration would amplify by ``1 / k^2``). A
signal made of shaft orders is recovered to round-off; white noise of variance
``sigma^2`` leaves exactly ``(2L + 1) / n`` of its power in the fit (the projection's
rank over the samples), and each one-sided coefficient ``c_k`` carries noise of
variance ``4 sigma^2 / n`` (``2 sigma^2 / n`` in its real and in its imaginary part).
What is not synchronous (noise, other machines, speed wander) is the residual, whose
RMS :func:`synchronous_fit` reports as the noise level of each channel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._orderfit import plan as _plan
from .signals import check_fs

__all__ = [
    "SynchronousFit",
    "complete_revolutions",
    "fit_order",
    "highest_order",
    "integrate_orders",
    "synchronous_average",
    "synchronous_fit",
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


def fit_order(fs: float, shaft_hz: float, duration: float) -> int:
    """Highest shaft order fitted: at least two frequency bins ``2 / duration`` below ``fs / 2``.

    Parameters
    ----------
    fs : float
        Sampling rate [Hz].
    shaft_hz : float
        Shaft frequency [Hz].
    duration : float
        Length of the fitted revolutions [s] (its inverse is the frequency resolution).
    """
    top = fs / 2 - 2.0 / duration
    k = int(math.floor(top / shaft_hz))
    if k * shaft_hz >= top:
        k -= 1
    return k


@dataclass(frozen=True)
class SynchronousFit:
    """The exact synchronous average of channels recorded together (:func:`synchronous_fit`).

    Attributes
    ----------
    coefficients : ndarray, complex, shape (max_order + 1,) or (C, max_order + 1)
        One-sided amplitudes ``c_k`` of orders ``0 ... max_order`` [unit of the signal]:
        one averaged revolution is ``sum_k Re(c_k exp(i k theta))``, ``theta`` the shaft
        angle from the first sample; ``c_0`` is the (real) mean.
    revolutions : int
        ``R``, the complete revolutions fitted.
    samples : int
        ``n``, the samples in them.
    fitted_orders : int
        ``L``, the highest order in the least-squares model (every order below Nyquist).
    noise_rms : ndarray, shape () or (C,)
        RMS of the residual (what is not shaft-synchronous), with the degrees of freedom
        corrected: ``sqrt(||y - fit||^2 / (n - 2L - 1))`` [unit of the signal].
    """

    coefficients: np.ndarray
    revolutions: int
    samples: int
    fitted_orders: int
    noise_rms: np.ndarray

    @property
    def coefficient_sd(self) -> np.ndarray:
        """Noise standard deviation of each complex ``c_k`` (``k > 0``) for white noise: ``2
        sigma / sqrt(n)`` (``sqrt(2 / n) sigma`` in each of its real and imaginary parts)."""
        return 2.0 * np.asarray(self.noise_rms) / math.sqrt(self.samples)


def _check_fit_args(x: np.ndarray, fs: float, shaft_hz: float, max_order: int) -> int:
    if x.ndim not in (1, 2) or x.shape[-1] == 0:
        raise ValueError(f"signal must have shape (N,) or (C, N) with N > 0, got {x.shape}")
    check_fs(fs)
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
    return max_order


def synchronous_fit(
    signal: np.ndarray,
    fs: float,
    shaft_hz: float,
    max_order: int,
    *,
    min_revolutions: int = 2,
) -> SynchronousFit:
    """Least-squares fit of every shaft order to the whole revolutions of a recording.

    Parameters
    ----------
    signal : array_like, shape (N,) or (C, N)
        One or several channels sampled together at ``fs`` [any unit, e.g. m/s^2].
    fs : float
        Sampling rate [Hz].
    shaft_hz : float
        Shaft frequency [Hz].
    max_order : int
        Highest shaft order returned; ``max_order * shaft_hz`` must lie below ``fs / 2``.
        Every order up to :func:`fit_order` is fitted whatever ``max_order`` is.
    min_revolutions : int
        Fewest complete revolutions accepted.

    Returns
    -------
    SynchronousFit

    Raises
    ------
    ValueError
        If the inputs are not finite, the recording is shorter than
        ``min_revolutions`` revolutions, or ``max_order`` is not below Nyquist.

    Notes
    -----
    See the module docstring: the normal equations ``G z = b`` over the ``n`` samples of
    the ``R`` revolutions, ``b`` by a chirp-z transform, ``G`` Toeplitz in closed form.
    """
    x = np.asarray(signal, dtype=float)
    max_order = _check_fit_args(x, fs, shaft_hz, max_order)
    N = x.shape[-1]
    R = complete_revolutions(N, fs, shaft_hz)
    if R < max(1, min_revolutions):
        raise ValueError(
            f"recording of {N / fs:.4g} s holds {N * shaft_hz / fs:.3g} revolutions at "
            f"{shaft_hz:.4g} Hz; at least {min_revolutions} complete revolutions are needed"
        )
    length = R * fs / shaft_hz  # samples in R revolutions (not an integer in general)
    n = min(int(math.ceil(length - 1e-9)), N)
    L = max(max_order, min(fit_order(fs, shaft_hz, n / fs), (n - 1) // 2))
    flat = x[..., :n].reshape(-1, n)  # a view of a 1-D or 2-D signal: no copy
    mean = flat.mean(axis=-1, keepdims=True)  # conditioning only; added back below
    plan = _plan(n, L, 2 * math.pi * shaft_hz / fs)
    # Two real channels per complex transform (the plan's ``sums``); a long recording
    # block by block, so that memory does not grow with its length.
    b, energy = plan.sums(flat, mean)
    z = plan.gram.solve(b)
    # ||y - A z||^2 = ||y||^2 - Re(b^H z) for the least-squares z.
    fitted = np.sum(np.conj(b) * z, axis=-1).real
    dof = max(n - (2 * L + 1), 1)
    noise = np.sqrt(np.maximum(energy - fitted, 0.0) / dof)
    c = 2.0 * z[:, L : L + max_order + 1]
    c[:, 0] = z[:, L].real + mean.reshape(-1)
    shape = x.shape[:-1]
    return SynchronousFit(c.reshape(*shape, max_order + 1), R, n, L, noise.reshape(shape))


def synchronous_orders(
    signal: np.ndarray,
    fs: float,
    shaft_hz: float,
    max_order: int,
    *,
    min_revolutions: int = 2,
) -> tuple[np.ndarray, int]:
    """Complex amplitudes of shaft orders ``0 ... max_order`` of the exact synchronous average.

    ``(fit.coefficients, fit.revolutions)`` of :func:`synchronous_fit` (same parameters).

    Returns
    -------
    coefficients : numpy.ndarray, complex, shape (max_order + 1,) or (C, max_order + 1)
        ``c_k`` such that one averaged revolution is ``sum_k Re(c_k exp(i k theta))``,
        ``theta`` the shaft angle from the first sample; ``c_0`` is the (real) mean.
    revolutions : int
        ``R``, the number of complete revolutions averaged.
    """
    fit = synchronous_fit(signal, fs, shaft_hz, max_order, min_revolutions=min_revolutions)
    return fit.coefficients, fit.revolutions


def integrate_orders(coefficients: np.ndarray, shaft_hz: float, times: int = 1) -> np.ndarray:
    """Integrate order coefficients ``times`` times: ``c_k / (2 pi i k f)^times``, no order 0.

    Parameters
    ----------
    coefficients : array_like, complex, shape (..., max_order + 1)
        One-sided order amplitudes (as from :func:`synchronous_orders`) of a
        quantity in [u], orders ``0 ... max_order`` along the last axis.
    shaft_hz : float
        Shaft frequency ``f`` [Hz].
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
    coefficients : array_like, complex, shape (..., max_order + 1)
        One-sided order amplitudes, ``c_0`` the mean.
    samples_per_rev : int
        ``S``; must exceed ``2 max_order`` so that every order is represented exactly.

    Returns
    -------
    numpy.ndarray, shape (..., S)
    """
    c = np.asarray(coefficients, dtype=complex)
    max_order = c.shape[-1] - 1
    if samples_per_rev <= 2 * max_order:
        raise ValueError(
            f"samples_per_rev = {samples_per_rev} must exceed 2 * max_order = {2 * max_order}"
        )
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
