"""Order spectra of the synchronous average and time-domain statistics.

All spectral features come from the order amplitudes ``c_k`` of the synchronous
average (:func:`features.integrate.synchronous_orders`), so they are in shaft
orders and do not depend on the speed or on ``fs``:

- ``amp_<k>`` [m/s^2]: ``|c_k|`` at the shaft orders ``1 ... shaft_orders`` and at
  the piston orders ``j n`` with their sidebands ``j n +- 1 ... +- sidebands``.
- ``rel_<k>`` [1]: ``|c_k|`` divided by the RMS of the synchronous average (the
  order ratios of the scale-free variant).
- ``phase_<jn>`` [rad]: ``arg c_{jn} - j arg c^ref_n`` wrapped to (-pi, pi], the phase
  of piston order ``j n`` relative to the first piston order of a reference channel.
  A time shift ``tau`` turns ``c_k`` by ``k Omega tau``, so this difference does not
  depend on where the recording started (shifts by one piston pitch ``2 pi / n``
  included). Only piston orders have such phases: a non-piston order ``m`` would
  need ``m / n`` times the reference phase, which is ambiguous.
- ``centroid`` [order]: ``sum k |c_k|^2 / sum |c_k|^2``.
- ``rms_<lo>_<hi>`` [m/s^2] and ``frac_<lo>_<hi>`` [1]: RMS of the synchronous average
  in the order band ``lo ... hi`` and its fraction of the total energy. The default
  bands are octaves of the piston harmonic: orders ``1 ... n-1``, ``n ... 2n-1``,
  ``2n ... 4n-1``, ... up to ``max_order``.

Time-domain statistics of the raw (mean-removed) channel: ``rms``, ``peak`` (of
``|a|``) [m/s^2], ``crest`` (peak / rms), ``kurtosis`` (Pearson, 3 for a Gaussian),
``skewness``, and ``sync``, the fraction of the signal's energy that is
shaft-synchronous (RMS of the average over RMS of the signal, squared).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from simulate.solve import harmonic_rms

__all__ = [
    "band_edges",
    "band_features",
    "order_features",
    "order_set",
    "time_statistics",
]


def order_set(
    n_pistons: int,
    max_order: int,
    *,
    shaft_orders: int = 4,
    piston_orders: int = 8,
    sidebands: int = 2,
) -> list[int]:
    """Shaft orders whose amplitudes are features: ``1 ... shaft_orders`` and ``j n +- s``.

    Sorted, unique, within ``1 ... max_order``.
    """
    ks = set(range(1, shaft_orders + 1))
    for j in range(1, piston_orders + 1):
        for s in range(-sidebands, sidebands + 1):
            ks.add(j * n_pistons + s)
    return sorted(k for k in ks if 1 <= k <= max_order)


def piston_harmonics(n_pistons: int, max_order: int, piston_orders: int) -> list[int]:
    """Piston orders ``j n`` (``j = 1 ... piston_orders``) not above ``max_order``."""
    return [j * n_pistons for j in range(1, piston_orders + 1) if j * n_pistons <= max_order]


def band_edges(n_pistons: int, max_order: int) -> list[tuple[int, int]]:
    """Inclusive order bands ``(lo, hi)``: ``1 ... n-1``, then octaves of the piston order."""
    bands = []
    if n_pistons > 1:
        bands.append((1, n_pistons - 1))
    lo = n_pistons
    while lo <= max_order:
        hi = max_order if 2 * lo > max_order else 2 * lo - 1
        bands.append((lo, hi))
        lo = hi + 1
    return bands


def _wrap(phi: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] to (-pi, pi]."""
    out = np.mod(phi + np.pi, 2 * np.pi) - np.pi
    return np.where(out <= -np.pi, out + 2 * np.pi, out)


