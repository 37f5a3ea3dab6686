"""A recording cut into segments of whole revolutions, and the levels of each segment.

What a change detector needs as repeated samples of one recording (``models.change``): the
order amplitudes of each segment's exact synchronous fit and the band levels of what chosen
orders leave unexplained, and how much slower-than-a-segment drift inflates the variance of
their mean (batch means).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .bands import band_levels
from .integrate import synchronous_fit

__all__ = ["batch_dispersion", "revolution_segments", "segment_levels", "segment_orders"]


def revolution_segments(
    signal: np.ndarray,
    fs: float,
    shaft_hz: float,
    revolutions: int,
    *,
    min_segments: int = 3,
    name: str = "recording",
) -> np.ndarray:
    """Consecutive segments (S, C, n) of ``n = ceil(revolutions fs / f)`` samples each.

    Each holds ``revolutions`` whole revolutions at ``shaft_hz`` [Hz]; the samples after the
    last whole segment are dropped. ``ValueError`` naming ``name`` below ``min_segments``.
    """
    x = np.atleast_2d(np.asarray(signal, dtype=float))
    n = int(math.ceil(revolutions * fs / shaft_hz))
    S = x.shape[1] // n
    if S < min_segments:
        raise ValueError(
            f"{name}: {x.shape[1] / fs:.3g} s at {shaft_hz:.4g} Hz holds {S} segment(s) of "
            f"{revolutions} revolutions; at least {min_segments} are needed"
        )
    return x[:, : S * n].reshape(x.shape[0], S, n).transpose(1, 0, 2)


def segment_orders(
    segments: np.ndarray, fs: float, shaft_hz: float, max_order: int
) -> tuple[np.ndarray, np.ndarray]:
    """Order coefficients 1 ... ``max_order`` of every segment (S, C, K) and their noise SD (S, C).

    One exact synchronous fit (``features.synchronous_fit``, every order below Nyquist in
    the model) of all segments and channels at once [unit of the signal].
    """
    S, C, n = segments.shape
    fit = synchronous_fit(segments.reshape(S * C, n), fs, shaft_hz, max_order)
    coef = fit.coefficients[:, 1:].reshape(S, C, max_order)
    return coef, np.asarray(fit.coefficient_sd).reshape(S, C)


def segment_levels(
    segments: np.ndarray,
    fs: float,
    shaft_hz: float,
    coefficients: np.ndarray,
    keep: np.ndarray,
    bands: Sequence[tuple[float, float]],
) -> tuple[np.ndarray, np.ndarray]:
    """Log order amplitudes and log band levels of what the ``keep`` orders leave.

    Parameters
    ----------
    segments : ndarray (S, C, n)
        From ``revolution_segments``.
    fs, shaft_hz : float
        [Hz].
    coefficients : ndarray complex (S, C, K)
        From ``segment_orders`` (orders 1 ... K).
    keep : ndarray bool (C, K)
        The orders removed from each channel before its band levels are taken.
    bands : sequence of (lo, hi)
        [Hz], within ``fs / 2``.

    Returns
    -------
    amplitudes : ndarray (S, C, K)
        ``ln |c_k|`` [ln of the signal's unit].
    levels : ndarray (S, C, B)
        ``ln sqrt(mean PSD)`` of each band (``features.band_levels``) of the segment minus
        its ``keep`` orders [ln of unit / sqrt(Hz)].
    """
    S, C, n = segments.shape
    K = coefficients.shape[-1]
    E = np.exp(1j * (2 * math.pi * shaft_hz / fs) * np.outer(np.arange(1, K + 1), np.arange(n)))
    kept = np.ascontiguousarray(np.where(keep[None], coefficients, 0)).reshape(S * C, K)
    resid = segments - (kept @ E).real.reshape(S, C, n)
    lev = 0.5 * np.log(np.maximum(band_levels(resid, fs, bands), 1e-300))
    amp = np.log(np.maximum(np.abs(coefficients), 1e-300))
    return amp, lev


def batch_dispersion(values: np.ndarray, blocks: int = 4) -> float:
    """Variance inflation of a segment mean by slow variation (batch means), >= 1 [1].

    ``values`` (S, J): features of consecutive segments. They are cut into ``blocks``
    contiguous blocks of ``b`` segments; for independent segments ``b var(block means) /
    var(segments)`` is about 1 in every feature, and more where the recording drifts slowly.
    The mean of that ratio over the features (one block ratio has only ``blocks - 1``
    degrees of freedom), floored at 1, multiplies ``var(segments) / S``.
    """
    V = np.asarray(values, dtype=float)
    S = V.shape[0]
    nb = min(int(blocks), S // 2)
    if nb < 2:
        return 1.0
    b = S // nb
    V = V[: nb * b][:, np.all(np.isfinite(V), axis=0)]
    v = V.var(axis=0, ddof=1)
    good = v > 0
    if not good.any():
        return 1.0
    m = V.reshape(nb, b, -1).mean(axis=1)
    return float(max(1.0, np.mean(b * m.var(axis=0, ddof=1)[good] / v[good])))
