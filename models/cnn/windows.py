"""The CNN's input: windows of whole revolutions on a fixed angle grid, and their scaling.

A recording of a table (its ``fs`` [Hz] and ``omega`` [rad/s]) becomes windows either as
exact synchronous averages of consecutive parts (``input="average"``) or by resampling
to ``samples_per_rev`` samples per revolution (``input="resampled"``, see
``resample_revolutions``); an array of windows is used as it is. No torch here.
"""

from __future__ import annotations

import functools
import math
from fractions import Fraction
from typing import Any

import numpy as np
import pandas as pd
from sklearn.utils.validation import check_array, validate_data

from features.signals import check_signal
from simulate.schema import is_channel_name

#: Largest denominator of the rational resampling ratio (see ``resample_revolutions``).
_MAX_DENOMINATOR = 10000
#: Floor of a per-channel scale, relative to the largest channel scale [1].
_SCALE_FLOOR = 1e-12


def is_recording_table(X: Any) -> bool:
    """True when ``X`` is a recording table: a DataFrame with ``fs``, ``omega`` and channels."""
    return (
        isinstance(X, pd.DataFrame)
        and "fs" in X.columns
        and "omega" in X.columns
        and any(is_channel_name(c) for c in X.columns)
    )


@functools.lru_cache(maxsize=32)
def _lowpass(up: int, down: int) -> np.ndarray:
    """The anti-alias filter that ``scipy.signal.resample_poly`` designs, cached per ratio."""
    m = max(up, down)
    import scipy.signal

    h = scipy.signal.firwin(2 * 10 * m + 1, 1.0 / m, window=("kaiser", 5.0))
    h.setflags(write=False)
    return h


def resample_revolutions(
    x: np.ndarray, fs: float, shaft_hz: float, samples_per_rev: int
) -> tuple[np.ndarray, float]:
    """Resample signals ``x`` (channels, N) at ``fs`` [Hz] to ``samples_per_rev`` per revolution.

    The ratio ``samples_per_rev * shaft_hz / fs`` is approximated by a fraction
    ``up / down`` with ``down <= 10000`` and applied with ``scipy.signal.resample_poly``
    (its default Kaiser-windowed filter, cached per ratio), which removes the shaft
    orders above ``samples_per_rev / 2``. The filter's start-up transient (a few output
    samples at each end) is trimmed.

    Returns
    -------
    y : ndarray (channels, M)
        The resampled signals.
    per_rev : float
        Their exact number of samples per revolution, ``fs * up / down / shaft_hz``:
        within 5e-5 (relative) of ``samples_per_rev`` for any fs of 2 to 100 kHz and
        shaft speed of 5 to 60 Hz, typically 1e-7. Windows start at multiples of it,
        so the approximation does not accumulate from window to window.
    """
    ratio = Fraction(samples_per_rev * shaft_hz / fs).limit_denominator(_MAX_DENOMINATOR)
    if ratio <= 0:
        raise ValueError(f"resampling ratio {ratio} from fs = {fs} Hz and shaft {shaft_hz} Hz")
    up, down = ratio.numerator, ratio.denominator
    import scipy.signal

    y = scipy.signal.resample_poly(x, up, down, axis=-1, window=_lowpass(up, down))
    edge = int(math.ceil(10 * max(up, down) / down)) + 1  # half filter length, output samples
    y = y[..., edge : y.shape[-1] - edge] if y.shape[-1] > 2 * edge else y[..., :0]
    return y, fs * up / down / shaft_hz


