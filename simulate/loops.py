"""Phase-loop areas: the one definition of the area a closed trajectory encloses.

A phase trajectory (displacement against velocity over one revolution, Figs. 8-12 of [1]) is
a closed curve; its area is ``1/2 oint (x dy - y dx)`` (Green), written here once from the
curve's harmonics (``signed_loop_area``) and from one period of its samples
(``sampled_loop_area``, ``loop_area``). Users: the limit trajectory (``simulate.limit``,
``loop_areas`` along a wear sweep), the dataset labels and the ``area`` feature
(``features.descriptors``). Only numpy: importing this costs no solver.
"""

from __future__ import annotations

import numpy as np


def signed_loop_area(a: np.ndarray, b: np.ndarray, orders: np.ndarray) -> np.ndarray:
    """Signed area ``1/2 oint (x dy - y dx)`` of a closed curve from its harmonics (Green).

    ``x(theta) = sum_k Re(a_k exp(i k theta))`` and ``y`` likewise with ``b_k``, over one
    period ``theta in [0, 2 pi)``: the area is ``pi sum_k k Im(a_k conj(b_k))`` exactly
    (different orders enclose no area together), positive when the curve turns
    counter-clockwise. This is the one definition of a phase-loop area in pumpwear: the
    limit rule and the dataset labels (``loop_areas``) and the features
    (``features.descriptors``) use it.

    Parameters
    ----------
    a, b : ndarray (..., H)
        One-sided complex amplitudes of the two coordinates, orders along the last axis.
    orders : ndarray (H,)
        The order ``k`` of each amplitude (cycles per period).

    Returns
    -------
    numpy.ndarray
        Shape ``a.shape[:-1]``, in the product of the coordinates' units (``[m^2/s]``
        for displacement and velocity).
    """
    k = np.asarray(orders)
    return np.pi * np.sum(k * np.imag(np.asarray(a) * np.conj(np.asarray(b))), axis=-1)


def sampled_loop_area(P: np.ndarray, Q: np.ndarray, n_samples: int) -> np.ndarray:
    """``signed_loop_area`` of sampled periodic coordinates from ``P = rfft(p) / S`` (..., M).

    ``S = n_samples`` samples cover exactly one period. The one-sided amplitudes are
    ``2 P_k``; the Nyquist bin of an even ``S`` has no direction of travel and adds no
    area. Exact for a band-limited curve (orders below ``S / 2``), where the polygon
    through the samples is only an approximation (it falls short by O((k / S)^2)).
    """
    k = np.arange(np.shape(P)[-1])
    if n_samples % 2 == 0:
        k[-1] = 0
    return signed_loop_area(2 * np.asarray(P), 2 * np.asarray(Q), k)


def loop_area(x: np.ndarray, v: np.ndarray) -> float:
    """Absolute area [m^2/s] of the closed loop ``(x, v)`` sampled over exactly one period.

    ``|sampled_loop_area|`` of the samples (the Green's-theorem area of the band-limited
    curve through them). When ``v = dx/dt`` over the period ``T`` it equals
    ``T v_rms^2`` (mean removed) up to the orders at or above ``S / 2``, which it leaves out.
    """
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    S = x.size
    return float(abs(sampled_loop_area(np.fft.rfft(x) / S, np.fft.rfft(v) / S, S)))
