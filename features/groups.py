"""The feature groups: their names, and their values for one recording.

Groups (:data:`features.GROUPS`): ``time`` statistics of the raw signal, ``order``
amplitudes and phases and ``band`` RMS of the synchronous average, the ``trajectory``
(displacement-velocity) and ``trajectory_va`` (velocity-acceleration) loop descriptors,
and ``ratio`` of each channel's RMS and loop area to the reference channel's.

Which features, and why these defaults
--------------------------------------
Identical pistons excite only the piston orders ``j n``: every other shaft order of a
simulated recording is zero, so its amplitude is noise (or round-off) and a model fed
with it learns noise. On a real pump, piston-to-piston differences put lines at the
shaft orders and their sidebands, a symptom of other faults than swash-plate wear:
``shaft_orders`` and ``sidebands`` bring them in on request (default 0). Amplitudes of
the piston orders up to ``piston_orders x n`` (default 14, orders 7 ... 98) and phases
of the first ``phase_orders`` (default 5, orders 7 ... 35) carry the wear signature
that survives unit-to-unit spread; see ``docs/models.md`` for the measurements.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from simulate.schema import FEATURE_SEP

from .descriptors import descriptor_names, loop_descriptors
from .readers.base import Recording
from .signals import check_signal
from .spectral import band_features, order_features, synchronous_rms, time_statistics
from .speed import resolve_shaft_hz
from .trajectory import trajectories

__all__ = ["feature_layout", "group_keys", "group_values", "recording_features"]

#: Statistics of the ``time`` group.
TIME_KEYS = ("rms", "peak", "crest", "kurtosis", "skewness", "sync")


def group_keys(
    groups: Sequence[str],
    *,
    n_pistons: int,
    max_order: int,
    n_fourier: int,
    bands: Sequence[tuple[int, int]],
    orders: Mapping[str, int],
) -> list[str]:
    """Per-channel feature keys ``<group>__<name>`` of ``groups``, in computation order.

    Parameters
    ----------
    groups : sequence of str
        Groups to compute (a subset of :data:`features.GROUPS`).
    n_pistons : int
        Number of pistons ``n``.
    max_order : int
        Highest shaft order of the synchronous average.
    n_fourier : int
        Fourier shape descriptors per direction and plane.
    bands : sequence of (int, int)
        Inclusive order bands of the ``band`` group.
    orders : mapping
        ``shaft_orders``, ``piston_orders``, ``sidebands``, ``phase_orders`` of
        :func:`features.order_features`.
    """
    sep = FEATURE_SEP
    keys: list[str] = []
    dummy = np.ones((1, max_order + 1), dtype=complex)
    if "time" in groups:
        keys += [f"time{sep}{k}" for k in TIME_KEYS]
    if "order" in groups:
        keys += [f"order{sep}{k}" for k in order_features(dummy, n_pistons=n_pistons, **orders)]
    if "band" in groups:
        keys += [f"band{sep}{k}" for k in band_features(dummy, bands)]
    if "trajectory" in groups:
        names = descriptor_names(n_fourier=n_fourier, labels=("x", "v"))
        keys += [f"trajectory{sep}{k}" for k in names]
    if "trajectory_va" in groups:
        names = descriptor_names(n_fourier=n_fourier, labels=("v", "a"))
        keys += [f"trajectory_va{sep}{k}" for k in names]
    if "ratio" in groups:
        keys += [f"ratio{sep}rms", f"ratio{sep}area"]
    return keys


def feature_layout(
    keys: Sequence[str], channels: Sequence[str], reference_channel: str, n_pistons: int
) -> tuple[np.ndarray, list[str]]:
    """Where each output feature comes from: ``(key, channel)`` index pairs and the names.

    Every key of every channel, except on the reference channel the features that are 1
    or 0 by definition there (its ratios, the phase of the first piston order).

    Returns
    -------
    layout : ndarray of int, shape (n_features, 2)
        Index into ``keys`` and into ``channels`` of each feature.
    names : list of str
        ``<channel>__<group>__<name>`` of each feature.
    """
    sep = FEATURE_SEP
    ref_skip = {f"order{sep}phase_{n_pistons}", f"ratio{sep}rms", f"ratio{sep}area"}
    layout, names = [], []
    for ci, ch in enumerate(channels):
        for ki, key in enumerate(keys):
            if ch == reference_channel and key in ref_skip:
                continue
            layout.append((ki, ci))
            names.append(f"{ch}{sep}{key}")
    return np.asarray(layout, dtype=int).reshape(-1, 2), names


def group_values(
    groups: Sequence[str],
    signals: np.ndarray,
    coefficients: np.ndarray,
    displacement: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    *,
    n_pistons: int,
    reference: int,
    n_fourier: int,
    bands: Sequence[tuple[int, int]],
    orders: Mapping[str, int],
) -> dict[str, np.ndarray]:
    """Values of every key of :func:`group_keys` for one recording, one per channel.

    Parameters
    ----------
    groups : sequence of str
        Groups to compute.
    signals : ndarray (C, N)
        The raw acceleration [m/s^2] (for the ``time`` statistics).
    coefficients : ndarray (C, max_order + 1)
        Complex order coefficients of the synchronous average [m/s^2].
    displacement, velocity, acceleration : ndarray (C, S)
        One averaged revolution [m], [m/s], [m/s^2].
    n_pistons, n_fourier, bands, orders
        As :func:`group_keys`.
    reference : int
        Index of the reference channel (phases and ratios).

    Returns
    -------
    dict of str to ndarray (C,)
        Keyed ``<group>__<name>``; may hold more keys than ``groups`` asks for.

    Raises
    ------
    ValueError
        From the loop descriptors (a degenerate loop).
    """
    sep = FEATURE_SEP
    d: dict[str, np.ndarray] = {}
    if "time" in groups or "ratio" in groups:
        for k, val in time_statistics(signals, synchronous_rms(coefficients)).items():
            d[f"time{sep}{k}"] = val
    if "order" in groups:
        feats = order_features(coefficients, n_pistons=n_pistons, reference=reference, **orders)
        for k, val in feats.items():
            d[f"order{sep}{k}"] = val
    if "band" in groups:
        for k, val in band_features(coefficients, bands).items():
            d[f"band{sep}{k}"] = val
    if "trajectory" in groups or "ratio" in groups:
        xv = loop_descriptors(
            displacement, velocity, cycles=n_pistons, n_fourier=n_fourier, labels=("x", "v")
        )
        for k, val in xv.items():
            d[f"trajectory{sep}{k}"] = val
    if "trajectory_va" in groups:
        va = loop_descriptors(
            velocity, acceleration, cycles=n_pistons, n_fourier=n_fourier, labels=("v", "a")
        )
        for k, val in va.items():
            d[f"trajectory_va{sep}{k}"] = val
    if "ratio" in groups:
        rms, area = d[f"time{sep}rms"], d[f"trajectory{sep}area"]
        with np.errstate(divide="ignore", invalid="ignore"):
            d[f"ratio{sep}rms"] = rms / rms[reference]
            d[f"ratio{sep}area"] = area / area[reference]
    return d


def _revolution(
    A: np.ndarray,
    fs: float,
    shaft_hz: float | None,
    n_pistons: int,
    *,
    max_order: int,
    samples_per_rev: int,
    min_revolutions: int,
    shaft_hz_range: tuple[float, float],
) -> tuple[float, float, tuple]:
    """The shaft speed [Hz], its comb score (NaN when given) and the averaged revolution
    (:func:`features.trajectory.trajectories`) of the channels ``A`` (C, N) [m/s^2].

    A ``ValueError`` at an estimated speed says so, with the comb score.
    """
    n, score = n_pistons, math.nan
    try:
        speed = resolve_shaft_hz(
            A, fs, shaft_hz=shaft_hz, n_pistons=n, shaft_hz_range=shaft_hz_range
        )
        shaft = speed.shaft_hz
        score = math.nan if speed.score is None else speed.score
        if n * shaft >= fs / 2:
            raise ValueError(
                f"fs = {fs:g} Hz is too low for the first piston order {n} at shaft speed "
                f"{shaft:.4g} Hz ({n * shaft:.1f} Hz is not below fs/2)"
            )
        revolution = trajectories(
            A,
            fs,
            shaft,
            max_order=max_order,
            samples_per_rev=samples_per_rev,
            min_revolutions=min_revolutions,
        )
    except ValueError as exc:
        how = (
            f" (shaft speed estimated from the signals, comb score {score:.2f})"
            if shaft_hz is None and math.isfinite(score)
            else ""
        )
        raise ValueError(f"{exc}{how}") from None
    return shaft, score, revolution


def recording_features(
    rec: Recording,
    *,
    channels: Sequence[str],
    reference_channel: str,
    groups: Sequence[str],
    keys: Sequence[str],
    layout: np.ndarray,
    n_pistons: int,
    max_order: int,
    samples_per_rev: int,
    min_revolutions: int,
    shaft_hz_range: tuple[float, float],
    n_fourier: int,
    bands: Sequence[tuple[int, int]],
    orders: Mapping[str, int],
) -> tuple[np.ndarray, np.ndarray]:
    """The features of one recording, as laid out by :func:`feature_layout`, and its info.

    The signals are checked (:func:`features.check_signal`), the shaft speed taken from
    ``rec`` or estimated, one revolution averaged (:func:`features.trajectory.trajectories`)
    and :func:`group_values` computed.

    Parameters
    ----------
    rec : features.Recording
        The recording: ``channels`` [m/s^2] (those named by ``channels``), ``fs`` [Hz],
        ``shaft_hz`` [Hz] or None (estimated); ``source`` names it in messages.
    channels, reference_channel : sequence of str, str
        Channel names and the reference among them.
    groups, keys, layout
        The groups, :func:`group_keys` and :func:`feature_layout`'s layout.
    n_pistons, max_order, samples_per_rev, min_revolutions, shaft_hz_range
        As :class:`features.FeatureExtractor`.
    n_fourier, bands, orders
        As :func:`group_keys`.

    Returns
    -------
    values : ndarray (n_features,)
    info : ndarray (4,)
        Shaft frequency [Hz], 1.0 where it was estimated, the estimate's comb score (NaN
        when given) and the complete revolutions averaged.

    Raises
    ------
    ValueError
        Naming the recording and its channels: bad samples, a speed or ``fs`` that does
        not suit, too few revolutions, a degenerate loop.
    """
    for c in channels:
        check_signal(rec.channels[c], what=f"{rec.source}, channel {c}")
    A, n = rec.as_array(channels), n_pistons
    try:
        shaft, score, (x, v, a, c, R) = _revolution(
            A,
            rec.fs,
            rec.shaft_hz,
            n,
            max_order=max_order,
            samples_per_rev=samples_per_rev,
            min_revolutions=min_revolutions,
            shaft_hz_range=shaft_hz_range,
        )
        ref = list(channels).index(reference_channel)
        d = group_values(
            groups,
            A,
            c,
            x,
            v,
            a,
            n_pistons=n,
            reference=ref,
            n_fourier=n_fourier,
            bands=bands,
            orders=orders,
        )
    except ValueError as exc:
        raise ValueError(f"{rec.source}, channel(s) {', '.join(channels)}: {exc}") from None
    table = np.stack([d[k] for k in keys])  # (keys, C)
    values = table[layout[:, 0], layout[:, 1]]
    return values, np.array([shaft, float(rec.shaft_hz is None), score, R], dtype=float)
