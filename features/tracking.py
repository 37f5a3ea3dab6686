"""Computed order tracking: the shaft angle read off the vibration, and signals resampled to it.

A shaft whose speed fluctuates within a recording (a coupling's misalignment, a motor's
slip) turns at ``theta(t) = theta_0 + 2 pi f t + d(t)``: mean frequency ``f`` [Hz] and an
angle deviation ``d`` [rad]. Every shaft-order line ``k`` of the vibration is then phase
modulated by ``k d(t)``, which smears it into sidebands: the synchronous coefficient of
order ``k`` shrinks by about ``J_0(k |d|)`` (for a sinusoidal ``d``), so a ripple of 0.3 %
at 1x takes 8 % off order 196 and looks like a changed pump. Resampling the signal at equal
steps of ``theta`` (computed order tracking) undoes it.

:func:`track_shaft` (no tachometer needed). The pistons' lines ``k = n, 2n, ...`` of an
``n``-piston pump are ``n`` shaft orders apart, so the band ``|f' - k f| < (n/2) f`` around
piston order ``k`` holds its line and the line's own modulation sidebands (up to
``floor(n/2)`` orders away) and nothing else of the pump. The analytic signal of that band
(one inverse FFT of its positive-frequency bins), demodulated by ``exp(-i 2 pi k f t)``,
has the phase ``k d(t) + const``; each band's ``d_k = phase / k`` is an estimate of the same
deviation, with noise variance ``~ (sigma_k / (k |a_k|))^2`` per sample (``a_k`` the line's
amplitude, ``sigma_k`` the noise in the band). The bands of every channel are combined with
inverse-variance weights; the combined deviation's linear trend (a mean-speed error) goes
into ``f``. The deviation counts as *significant* when its variance exceeds
``SIGNIFICANCE`` times what the noise alone gives (computed from the same weights); it is then
represented as a slow drift and ripples at shaft orders 1 to ``RIPPLE_ORDERS`` (fitted by least
squares), which keeps the estimate's noise out of the resampling.

:func:`resample_to_angle`: the signal at the times ``t(theta_m)`` of equally spaced angles
``theta_m`` (the same number per revolution as the original samples at speed ``f``), by
windowed-sinc interpolation (``SINC_TAPS`` taps, Kaiser window): band-limited, accurate to
~1e-4 of a line's amplitude up to 0.45 ``fs``. The result is sampled as if the shaft turned at
exactly ``f``: any synchronous analysis (``features.synchronous_fit``) then applies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft

from simulate.pressure import piston_orders

from .signals import check_fs

#: A deviation is significant when its variance exceeds this many times the noise's [1].
SIGNIFICANCE = 4.0
#: Taps of the windowed-sinc interpolation of :func:`resample_to_angle`.
SINC_TAPS = 48
#: Kaiser window shape of the interpolation kernel.
_KAISER_BETA = 8.0
#: Most bands combined (the strongest by phase precision).
MAX_BANDS = 24
#: Largest relative speed fluctuation taken for a shaft's (larger: not one shaft's lines) [1].
MAX_FLUCTUATION = 0.1
#: Highest shaft order of a speed ripple followed by the tracked angle.
RIPPLE_ORDERS = 3
#: Fraction of the recording at each end left out of the deviation's fit [1].
EDGE = 0.02


@dataclass(frozen=True)
class ShaftTrack:
    """The shaft angle of one recording (:func:`track_shaft`).

    Attributes
    ----------
    shaft_hz : float
        Mean shaft frequency [Hz] (the given one corrected by the deviation's trend).
    deviation : ndarray (N,)
        ``d(t)`` at the sample times: the angle minus ``theta_0 + 2 pi shaft_hz t`` [rad],
        mean zero.
    speed_rms : float
        RMS of the relative speed fluctuation ``d'(t) / (2 pi shaft_hz)`` [1].
    noise_ratio : float
        Variance of ``d`` over the variance the noise alone would give [1] (about 1 for a
        steady shaft).
    significant : bool
        ``noise_ratio > SIGNIFICANCE`` and the fluctuation stays below ``MAX_FLUCTUATION``: the
        speed fluctuates beyond what the noise explains (``deviation`` is zero otherwise).
    bands : int
        Number of (channel, piston order) bands combined.
    """

    shaft_hz: float
    deviation: np.ndarray
    speed_rms: float
    noise_ratio: float
    significant: bool
    bands: int


def track_shaft(
    signal: np.ndarray,
    fs: float,
    shaft_hz: float,
    *,
    n_pistons: int = 7,
    max_order: int | None = None,
) -> ShaftTrack:
    """The shaft angle's deviation from uniform rotation, read off the piston-order lines.

    Parameters
    ----------
    signal : array_like, shape (N,) or (C, N)
        One or several channels recorded together [any unit].
    fs : float
        Sampling rate [Hz].
    shaft_hz : float
        Mean shaft frequency [Hz], known to a fraction of a bin (``features.estimate_shaft_hz``).
    n_pistons : int
        ``n``: piston orders are ``n, 2n, ...`` and ``n`` shaft orders apart.
    max_order : int, optional
        Highest shaft order used (default: the highest whose band lies below ``fs / 2``).

    Returns
    -------
    ShaftTrack

    Raises
    ------
    ValueError
        For non-finite input, fewer than 4 revolutions or no piston order below Nyquist.
    """
    x = np.atleast_2d(np.asarray(signal, dtype=float))
    check_fs(fs)
    if not (math.isfinite(shaft_hz) and shaft_hz > 0):
        raise ValueError(f"shaft_hz must be a positive frequency [Hz], got {shaft_hz!r}")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal holds NaN or infinite samples")
    n = int(n_pistons)
    C, N = x.shape
    if N * shaft_hz / fs < 4:
        raise ValueError("fewer than 4 revolutions: the shaft angle cannot be tracked")
    half = 0.5 * n * shaft_hz  # half the spacing of the piston lines [Hz]
    top = (fs / 2 - half) / shaft_hz
    top = int(top if max_order is None else min(top, max_order))
    orders = piston_orders(n, top)
    if orders.size == 0:
        raise ValueError(f"no piston order of {shaft_hz:.4g} Hz has its band below fs / 2")
    X = scipy.fft.rfft(x - x.mean(axis=1, keepdims=True), axis=1)
    freqs = np.arange(X.shape[1]) * fs / N
    t = np.arange(N) / fs
    cands = _bands(X, freqs, orders, shaft_hz, half)
    if not cands:
        return ShaftTrack(float(shaft_hz), np.zeros(N), 0.0, 1.0, False, 0)
    d, noise_var = _combined_deviation(X, cands, shaft_hz, t)
    slope, icept = np.polyfit(t, d, 1)
    d = d - (slope * t + icept)
    f = float(shaft_hz + slope / (2 * math.pi))
    ratio = float(np.var(d) / noise_var)
    d = _smooth_deviation(d, t, f)
    speed = np.gradient(d, t) / (2 * math.pi * f)
    # A deviation that would turn the shaft backwards or change its speed by more than
    # MAX_FLUCTUATION is not a fluctuating shaft but bands without a common line (another
    # machine, or noise): it is not used.
    significant = ratio > SIGNIFICANCE and float(np.max(np.abs(speed))) < MAX_FLUCTUATION
    return ShaftTrack(
        f,
        d if significant else np.zeros(N),
        float(np.sqrt(np.mean(speed**2))),
        ratio,
        bool(significant),
        len(cands),
    )


def _bands(
    X: np.ndarray, freqs: np.ndarray, orders: np.ndarray, shaft_hz: float, half: float
) -> list[tuple[float, int, int, np.ndarray]]:
    """The (phase variance, channel, order, bins) of the bands whose line stands 20 dB above
    their noise, at most ``MAX_BANDS``, the most precise first.

    The noise per band is the median power of its bins away from the shaft-order lines (a
    line and its leakage occupy a few bins; the median ignores them).
    """
    cands = []
    for k in orders:
        band = np.flatnonzero(np.abs(freqs - k * shaft_hz) < half)
        if band.size < 8:
            continue
        line = band[np.argmin(np.abs(freqs[band] - k * shaft_hz))]
        P = np.abs(X[:, band]) ** 2
        noise = np.median(P, axis=1) / math.log(2.0) + 1e-300  # E|X|^2 of the noise bins
        amp2 = np.abs(X[:, line]) ** 2
        # per-sample phase variance of the band's analytic signal ~ (band noise power) /
        # (line power); as an angle, divided by k^2.
        var = (noise * band.size) / np.maximum(amp2, 1e-300) / k**2
        for c in range(X.shape[0]):
            if amp2[c] > 100.0 * noise[c]:
                cands.append((float(var[c]), c, int(k), band))
    cands.sort(key=lambda v: v[0])
    return cands[:MAX_BANDS]


def _combined_deviation(
    X: np.ndarray, cands: list[tuple[float, int, int, np.ndarray]], shaft_hz: float, t: np.ndarray
) -> tuple[np.ndarray, float]:
    """The bands' angle deviations [rad] combined with inverse-variance weights, and the
    variance of the combination for noise alone [rad^2]."""
    N = t.size
    num = np.zeros(N)
    wsum = 0.0
    for var, c, k, band in cands:
        spec = np.zeros(N, dtype=complex)
        spec[band] = X[c, band]
        z = scipy.fft.ifft(spec) * np.exp(-2j * math.pi * k * shaft_hz * t)
        phase = np.unwrap(np.angle(z))
        d = (phase - phase.mean()) / k
        num += d / var
        wsum += 1.0 / var
    return num / wsum, 1.0 / wsum


def _smooth_deviation(d: np.ndarray, t: np.ndarray, f: float) -> np.ndarray:
    """The deviation as a slow drift (a cubic in time) and ripples at shaft orders 1 to
    ``RIPPLE_ORDERS`` (least squares, the first and last ``EDGE`` of the recording left out,
    where the bands' circular analytic signals are least accurate): the estimate's noise,
    which would jitter the resampling and take ``~ k^2 var(d) / 2`` off order ``k``, is left
    out; a fluctuation of another form is kept only as far as these functions follow it."""
    tau = 2.0 * (t - t[0]) / max(t[-1] - t[0], 1e-300) - 1.0
    cols = [tau**2, tau**3]
    for m in range(1, RIPPLE_ORDERS + 1):
        th = 2 * math.pi * m * f * t
        cols += [np.cos(th), np.sin(th)]
    X = np.stack([np.ones_like(tau), tau] + cols, axis=1)
    n = t.size
    keep = slice(int(EDGE * n), n - int(EDGE * n))
    beta, *_ = np.linalg.lstsq(X[keep], d[keep], rcond=None)
    fit = X[:, 2:] @ beta[2:]
    return fit - fit.mean()


def _kernel(frac: np.ndarray, taps: int) -> np.ndarray:
    """Windowed-sinc weights (M, taps) for fractional delays ``frac`` in [0, 1)."""
    j = np.arange(-(taps // 2) + 1, taps // 2 + 1)  # tap offsets
    u = j[None, :] - frac[:, None]  # in (-taps/2, taps/2]
    half = taps / 2.0
    # the Kaiser window over the kernel's support, evaluated at u (continuous)
    arg = np.clip(1.0 - (u / half) ** 2, 0.0, None)
    win = np.i0(_KAISER_BETA * np.sqrt(arg)) / np.i0(_KAISER_BETA)
    return np.sinc(u) * win


def resample_to_angle(signal: np.ndarray, fs: float, track: ShaftTrack) -> np.ndarray:
    """The signal at equal steps of the shaft angle (see the module docstring).

    Parameters
    ----------
    signal : array_like, shape (N,) or (C, N)
    fs : float
        Sampling rate [Hz].
    track : ShaftTrack
        From :func:`track_shaft` on the same signal.

    Returns
    -------
    ndarray, shape (C, M) or (M,)
        ``M < N`` samples at equally spaced angles ``2 pi track.shaft_hz / fs`` apart (those
        whose kernel lies inside the recording: ``SINC_TAPS / 2`` samples from each end are
        lost): sampled as if the shaft turned at exactly ``track.shaft_hz``. Without a
        significant deviation the signal itself (a copy).
    """
    x = np.asarray(signal, dtype=float)
    one = x.ndim == 1
    x2 = np.atleast_2d(x)
    N = x2.shape[1]
    if not track.significant or not np.any(track.deviation):
        return x.copy()
    w = 2 * math.pi * track.shaft_hz / fs  # angle per sample at the mean speed
    theta = w * np.arange(N) + track.deviation  # angle at the sample times
    if np.any(np.diff(theta) <= 0):
        raise ValueError("the tracked shaft angle is not increasing: the track is unusable")
    target = theta[0] + w * np.arange(N)
    target = target[target <= theta[-1]]
    tau = np.interp(target, theta, np.arange(N, dtype=float))  # sample index of each angle
    taps = SINC_TAPS
    # only where the kernel lies inside the recording (no made-up samples at the ends)
    inside = (tau >= taps // 2) & (tau <= N - 1 - taps // 2)
    tau = tau[inside]
    i0 = np.floor(tau).astype(int)
    frac = tau - i0
    K = _kernel(frac, taps)  # (M, taps)
    offs = np.arange(-(taps // 2) + 1, taps // 2 + 1)
    idx = np.clip(i0[:, None] + offs[None, :], 0, N - 1)
    out = np.empty((x2.shape[0], tau.size))
    for c in range(x2.shape[0]):
        out[c] = np.sum(x2[c][idx] * K, axis=1)
    return out[0] if one else out
