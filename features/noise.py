"""The noise under each shaft-order line: a local noise floor per order band, mains masked.

The exact synchronous average (``features.synchronous_fit``) measures one noise RMS per
channel, the RMS of everything that is not a shaft order. That is the right noise of a
coefficient only for white noise. Mains hum (lines at multiples of 50 or 60 Hz) adds to the
RMS without touching the shaft orders, and 1/f or resonant noise puts more noise under some
orders than under others: a test of the residuals against the broadband RMS is then too
lenient at some orders and too strict at others.

:func:`order_band_noise` estimates, per channel and per requested order ``k``, the noise that
an order-``k`` coefficient carries: the windowed periodogram (4-term Blackman-Harris, whose
side lobes are 92 dB down) of the recording, in the band ``|f - k f| < band_orders f / 2``
around the order, with every bin within ``_LINE_HALF_WIDTH`` bins of a shaft-order line or of a
mains harmonic left out; the *median* of the remaining bins (robust to any other tonal
component), divided by ``ln 2`` (the median of an exponential variable), is the local noise
power. It is returned as the RMS ``sigma_k`` of white noise with the same power density, so
that the coefficient SD is ``2 sigma_k / sqrt(n)`` for ``n`` samples, as for white noise
(``SynchronousFit.coefficient_sd``). Where a band has fewer than ``MIN_BINS`` usable bins (a
short recording: its lines are too few bins apart) the broadband value is used.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft
import scipy.signal

#: Mains frequencies whose harmonics are masked [Hz].
MAINS_HZ: tuple[float, ...] = (50.0, 60.0)
#: Fewest usable bins for a band's own estimate.
MIN_BINS = 8
#: Bins on each side of a line that its window main lobe occupies (Blackman-Harris: 4).
_LINE_HALF_WIDTH = 5


def order_band_noise(
    signal: np.ndarray,
    fs: float,
    shaft_hz: float,
    orders: np.ndarray,
    *,
    band_orders: float = 7.0,
    fallback: np.ndarray | None = None,
    mains_hz: tuple[float, ...] = MAINS_HZ,
) -> np.ndarray:
    """Noise RMS per channel and order band (see the module docstring).

    Parameters
    ----------
    signal : array_like, shape (N,) or (C, N)
        The recording [any unit].
    fs : float
        Sampling rate [Hz].
    shaft_hz : float
        Shaft frequency [Hz] (of the signal as sampled: after order tracking, the mean).
    orders : array_like of int
        Shaft orders ``k`` whose band noise is wanted.
    band_orders : float
        Width of each band in shaft orders (default 7: one piston-order spacing).
    fallback : array_like (C,), optional
        Noise RMS per channel for bands without enough usable bins (default: the RMS
        of the usable bins of the whole spectrum).
    mains_hz : tuple of float
        Fundamentals whose harmonics are masked [Hz] (empty: none).

    Returns
    -------
    ndarray (C, len(orders))
        The white-noise-equivalent RMS of each band [unit of the signal].
    """
    x = np.atleast_2d(np.asarray(signal, dtype=float))
    C, N = x.shape
    k = np.asarray(orders, dtype=float)
    win = scipy.signal.windows.blackmanharris(N, sym=False)
    X = scipy.fft.rfft((x - x.mean(axis=1, keepdims=True)) * win, axis=1)
    P = np.abs(X) ** 2 / np.sum(win**2)  # E = sigma^2 for white noise of variance sigma^2
    df = fs / N
    freqs = np.arange(P.shape[1]) * df
    mask = np.ones(freqs.size, dtype=bool)
    mask[: _LINE_HALF_WIDTH + 1] = False  # the mean and the lowest bins

    def strike(f0: float) -> None:
        if f0 <= 0:
            return
        centres = np.arange(f0, freqs[-1] + f0, f0)
        idx = np.rint(centres / df).astype(int)
        for off in range(-_LINE_HALF_WIDTH, _LINE_HALF_WIDTH + 1):
            j = idx + off
            mask[j[(j >= 0) & (j < freqs.size)]] = False

    if shaft_hz * N / fs > 2 * _LINE_HALF_WIDTH + 2:
        strike(shaft_hz)
    else:  # the lines are too close for any bin between them to be free
        mask[:] = False
    for m in mains_hz:
        strike(float(m))
    ln2 = math.log(2.0)
    if fallback is None:
        fb = np.sqrt(np.median(P[:, mask], axis=1) / ln2) if mask.any() else np.zeros(C)
    else:
        fb = np.asarray(fallback, dtype=float)
    out = np.empty((C, k.size))
    half = 0.5 * band_orders * shaft_hz
    for h, kk in enumerate(k):
        sel = mask & (np.abs(freqs - kk * shaft_hz) < half)
        if np.count_nonzero(sel) >= MIN_BINS:
            out[:, h] = np.sqrt(np.median(P[:, sel], axis=1) / ln2)
        else:
            out[:, h] = fb
    return out