class AngleInput:
    """Windows of a recordings table or of an array, their normalisation and the
    validation part of a fit: the input half of ``models.cnn`` estimators (a mixin;
    the parameters are the estimator's)."""

    _task = ""  # "classification" | "regression"
    # The estimator's hyperparameters this mixin reads (set by its __init__).
    channels: tuple[str, ...] | None
    revolutions: int
    samples_per_rev: int
    input: str
    averages: int
    normalization: str
    validation_fraction: float
    max_windows: int | None
    window_shape_: tuple[int, ...]

    @property
    def _window_length(self) -> int:
        return int(self.revolutions) * int(self.samples_per_rev)

    def _table_windows(
        self, table: pd.DataFrame, channels: list[str]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Windows (W, C, L) of whole revolutions and the row index (W,) of each."""
        missing = [c for c in channels if c not in table.columns]
        if missing:
            raise ValueError(
                f"recording table lacks channel column(s) {', '.join(missing)} "
                f"that the model uses ({', '.join(channels)})"
            )
        from features.tables import table_recordings

        L = self._window_length
        wins, rows = [], []
        for i in range(len(table)):
            # one row at a time: the table's one reader (fs, omega, cells), memory of one row
            (rec,), _, _ = table_recordings(table.iloc[i : i + 1], channels)
            name = rec.source
            if rec.shaft_hz is None:
                raise ValueError(f"{name}: omega must be a positive shaft speed [rad/s], got nan")
            for c in channels:
                check_signal(rec.channels[c], what=f"{name}, channel {c}")
            fs, shaft_hz = rec.fs, rec.shaft_hz
            sigs = [rec.channels[c] for c in channels]
            n = sigs[0].size
            if self.input == "average":
                avg = self._averaged_windows(np.stack(sigs), fs, shaft_hz, name)
                wins.extend(avg)
                rows.extend([i] * len(avg))
                continue
            y, per_rev = resample_revolutions(
                np.stack(sigs), fs, shaft_hz, int(self.samples_per_rev)
            )
            step = per_rev * int(self.revolutions)  # one window of whole revolutions
            k = int((y.shape[-1] - L) // step) + 1 if y.shape[-1] >= L else 0
            if k == 0:
                revs = n * shaft_hz / fs
                raise ValueError(
                    f"{name}: {revs:.2f} revolutions, fewer than a window "
                    f"of {self.revolutions} (plus the resampling edges)"
                )
            starts = np.round(np.arange(k) * step).astype(int)
            starts = starts[starts + L <= y.shape[-1]]
            if self.max_windows is not None and starts.size > self.max_windows:
                pick = np.linspace(0, starts.size - 1, int(self.max_windows)).round().astype(int)
                starts = starts[pick]
            wins.extend(y[:, s : s + L] for s in starts)
            rows.extend([i] * len(starts))
        return np.stack(wins).astype(np.float32), np.asarray(rows, dtype=np.int64)

    def _averaged_windows(
        self, x: np.ndarray, fs: float, shaft_hz: float, name: str
    ) -> list[np.ndarray]:
        """Exact synchronous averages of ``averages`` consecutive parts, on the angle grid."""
        from features import synchronous_fit
        from features.integrate import highest_order, synthesize_revolution

        S = int(self.samples_per_rev)
        K = min(S // 2 - 1, highest_order(fs, shaft_hz))
        if K < 1:
            raise ValueError(
                f"{name}: fs = {fs:g} Hz holds no shaft order below its Nyquist frequency"
            )
        parts = int(self.averages)
        n = x.shape[-1] // parts
        out = []
        for j in range(parts):
            try:
                fit = synchronous_fit(x[:, j * n : (j + 1) * n], fs, shaft_hz, K, min_revolutions=1)
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from None
            rev = synthesize_revolution(fit.coefficients, S)
            out.append(np.tile(rev, (1, int(self.revolutions))))
        return out

    def _windows(self, X: Any, *, fit: bool) -> tuple[np.ndarray, np.ndarray, int]:
        """Windows (W, C, L) float32, the recording index of each window, and the recordings."""
        if is_recording_table(X):
            if fit:
                from features.tables import channel_columns

                chans = list(self.channels) if self.channels is not None else channel_columns(X)
                if not chans or not all(is_channel_name(c) for c in chans):
                    raise ValueError(
                        f"channels must name channel columns like 'P1_x', got {self.channels!r}"
                    )
                self.channels_ = tuple(chans)
                self.input_kind_ = "table"
                self.window_shape_ = (len(chans), self._window_length)
            elif self.input_kind_ != "table":
                raise ValueError("this model was fitted on arrays; pass an array of windows")
            if len(X) == 0:
                raise ValueError("recording table has no rows (0 samples)")
            W, rows = self._table_windows(X, list(self.channels_))
            return W, rows, len(X)
        arr = np.asarray(X) if isinstance(X, np.ndarray) and X.ndim == 3 else None
        if arr is not None:  # (n, channels, samples)
            arr = check_array(arr, allow_nd=True, dtype=np.float64, ensure_min_samples=1)
            if fit:
                self.input_kind_ = "array"
                self.n_features_in_ = arr.shape[1]
                self.channels_ = tuple(f"ch{j}" for j in range(arr.shape[1]))
        else:
            if not fit and getattr(self, "input_kind_", None) == "table":
                arr = check_array(X, dtype=np.float64)[:, None, :]
            else:
                arr = validate_data(self, X, reset=fit, dtype=np.float64)[:, None, :]
                if fit:
                    self.input_kind_ = "array"
                    self.channels_ = ("ch0",)
        expected = self.window_shape_ if not fit else arr.shape[1:]
        if fit:
            self.window_shape_ = tuple(int(v) for v in arr.shape[1:])
        elif tuple(arr.shape[1:]) != tuple(expected):
            raise ValueError(
                f"X has windows of shape {tuple(arr.shape[1:])} (channels, "
                f"samples), but {type(self).__name__} is expecting {tuple(expected)}"
            )
        n = arr.shape[0]
        return arr.astype(np.float32), np.arange(n), n

    def _normalise(self, W: np.ndarray, *, fit: bool) -> np.ndarray:
        if self.normalization == "window":
            W = W - W.mean(axis=-1, keepdims=True)
            rms = np.sqrt(np.mean(W.astype(np.float64) ** 2, axis=-1, keepdims=True))
            W = (W / np.maximum(rms, np.finfo(np.float32).tiny)).astype(np.float32)
        if fit:
            mean = W.astype(np.float64).mean(axis=(0, 2))
            scale = W.astype(np.float64).std(axis=(0, 2))
            floor = max(float(scale.max()) * _SCALE_FLOOR, np.finfo(np.float32).tiny)
            self.channel_mean_ = mean.astype(np.float32)
            self.channel_scale_ = np.where(scale > floor, scale, 1.0).astype(np.float32)
        return (W - self.channel_mean_[None, :, None]) / self.channel_scale_[None, :, None]

    # ------------------------------------------------------------ training --
    def _validation_mask(
        self, X: Any, y_rec: np.ndarray, n: int, rng: np.random.Generator
    ) -> np.ndarray:
        """Boolean mask over recordings of the validation part (all False: no validation)."""
        mask = np.zeros(n, dtype=bool)
        frac = float(self.validation_fraction)
        if frac == 0 or n < 4:
            return mask
        if is_recording_table(X) and "unit_id" in X.columns:
            units = X["unit_id"].to_numpy()
            uniq = np.unique(units)
            if len(uniq) >= 2:
                k = min(max(1, int(round(frac * len(uniq)))), len(uniq) - 1)
                held = rng.permutation(uniq)[:k]
                return np.isin(units, held)
        k = min(max(1, int(round(frac * n))), n - 1)
        if self._task == "classification":  # stratified: about frac of each class
            for c in np.unique(y_rec):
                idx = np.flatnonzero(y_rec == c)
                m = int(round(frac * idx.size))
                if idx.size - m >= 1 and m >= 1:
                    mask[rng.permutation(idx)[:m]] = True
            if not mask.any():
                mask[rng.permutation(n)[:k]] = True
            return mask
        mask[rng.permutation(n)[:k]] = True
        return mask
