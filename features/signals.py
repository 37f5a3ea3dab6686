"""The one check of a vibration signal before analysis: samples present, finite, not constant.

Every entry point that takes samples (:func:`features.phase_trajectory`, the
:class:`features.FeatureExtractor`, the scoring of ``models``) checks them with
:func:`check_signal`, and its sampling rate with :func:`check_fs`, so a bad channel or
rate gets the same answer, in the same words, wherever it enters.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

__all__ = ["CONSTANT_REL", "check_fs", "check_signal"]

#: A signal whose peak-to-peak span is at most this fraction of its largest magnitude is
#: constant [1]: an offset with rounding noise, no vibration to analyse.
CONSTANT_REL = 1e-12


def check_signal(
    x: Any, *, what: str = "signal", min_samples: int = 1, constant: bool = True
) -> np.ndarray:
    """The samples as a float64 array, or ``ValueError`` saying what is wrong with them.

    Parameters
    ----------
    x : array_like (N,) or (C, N)
        Samples, any unit (one channel, or one channel per row).
    what : str
        What the samples are, to start the message (``"acceleration"``,
        ``"recording 'r1', channel P1_x"``).
    min_samples : int
        Fewest samples (per row) accepted.
    constant : bool
        Refuse a constant signal (span <= :data:`CONSTANT_REL` times the largest
        magnitude, or exactly 0) in any row.

    Returns
    -------
    ndarray
        ``x`` as float64 (no copy when it already is).

    Raises
    ------
    ValueError
        ``"<what>: no samples"``, ``"<what>: <n> sample(s); at least <m> are needed"``,
        ``"<what>: <k> NaN or infinite sample(s), the first at index <i>"`` or
        ``"<what>: the signal is constant (no vibration to analyse)"``.
    """
    out = np.asarray(x, dtype=np.float64)
    a = np.atleast_1d(out)
    n = a.shape[-1]
    if a.size == 0:
        raise ValueError(f"{what}: no samples")
    if n < min_samples:
        raise ValueError(f"{what}: {n} sample(s); at least {min_samples} are needed")
    bad = ~np.isfinite(a)
    if bad.any():
        first = int(np.argmax(bad.ravel()))
        where = int(np.unravel_index(first, a.shape)[-1])
        raise ValueError(
            f"{what}: {int(bad.sum())} NaN or infinite sample(s), the first at index {where}"
        )
    if constant:
        span = np.ptp(a, axis=-1)
        scale = np.max(np.abs(a), axis=-1)
        if np.any(span == 0) or np.any(span <= CONSTANT_REL * scale):
            raise ValueError(f"{what}: the signal is constant (no vibration to analyse)")
    return out


def check_fs(fs: Any, *, what: str | None = None) -> float:
    """The sampling rate as a float [Hz], or ``ValueError`` when it is not a positive number.

    Parameters
    ----------
    fs : float
        Sampling rate [Hz]: a finite real number above 0 (Python or NumPy).
    what : str, optional
        What the rate belongs to, to start the message (``"recording 'r1'"``).

    Returns
    -------
    float

    Raises
    ------
    ValueError
        ``"[<what>: ]fs must be a positive sampling rate [Hz], got <fs!r>"``.
    """
    # numbers.Real promises only ``<`` and ``<=``; ``not fs <= 0`` is ``fs > 0`` once finite
    if not (isinstance(fs, numbers.Real) and math.isfinite(fs) and not fs <= 0):
        head = "" if what is None else f"{what}: "
        raise ValueError(f"{head}fs must be a positive sampling rate [Hz], got {fs!r}")
    return float(fs)
