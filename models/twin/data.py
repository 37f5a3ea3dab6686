"""What a twin reads from a recording: the complex piston-order coefficients and their noise.

A recording is given as a ``features.Recording``, a mapping ``{"channels": {name: samples},
"fs": Hz, "shaft_hz": Hz (optional), "name": str (optional)}``, or a row of the generator's
table (a ``pandas.Series`` with channel columns, ``fs`` and ``omega`` [rad/s]; its speed is
then known). Samples are acceleration [m/s^2].

From it (:func:`order_data`): the shaft speed (given, else estimated from all the
recording's channels by ``features.speed.resolve_shaft_hz``, as the classifier reads it),
the exact least-squares synchronous average (``features.synchronous_fit``) and, at the
piston orders ``k = n, 2n, ... <= max_order`` below the Nyquist frequency, the coefficients
``y_ck`` (one-sided, piston 1's angle reference at the first sample) and the noise SD of
each coefficient ``sd_c = 2 sigma_c / sqrt(n_samples)`` (``SynchronousFit.coefficient_sd``,
from the non-synchronous residual of channel ``c``).

Whitening (:meth:`OrderData.sigma`): ``s_c^2 = sd_c^2 + (model_error * a_c)^2`` with ``a_c`` the
RMS of the channel's piston-order coefficients: the measured noise, floored by a relative
model error. Without the floor a noiseless recording (float32 samples: ``sd ~ 1e-8 a``) would
weigh differences far below anything the model claims to reproduce; see ``docs/twin.md``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from features import synchronous_fit
from features.integrate import fit_order
from features.noise import order_band_noise
from features.readers import Recording, as_recording
from features.signals import check_fs
from features.speed import resolve_shaft_hz
from features.tracking import resample_to_angle, track_shaft
from simulate.points import POINTS
from simulate.schema import AXES, is_channel_name, parse_channel

#: Piston-order power of the strongest channel, in units of one coefficient's noise power,
#: below which a recording is said to hold no synchronous content [1]. Pure noise gives 1
#: on average; the generator's recordings give ~3e3 at 10 dB SNR and ~3e5 at 30 dB.
MIN_SYNCHRONOUS_POWER = 10.0
#: Highest frequency used after order tracking, as a fraction of the sampling rate [1]: the
#: windowed-sinc resampling (``features.tracking``) is accurate to ~1e-5 below 0.3 fs and
#: loses accuracy towards Nyquist (measured: 5e-3 of a line at 0.49 fs).
TRACKED_BAND = 0.4
#: Comb score of an estimated speed (``features.estimate_shaft_hz``) below which the recording
#: has no comb of lines at all [1]: white noise scores 0.000, recordings of other machines in
#: ``../shared/realdata`` 0.13-0.55, the model's recordings ~1.
MIN_COMB_SCORE = 0.05


def as_recording_list(recordings: Any) -> list[Recording]:
    """``features.Recording`` s (``features.readers.as_recording``) from one recording, a
    sequence of them, or a table (its rows)."""
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover
        pd = None
    if pd is not None and isinstance(recordings, pd.DataFrame):
        return [as_recording(row, f"row {i}") for i, (_, row) in enumerate(recordings.iterrows())]
    if (
        isinstance(recordings, Mapping)
        or hasattr(recordings, "channels")
        or (pd is not None and isinstance(recordings, pd.Series))
    ):
        return [as_recording(recordings)]
    if isinstance(recordings, Sequence) and not isinstance(recordings, str | bytes):
        return [as_recording(r, f"recording {i}") for i, r in enumerate(recordings)]
    raise ValueError(
        f"recordings: expected a recording, a sequence of recordings or a table, "
        f"got {type(recordings).__name__}"
    )


def measurement_channels(names: Sequence[str]) -> list[str]:
    """The names that are known measurement channels ``P<k>_<axis>`` (file columns dropped)."""
    out = []
    for n in names:
        if is_channel_name(n):
            point, axis = parse_channel(n)
            if point in POINTS and axis in AXES:
                out.append(f"{point}_{axis}")
    return out


@dataclass(frozen=True, eq=False)
class OrderData:
    """Piston-order coefficients of one recording (see the module docstring).

    Attributes
    ----------
    name : str
    channels : tuple of str
    orders : ndarray (H,)
        Piston orders ``k`` used.
    y : ndarray complex (C, H)
        One-sided coefficients [m/s^2].
    sd : ndarray (C, H)
        Noise SD of each complex coefficient [m/s^2] (``2 sigma_ck / sqrt(n)``, ``sigma_ck``
        the noise under order ``k`` of channel ``c``: ``features.noise.order_band_noise``).
    scale : ndarray (C,)
        RMS of ``|y_ck|`` over the orders [m/s^2].
    shaft_hz : float
    shaft_source : {"given", "estimated"}
    speed_score : float or None
        Comb score of an estimated speed (``features.estimate_shaft_hz``).
    noise_rms : ndarray (C,)
        Non-synchronous residual RMS per channel [m/s^2].
    revolutions : int
    speed_rms : float
        RMS relative fluctuation of the shaft speed within the recording [1]
        (``features.tracking.track_shaft``; noise-level when ``tracked`` is False).
    tracked : bool
        The speed fluctuated significantly and the samples were resampled to the shaft angle.
    """

    name: str
    channels: tuple[str, ...]
    orders: np.ndarray
    y: np.ndarray
    sd: np.ndarray
    scale: np.ndarray
    shaft_hz: float
    shaft_source: str
    speed_score: float | None
    noise_rms: np.ndarray
    revolutions: int
    speed_rms: float = 0.0
    tracked: bool = False

    @property
    def omega(self) -> float:
        """Shaft speed [rad/s]."""
        return 2 * math.pi * self.shaft_hz

    def sigma(self, model_error: float | np.ndarray) -> np.ndarray:
        """Whitening SD (C, H) [m/s^2]: the noise floored by ``model_error * scale`` (a
        relative floor, one for all channels or one per channel)."""
        eps = np.reshape(np.asarray(model_error, dtype=float), (-1, 1))
        return np.sqrt(self.sd**2 + (eps * self.scale[:, None]) ** 2)

    def synchronous_power(self) -> np.ndarray:
        """``sum_k |y_ck|^2 / (H sd_c^2)`` per channel: about 1 for pure noise [1]."""
        tiny = np.finfo(float).tiny
        return np.sum(np.abs(self.y) ** 2 / np.maximum(self.sd**2, tiny), axis=1) / self.orders.size


def order_data(
    sig: Recording,
    channels: Sequence[str],
    n_pistons: int,
    max_order: int,
    *,
    shaft_hz: float | None = None,
    check_content: bool | Literal["lenient"] = True,
    track: bool = True,
) -> OrderData:
    """The piston-order coefficients of ``sig`` at ``channels`` (``ValueError`` when unusable).

    Parameters
    ----------
    sig : features.Recording
    channels : sequence of str
        Channels to read; every one must be in the recording.
    n_pistons : int
        ``n``: the orders used are ``n, 2n, ...``.
    max_order : int
        Highest shaft order used (also limited to two frequency bins below ``fs / 2``).
    shaft_hz : float, optional
        Shaft frequency [Hz]; default the recording's own, else estimated.
    check_content : bool or "lenient"
        Raise when no channel carries piston orders above the noise; ``"lenient"``: only when
        moreover an estimated speed found no comb of lines at all (a recording of another
        machine is then returned, for the caller to find it inconsistent).
    track : bool
        Computed order tracking (``features.tracking``): where the shaft speed fluctuates
        significantly within the recording, resample it to the shaft angle first.
    """
    missing = [c for c in channels if c not in sig.channels]
    if missing:
        have = ", ".join(sig.channels) or "none"
        raise ValueError(f"{sig.source}: missing channel(s) {', '.join(missing)} (it has {have})")
    x = np.stack([np.asarray(sig.channels[c], dtype=float).ravel() for c in channels])
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{sig.source}: NaN or infinite samples")
    check_fs(sig.fs, what=sig.source)
    try:  # the speed the classifier reads from the same recording (all its channels)
        speed = resolve_shaft_hz(
            sig.channels,
            sig.fs,
            shaft_hz=sig.shaft_hz if shaft_hz is None else shaft_hz,
            n_pistons=n_pistons,
        )
    except ValueError as exc:
        raise ValueError(f"{sig.source}: {exc}") from None
    given, score, source = speed.shaft_hz, speed.score, speed.source
    speed_rms, tracked = 0.0, False
    if track and x.shape[1] * given / sig.fs >= 8:
        tr = track_shaft(x, sig.fs, given, n_pistons=n_pistons, max_order=max_order)
        speed_rms = tr.speed_rms
        if tr.significant:
            x = resample_to_angle(x, sig.fs, tr)
            given, tracked = tr.shaft_hz, True
    duration = x.shape[1] / sig.fs
    top = min(int(max_order), fit_order(sig.fs, given, duration))
    if tracked:  # the resampling is accurate only well below Nyquist (features.tracking)
        top = min(top, int(TRACKED_BAND * sig.fs / given))
    orders = np.arange(n_pistons, top + 1, n_pistons)
    if orders.size < 2:
        raise ValueError(
            f"{sig.source}: fs = {sig.fs:g} Hz at {given:.4g} Hz shaft speed leaves "
            f"fewer than two piston orders below the Nyquist frequency"
        )
    data = dataclasses.replace(
        _coefficients(sig, tuple(channels), x, given, orders),
        shaft_source=source,
        speed_score=score,
        speed_rms=float(speed_rms),
        tracked=bool(tracked),
    )
    _check_content(data, check_content, n_pistons)
    return data


def _coefficients(
    sig: Recording, channels: tuple[str, ...], x: np.ndarray, shaft_hz: float, orders: np.ndarray
) -> OrderData:
    """The synchronous fit of ``x`` (C, N) at ``orders`` and the noise under each (the
    speed's source and tracking left to the caller)."""
    try:
        fit = synchronous_fit(x, sig.fs, shaft_hz, int(orders[-1]))
    except ValueError as exc:
        raise ValueError(f"{sig.source}: {exc}") from None
    y = fit.coefficients[:, orders]
    scale = np.sqrt(np.mean(np.abs(y) ** 2, axis=1))
    sigma = order_band_noise(
        x[:, : fit.samples], sig.fs, shaft_hz, orders, fallback=np.asarray(fit.noise_rms)
    )
    sigma = _smooth_bands(sigma)
    return OrderData(
        sig.source,
        channels,
        orders,
        y,
        2.0 * sigma / math.sqrt(fit.samples),
        scale,
        float(shaft_hz),
        "given",
        None,
        np.asarray(fit.noise_rms),
        fit.revolutions,
    )


def _check_content(
    data: OrderData, check_content: bool | Literal["lenient"], n_pistons: int
) -> None:
    """``ValueError`` when no channel carries piston orders above the noise (``order_data``'s
    ``check_content``)."""
    empty = float(np.max(data.synchronous_power())) < MIN_SYNCHRONOUS_POWER
    if check_content == "lenient":
        source, score = data.shaft_source, data.speed_score
        empty = empty and (source == "given" or (score or 0.0) < MIN_COMB_SCORE)
    if check_content and empty:
        raise ValueError(
            f"{data.name}: no shaft-synchronous content: the piston orders of {n_pistons} x "
            f"{data.shaft_hz:.4g} Hz carry at most {float(np.max(data.synchronous_power())):.3g} "
            "times the noise power of one coefficient (pure noise gives 1); is this a recording "
            "of the pump at that speed?"
        )


def _smooth_bands(sigma: np.ndarray, half: int = 2) -> np.ndarray:
    """Geometric mean over ``2 half + 1`` neighbouring bands: each band's median rests on a
    few tens of bins (~13 % scatter at 1 s); the noise floor varies slowly with order."""
    logs = np.log(np.maximum(sigma, 1e-300))
    out = np.empty_like(logs)
    H = logs.shape[1]
    for h in range(H):
        a, b = max(0, h - half), min(H, h + half + 1)
        out[:, h] = logs[:, a:b].mean(axis=1)
    return np.exp(out)