def order_features(
    coefficients: np.ndarray,
    *,
    n_pistons: int,
    reference: int = 0,
    shaft_orders: int = 4,
    piston_orders: int = 8,
    sidebands: int = 2,
    phase_orders: int | None = None,
) -> dict[str, np.ndarray]:
    """Order amplitudes, order ratios, relative phases and the centroid of channels (C, K + 1).

    Parameters
    ----------
    coefficients : array_like, complex, shape (C, K + 1)
        Order amplitudes of the synchronous averages [m/s^2], orders ``0 ... K``.
    n_pistons : int
        ``n``; piston orders are ``j n``.
    reference : int
        Row of the reference channel for the phases.
    shaft_orders, piston_orders, sidebands : int
        Which orders (see :func:`order_set`).
    phase_orders : int, optional
        Phases of the piston orders ``j n``, ``j = 1 ... phase_orders`` (default
        ``piston_orders``).

    Returns
    -------
    dict[str, numpy.ndarray]
        Keys ``amp_<k>``, ``rel_<k>``, ``phase_<jn>``, ``centroid``; values (C,).
    """
    c = np.atleast_2d(np.asarray(coefficients, dtype=complex))
    K = c.shape[1] - 1
    mag = np.abs(c)
    rms = harmonic_rms(c, np.arange(K + 1), axis=1)
    energy = 0.5 * np.sum(mag[:, 1:] ** 2, axis=1)  # rms**2 before the square root
    out: dict[str, np.ndarray] = {}
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in order_set(
            n_pistons,
            K,
            shaft_orders=shaft_orders,
            piston_orders=piston_orders,
            sidebands=sidebands,
        ):
            out[f"amp_{k}"] = mag[:, k]
            out[f"rel_{k}"] = mag[:, k] / rms
        ref = np.angle(c[reference, n_pistons]) if n_pistons <= K else 0.0
        n_ph = piston_orders if phase_orders is None else phase_orders
        for k in piston_harmonics(n_pistons, K, n_ph):
            out[f"phase_{k}"] = _wrap(np.angle(c[:, k]) - (k // n_pistons) * ref)
        k_all = np.arange(1, K + 1)
        out["centroid"] = np.sum(k_all * mag[:, 1:] ** 2, axis=1) / (2 * energy)
    return out


def band_features(
    coefficients: np.ndarray, bands: Sequence[tuple[int, int]]
) -> dict[str, np.ndarray]:
    """Band RMS [m/s^2] and energy fractions [1] of order amplitudes (C, K + 1).

    ``rms_<lo>_<hi>`` and ``frac_<lo>_<hi>`` for each inclusive order band ``(lo, hi)``.
    """
    c = np.atleast_2d(np.asarray(coefficients, dtype=complex))
    e = 0.5 * np.abs(c) ** 2
    e[:, 0] = 0.0
    total = e.sum(axis=1)
    cum = np.concatenate([np.zeros((e.shape[0], 1)), np.cumsum(e, axis=1)], axis=1)
    out: dict[str, np.ndarray] = {}
    with np.errstate(divide="ignore", invalid="ignore"):
        for lo, hi in bands:
            be = cum[:, hi + 1] - cum[:, lo]
            out[f"rms_{lo}_{hi}"] = np.sqrt(np.maximum(be, 0.0))
            out[f"frac_{lo}_{hi}"] = be / total
    return out


def time_statistics(
    signal: np.ndarray, synchronous_rms: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """RMS, peak, crest factor, kurtosis, skewness (and ``sync``) of channels (C, N).

    Parameters
    ----------
    signal : array_like, shape (C, N)
        Raw channels [m/s^2]; the mean of each is removed.
    synchronous_rms : array_like (C,), optional
        RMS of each channel's synchronous average [m/s^2]; adds ``sync`` = its
        square over the signal's mean square.
    """
    x = np.atleast_2d(np.asarray(signal, dtype=float))
    x = x - x.mean(axis=1, keepdims=True)
    m2 = np.mean(x * x, axis=1)
    rms = np.sqrt(m2)
    peak = np.max(np.abs(x), axis=1)
    x3 = x * x * x
    m3 = np.mean(x3, axis=1)
    m4 = np.mean(x3 * x, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = {
            "rms": rms,
            "peak": peak,
            "crest": peak / rms,
            "kurtosis": m4 / m2**2,
            "skewness": m3 / m2**1.5,
        }
        if synchronous_rms is not None:
            out["sync"] = np.asarray(synchronous_rms, dtype=float) ** 2 / m2
    return out


def synchronous_rms(coefficients: np.ndarray) -> np.ndarray:
    """RMS [m/s^2] of synchronous averages from their order amplitudes (C, K + 1), mean excluded."""
    c = np.atleast_2d(np.asarray(coefficients, dtype=complex))
    return harmonic_rms(c, np.arange(c.shape[1]), axis=1)
