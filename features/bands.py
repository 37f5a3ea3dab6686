"""Levels of a signal in frequency bands [Hz]: fractional-octave bands and their mean PSD.

Where the order spectra of :mod:`features.spectral` are in shaft orders (what turns with
the shaft), these are in hertz: what does not turn with the shaft (broadband flow noise,
cavitation, the resonances a bearing defect rings) sits at fixed frequencies.

* :func:`frequency_bands`: contiguous fractional-octave bands between two frequencies,
  with the base-10 mid-band frequencies of IEC 61260-1 (``f_m = 1000 * 10^(3 n / (10 b))``
  Hz for ``1/b``-octave bands, edges ``f_m * 10^(+-3 / (20 b))``), narrow low bands merged
  until each is at least ``min_width`` wide.
* :func:`band_levels`: the mean one-sided power spectral density of each channel in each
  band, from a Hann-windowed periodogram scaled so that the PSD integrates to the mean
  square (white noise of variance ``sigma^2`` reads ``2 sigma^2 / fs`` in every band).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.fft

from .signals import check_fs

__all__ = ["band_levels", "frequency_bands"]


def frequency_bands(
    low: float, high: float, *, per_octave: int = 3, min_width: float = 0.0
) -> list[tuple[float, float]]:
    """Contiguous fractional-octave bands ``[lo, hi)`` [Hz] covering ``[low, high]``.

    Parameters
    ----------
    low, high : float
        The frequencies to cover [Hz], ``0 < low < high``. The first band starts at
        ``low`` and the last ends at ``high`` (the outer bands are cut there).
    per_octave : int
        ``b``: bands per octave (3: third octaves), base-10 edges (IEC 61260-1).
    min_width : float
        Narrowest band [Hz]: a band narrower than this is merged with the next one (the
        last with the previous), e.g. so that every band holds enough periodogram bins.

    Returns
    -------
    list of (float, float)
        Band edges [Hz], ascending, each band's ``hi`` the next one's ``lo``.
    """
    if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
        raise ValueError(f"frequency_bands: need 0 < low < high [Hz], got low={low}, high={high}")
    if isinstance(per_octave, bool) or int(per_octave) != per_octave or per_octave < 1:
        raise ValueError(f"per_octave must be a positive integer, got {per_octave!r}")
    b = int(per_octave)
    # Edge n (between mid-bands n-1 and n) at 1000 * 10^(3 (n - 1/2) / (10 b)) Hz.
    step = 3.0 / (10.0 * b)
    n_lo = math.floor(math.log10(low / 1000.0) / step + 0.5) + 1
    n_hi = math.ceil(math.log10(high / 1000.0) / step + 0.5)
    edges = [1000.0 * 10.0 ** (step * (n - 0.5)) for n in range(n_lo, n_hi)]
    edges = [low] + [e for e in edges if low < e < high] + [high]
    bands: list[list[float]] = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        if bands and bands[-1][1] - bands[-1][0] < min_width:
            bands[-1][1] = hi  # the previous band was too narrow: extend it
        else:
            bands.append([lo, hi])
    if len(bands) > 1 and bands[-1][1] - bands[-1][0] < min_width:
        last = bands.pop()
        bands[-1][1] = last[1]
    return [(float(lo), float(hi)) for lo, hi in bands]


def band_levels(signal: np.ndarray, fs: float, bands: Sequence[tuple[float, float]]) -> np.ndarray:
    """Mean power spectral density [unit^2/Hz] of each channel in each band.

    Parameters
    ----------
    signal : array_like, shape (..., N)
        One or several channels (any leading shape, e.g. segments x channels) at ``fs``
        [any unit, e.g. m/s^2]; the mean is removed.
    fs : float
        Sampling rate [Hz].
    bands : sequence of (lo, hi)
        Bands [Hz], ``0 <= lo < hi <= fs / 2``; a periodogram bin at ``f`` belongs to a band
        when ``lo <= f < hi``.

    Returns
    -------
    ndarray, shape (..., B)
        The mean of the one-sided Hann-windowed periodogram ``2 |X(f)|^2 / (fs sum w^2)``
        over the band's bins [unit^2/Hz]: white noise of variance ``sigma^2`` gives
        ``2 sigma^2 / fs`` in every band, and ``sum PSD df`` over all bins is the mean
        square.

    Raises
    ------
    ValueError
        For a band outside ``[0, fs / 2]`` or holding no periodogram bin (the resolution
        is ``fs / N``).
    """
    x = np.asarray(signal, dtype=float)
    if x.ndim < 1 or x.shape[-1] < 2:
        raise ValueError(f"signal must have shape (..., N) with N >= 2, got {x.shape}")
    check_fs(fs)
    n = x.shape[-1]
    w = np.hanning(n + 2)[1:-1]  # no zero end points
    X = scipy.fft.rfft((x - x.mean(axis=-1, keepdims=True)) * w, axis=-1)
    psd = np.abs(X) ** 2 * (2.0 / (fs * np.sum(w * w)))
    f = np.arange(psd.shape[-1]) * (fs / n)
    out = np.empty(x.shape[:-1] + (len(bands),))
    for i, (lo, hi) in enumerate(bands):
        if not (0 <= lo < hi <= fs / 2 + 1e-9):
            raise ValueError(f"band [{lo}, {hi}) Hz is not within [0, fs/2 = {fs / 2:g}] Hz")
        sel = (f >= lo) & (f < hi)
        if not sel.any():
            raise ValueError(
                f"band [{lo:.4g}, {hi:.4g}) Hz holds no periodogram bin at the resolution "
                f"fs/N = {fs / n:.4g} Hz; use longer segments or wider bands"
            )
        out[..., i] = psd[..., sel].mean(axis=-1)
    return out
