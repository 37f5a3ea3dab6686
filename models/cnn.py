"""A 1-D convolutional network on the angle-domain synchronous average, as scikit-learn estimators.

``CNNClassifier`` and ``CNNRegressor`` take the generator's table (one row per
recording: channel columns holding acceleration [m/s^2], ``fs`` [Hz] and
``omega`` [rad/s]) or arrays of ready windows, and follow the scikit-learn API
(``fit``, ``predict``, ``predict_proba``, ``score``, ``classes_``).

Input
-----
*Table* (``input="average"``, the default). Each recording (its ``fs`` [Hz] and
``omega`` [rad/s]) becomes ``averages`` windows: the exact synchronous average
(``features.synchronous_fit``) of each of ``averages`` consecutive parts of it,
sampled at ``samples_per_rev`` angles per revolution (orders below
``samples_per_rev / 2``: with the default 256, the piston orders 7 ... 126), repeated
``revolutions`` times. Noise that is not shaft-synchronous is averaged away before the
network sees anything, and a window of 7 x 256 numbers trains in seconds.
``input="resampled"``: each recording is resampled (``scipy.signal.resample_poly``) to
``samples_per_rev`` samples per revolution (to within 5e-5, see
``resample_revolutions``) and cut into windows of ``revolutions`` whole revolutions.
Either way the network sees the same angle grid whatever the sampling rate or the
speed.

*Array* ``(n, channels, samples)`` or ``(n, samples)`` (one channel): each row is
taken as one window already sampled on a fixed angle grid and used as it is.
This is also what ``sklearn.utils.estimator_checks`` feeds.

Network
-------
Convolutions with circular padding (a window spans whole revolutions, so the
signal is periodic over it) with ReLU and max pooling between them; the last
convolution is linear and each of its output channels is pooled over the angle
to its mean and to the logarithm of its mean square (a learned band energy: wear
changes the piston-order amplitudes by a few percent, which the logarithm turns
into additive shifts, the form that generalised across pump units in tests);
then a linear head. The whole map is invariant to a circular shift of the window,
i.e. to the angle at which a recording started.
There are no batch-statistics layers: a prediction never depends on the other
rows of a batch. Per-channel normalisation (``normalization="channel"``: mean and
standard deviation of each channel over the training windows, learned in ``fit``
and stored) keeps the absolute level of each channel, which carries the wear
signature; ``normalization="window"`` divides each window by its own RMS per
channel first (the scale-free variant, for casings whose absolute level is
unknown). A recording's prediction averages the window probabilities
(classifier) or the window outputs (regressor).

Training
--------
Adam on cross-entropy (classifier) or squared error of the standardised target
(regressor), mini-batches of windows, early stopping on the validation loss of a
held-out part of the recordings: whole units when the table has a ``unit_id``
column with at least two units (windows of one recording, and recordings of one
unit, never straddle the split), else a random (stratified for classifiers) part
of the recordings. The weights of the best validation epoch are kept. Fitting is
seeded by ``random_state`` and runs with ``torch.use_deterministic_algorithms``
without touching torch's global random state, so on the CPU two fits with the
same data and seed give bit-identical networks. ``device="auto"`` uses CUDA when
present.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import math
import numbers
from collections.abc import Iterator
from fractions import Fraction
from typing import Any

import numpy as np
import pandas as pd
import scipy.signal
import torch
from sklearn.base import BaseEstimator, ClassifierMixin, RegressorMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_array, check_is_fitted, column_or_1d, validate_data
from torch import nn
from torch.nn import functional as F

from simulate.schema import is_channel_name

#: Largest denominator of the rational resampling ratio (see ``resample_revolutions``).
_MAX_DENOMINATOR = 10000
#: Floor of a per-channel scale, relative to the largest channel scale [1].
_SCALE_FLOOR = 1e-12
#: Added to the mean square before its logarithm (inputs are normalised to unit scale) [1].
_LOG_FLOOR = 1e-4


def is_recording_table(X: Any) -> bool:
    """True when ``X`` is a recording table: a DataFrame with ``fs``, ``omega`` and channels."""
    return (
        isinstance(X, pd.DataFrame)
        and "fs" in X.columns
        and "omega" in X.columns
        and any(is_channel_name(c) for c in X.columns)
    )


def table_channels(table: pd.DataFrame) -> list[str]:
    """The channel columns (``<point>_<axis>``) of a recording table, in table order."""
    return [str(c) for c in table.columns if is_channel_name(c)]


@functools.lru_cache(maxsize=32)
def _lowpass(up: int, down: int) -> np.ndarray:
    """The anti-alias filter that ``scipy.signal.resample_poly`` designs, cached per ratio."""
    m = max(up, down)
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
    y = scipy.signal.resample_poly(x, up, down, axis=-1, window=_lowpass(up, down))
    edge = int(math.ceil(10 * max(up, down) / down)) + 1  # half filter length, output samples
    y = y[..., edge : y.shape[-1] - edge] if y.shape[-1] > 2 * edge else y[..., :0]
    return y, fs * up / down / shaft_hz


class _CircularConv(nn.Module):
    """``Conv1d`` with circular padding that works for any length (even shorter than the kernel)."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int) -> None:
        super().__init__()
        self.pad = kernel_size // 2
        self.conv = nn.Conv1d(c_in, c_out, kernel_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        L = x.shape[-1]
        idx = torch.arange(-self.pad, L + self.pad, device=x.device) % L
        return self.conv(x[..., idx])


class _Net(nn.Module):
    """Circular convolutions (ReLU and max pooling between them, the last one linear), then
    global pooling of each channel to its mean and its log mean square, and a linear head."""

    def __init__(
        self,
        n_channels: int,
        n_outputs: int,
        filters: tuple[int, ...],
        kernel_size: int,
        dropout: float,
    ) -> None:
        super().__init__()
        widths = (n_channels, *filters)
        self.convs = nn.ModuleList(
            _CircularConv(a, b, kernel_size) for a, b in zip(widths[:-1], widths[1:], strict=True)
        )
        self.dropout = nn.Dropout(dropout)
        self.head = nn.Linear(2 * widths[-1], n_outputs)

    def embed(self, x: torch.Tensor) -> torch.Tensor:
        last = len(self.convs) - 1
        for i, conv in enumerate(self.convs):
            x = conv(x)
            if i < last:
                x = F.relu(x)
                if x.shape[-1] >= 2:
                    x = F.max_pool1d(x, 2)
        energy = torch.log(x.pow(2).mean(dim=-1) + _LOG_FLOOR)
        return torch.cat([x.mean(dim=-1), energy], dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.dropout(self.embed(x)))


@contextlib.contextmanager
def _threads(num_threads: int | None) -> Iterator[None]:
    """Torch CPU threads set to ``num_threads`` (None: unchanged) and restored afterwards."""
    before = torch.get_num_threads()
    try:
        if num_threads is not None:
            torch.set_num_threads(int(num_threads))
        yield
    finally:
        torch.set_num_threads(before)


@contextlib.contextmanager
def _torch_context(device: torch.device, seed: int, num_threads: int | None) -> Iterator[None]:
    """Seeded, deterministic torch state for the duration of a fit; restored afterwards."""
    det = torch.are_deterministic_algorithms_enabled()
    det_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    cudnn = (torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark)
    cuda_devices = [device.index or 0] if device.type == "cuda" else []
    try:
        # On CUDA some kernels have no deterministic variant: warn instead of failing.
        torch.use_deterministic_algorithms(True, warn_only=device.type == "cuda")
        torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = True, False
        with _threads(num_threads), torch.random.fork_rng(devices=cuda_devices):
            torch.manual_seed(seed)
            yield
    finally:
        torch.use_deterministic_algorithms(det, warn_only=det_warn)
        torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = cudnn


class _CNNBase(BaseEstimator):
    """Shared input handling, training loop and state of the CNN estimators."""

    _task = ""  # "classification" | "regression"

    def __init__(
        self,
        *,
        channels: tuple[str, ...] | None = None,
        revolutions: int = 1,
        samples_per_rev: int = 256,
        input: str = "average",
        averages: int = 1,
        normalization: str = "channel",
        filters: tuple[int, ...] = (16, 32, 64),
        kernel_size: int = 7,
        dropout: float = 0.1,
        max_epochs: int = 60,
        batch_size: int = 64,
        learning_rate: float = 3e-3,
        weight_decay: float = 1e-4,
        validation_fraction: float = 0.2,
        patience: int = 8,
        max_windows: int | None = None,
        random_state: int = 0,
        device: str = "auto",
        num_threads: int | None = None,
        verbose: bool = False,
    ) -> None:
        self.channels = channels
        self.revolutions = revolutions
        self.samples_per_rev = samples_per_rev
        self.input = input
        self.averages = averages
        self.normalization = normalization
        self.filters = filters
        self.kernel_size = kernel_size
        self.dropout = dropout
        self.max_epochs = max_epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.weight_decay = weight_decay
        self.validation_fraction = validation_fraction
        self.patience = patience
        self.max_windows = max_windows
        self.random_state = random_state
        self.device = device
        self.num_threads = num_threads
        self.verbose = verbose

    # ------------------------------------------------------------- checks --
    def _check_params(self) -> None:
        def positive_int(name: str) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")

        for name in (
            "revolutions",
            "samples_per_rev",
            "kernel_size",
            "max_epochs",
            "batch_size",
            "patience",
            "averages",
        ):
            positive_int(name)
        if self.input not in ("average", "resampled"):
            raise ValueError(f"input must be 'average' or 'resampled', got {self.input!r}")
        if self.kernel_size % 2 == 0:
            raise ValueError(f"kernel_size must be odd, got {self.kernel_size}")
        if self.max_windows is not None:
            positive_int("max_windows")
        if self.normalization not in ("channel", "window"):
            raise ValueError(
                f"normalization must be 'channel' or 'window', got {self.normalization!r}"
            )
        f = tuple(self.filters) if isinstance(self.filters, list | tuple) else ()
        if not f or any(
            isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1 for v in f
        ):
            raise ValueError(
                f"filters must be a non-empty tuple of positive ints, got {self.filters!r}"
            )
        if not 0.0 <= float(self.dropout) < 1.0:
            raise ValueError(f"dropout must lie in [0, 1), got {self.dropout!r}")
        if not 0.0 <= float(self.validation_fraction) < 1.0:
            raise ValueError(
                f"validation_fraction must lie in [0, 1), got {self.validation_fraction!r}"
            )
        for name in ("learning_rate", "weight_decay"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0) or (name == "learning_rate" and v == 0):
                raise ValueError(f"{name} must be a positive number, got {getattr(self, name)!r}")
        if self.device not in ("auto", "cpu", "cuda") and not str(self.device).startswith("cuda:"):
            raise ValueError(f"device must be 'auto', 'cpu' or 'cuda[:k]', got {self.device!r}")

    def _torch_device(self) -> torch.device:
        if self.device == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        dev = torch.device(self.device)
        if dev.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device {self.device!r} requested but CUDA is not available")
        return dev

    # -------------------------------------------------------------- input --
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
        L = self._window_length
        names = (
            table["recording_id"].astype(str).to_numpy()
            if "recording_id" in table.columns
            else np.array([f"row {i}" for i in range(len(table))])
        )
        fs_all = pd.to_numeric(table["fs"], errors="coerce").to_numpy(float)
        om_all = pd.to_numeric(table["omega"], errors="coerce").to_numpy(float)
        wins, rows = [], []
        for i in range(len(table)):
            fs, omega, name = fs_all[i], om_all[i], names[i]
            if not (math.isfinite(fs) and fs > 0):
                raise ValueError(f"recording {name}: fs must be a positive rate [Hz], got {fs!r}")
            if not (math.isfinite(omega) and omega > 0):
                raise ValueError(
                    f"recording {name}: omega must be a positive shaft speed [rad/s], got {omega!r}"
                )
            sigs = []
            for c in channels:
                cell = table[c].iloc[i]
                x = np.asarray(cell if cell is not None else [], dtype=float).ravel()
                if x.size == 0 or not np.all(np.isfinite(x)):
                    raise ValueError(f"recording {name}, channel {c}: empty or non-finite samples")
                sigs.append(x)
            n = min(s.size for s in sigs)
            if any(s.size != n for s in sigs):
                raise ValueError(f"recording {name}: channels have different lengths")
            if self.input == "average":
                avg = self._averaged_windows(np.stack(sigs), fs, omega / (2 * math.pi), name)
                wins.extend(avg)
                rows.extend([i] * len(avg))
                continue
            y, per_rev = resample_revolutions(
                np.stack(sigs), fs, omega / (2 * math.pi), int(self.samples_per_rev)
            )
            step = per_rev * int(self.revolutions)  # one window of whole revolutions
            k = int((y.shape[-1] - L) // step) + 1 if y.shape[-1] >= L else 0
            if k == 0:
                revs = n * omega / (2 * math.pi * fs)
                raise ValueError(
                    f"recording {name}: {revs:.2f} revolutions, fewer than a window "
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
        from features import synchronous_fit, synthesize_revolution
        from features.integrate import highest_order

        S = int(self.samples_per_rev)
        K = min(S // 2 - 1, highest_order(fs, shaft_hz))
        if K < 1:
            raise ValueError(
                f"recording {name}: fs = {fs:g} Hz holds no shaft order below its Nyquist frequency"
            )
        parts = int(self.averages)
        n = x.shape[-1] // parts
        out = []
        for j in range(parts):
            try:
                fit = synchronous_fit(x[:, j * n : (j + 1) * n], fs, shaft_hz, K, min_revolutions=1)
            except ValueError as exc:
                raise ValueError(f"recording {name}: {exc}") from None
            rev = synthesize_revolution(fit.coefficients, S)
            out.append(np.tile(rev, (1, int(self.revolutions))))
        return out

    def _windows(self, X: Any, *, fit: bool) -> tuple[np.ndarray, np.ndarray, int]:
        """Windows (W, C, L) float32, the recording index of each window, and the recordings."""
        if is_recording_table(X):
            if fit:
                chans = list(self.channels) if self.channels is not None else table_channels(X)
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

    def _fit(self, X: Any, y: Any) -> _CNNBase:
        self._check_params()
        if y is None:
            raise ValueError(
                f"{type(self).__name__} requires y to be passed, but the target y is None"
            )
        W, rows, n = self._windows(X, fit=True)
        y_rec = self._encode_y(y, n)
        rng = np.random.default_rng(self.random_state)
        val_rec = self._validation_mask(X, y_rec, n, rng)
        W = self._normalise(W, fit=True)
        dev = self._torch_device()
        self.device_ = str(dev)
        seed = int(np.random.default_rng(self.random_state).integers(2**31 - 1))
        with _torch_context(dev, seed, self.num_threads):
            net = _Net(
                W.shape[1],
                self._n_outputs(),
                tuple(int(f) for f in self.filters),
                int(self.kernel_size),
                float(self.dropout),
            ).to(dev)
            self._train(net, W, y_rec[rows], val_rec[rows], dev, rng)
        self.network_ = net.cpu().eval()
        return self

    def _train(
        self,
        net: _Net,
        W: np.ndarray,
        y_win: np.ndarray,
        val_win: np.ndarray,
        dev: torch.device,
        rng: np.random.Generator,
    ) -> None:
        Xt = torch.from_numpy(np.ascontiguousarray(W[~val_win])).to(dev)
        yt = torch.from_numpy(y_win[~val_win]).to(dev)
        has_val = bool(val_win.any())
        Xv = torch.from_numpy(np.ascontiguousarray(W[val_win])).to(dev) if has_val else None
        yv = torch.from_numpy(y_win[val_win]).to(dev) if has_val else None
        opt = torch.optim.Adam(
            net.parameters(), lr=float(self.learning_rate), weight_decay=float(self.weight_decay)
        )
        best, best_state, best_epoch, wait = math.inf, None, 0, 0
        self.history_ = []
        bs = int(self.batch_size)
        for epoch in range(1, int(self.max_epochs) + 1):
            net.train()
            order = torch.from_numpy(rng.permutation(len(Xt))).to(dev)
            total = 0.0
            for s in range(0, len(Xt), bs):
                idx = order[s : s + bs]
                opt.zero_grad()
                loss = self._loss(net(Xt[idx]), yt[idx])
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(idx)
            record = {"epoch": epoch, "train_loss": total / len(Xt)}
            if has_val:
                net.eval()
                with torch.no_grad():
                    val = float(
                        sum(
                            self._loss(net(Xv[s : s + bs]), yv[s : s + bs]) * len(yv[s : s + bs])
                            for s in range(0, len(Xv), bs)
                        )
                        / len(Xv)
                    )
                record["val_loss"] = val
                if val < best - 1e-7:
                    best, best_epoch, wait = val, epoch, 0
                    best_state = copy.deepcopy(net.state_dict())
                else:
                    wait += 1
            self.history_.append(record)
            if self.verbose:
                print(
                    f"epoch {epoch}: "
                    + ", ".join(f"{k} {v:.4g}" for k, v in record.items() if k != "epoch")
                )
            if has_val and wait >= int(self.patience):
                break
        if best_state is not None:
            net.load_state_dict(best_state)
        self.n_epochs_ = len(self.history_)
        self.best_epoch_ = best_epoch if has_val else self.n_epochs_

    # ---------------------------------------------------------- inference --
    def _window_outputs(self, X: Any, what: str = "output") -> tuple[np.ndarray, np.ndarray, int]:
        check_is_fitted(self, "network_")
        W, rows, n = self._windows(X, fit=False)
        W = self._normalise(W, fit=False).astype(np.float64)
        # Inference in float64 on a copy: a row's output then does not depend (beyond
        # rounding at 1e-16) on which other rows share its batch.
        net = copy.deepcopy(self.network_).double().eval()
        outs = []
        with torch.no_grad(), _threads(self.num_threads):
            for s in range(0, len(W), 256):
                xb = torch.from_numpy(np.ascontiguousarray(W[s : s + 256]))
                outs.append((net.embed(xb) if what == "embed" else net(xb)).numpy())
        return np.concatenate(outs), rows, n

    @staticmethod
    def _per_recording(values: np.ndarray, rows: np.ndarray, n: int) -> np.ndarray:
        sums = np.zeros((n, values.shape[1]))
        np.add.at(sums, rows, values)
        return sums / np.bincount(rows, minlength=n)[:, None]

    def embed(self, X: Any) -> np.ndarray:
        """Pooled features (n, 2 * filters[-1]) (means, log mean squares), averaged over windows.

        Used by ``models.ood`` as the representation in which novelty is measured.
        """
        E, rows, n = self._window_outputs(X, "embed")
        return self._per_recording(E, rows, n)

    def n_windows(self, X: Any) -> np.ndarray:
        """Number of windows of each recording of ``X`` (n,)."""
        check_is_fitted(self, "network_")
        _, rows, n = self._windows(X, fit=False)
        return np.bincount(rows, minlength=n)

    # ------------------------------------------------------- persistence --
    def _get_state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        """JSON-able architecture and attributes, and the tensors (for ``models.save``)."""
        check_is_fitted(self, "network_")
        params = self.get_params()
        params["filters"] = [int(f) for f in self.filters]
        if params["channels"] is not None:
            params["channels"] = [str(c) for c in params["channels"]]
        attrs: dict[str, Any] = {
            "input_kind_": self.input_kind_,
            "channels_": list(self.channels_),
            "window_shape_": list(self.window_shape_) if hasattr(self, "window_shape_") else None,
            "device_": self.device_,
            "n_epochs_": self.n_epochs_,
            "best_epoch_": self.best_epoch_,
            "history_": self.history_,
        }
        if hasattr(self, "n_features_in_"):
            attrs["n_features_in_"] = int(self.n_features_in_)
        if hasattr(self, "feature_names_in_"):
            attrs["feature_names_in_"] = [str(v) for v in self.feature_names_in_]
        attrs.update(self._target_state())
        tensors = {
            f"network.{k}": v.detach().cpu().contiguous()
            for k, v in self.network_.state_dict().items()
        }
        tensors["channel_mean_"] = torch.from_numpy(self.channel_mean_.copy())
        tensors["channel_scale_"] = torch.from_numpy(self.channel_scale_.copy())
        arch = {
            "n_channels": int(self.channel_mean_.size),
            "n_outputs": self._n_outputs(),
            "filters": params["filters"],
            "kernel_size": int(self.kernel_size),
            "dropout": float(self.dropout),
        }
        return {
            "class": type(self).__name__,
            "params": params,
            "architecture": arch,
            "attributes": attrs,
        }, tensors

    @classmethod
    def _from_state(cls, state: dict, tensors: dict[str, torch.Tensor]) -> _CNNBase:
        """Rebuild an estimator from ``_get_state`` output (for ``models.load``)."""
        params = dict(state["params"])
        params["filters"] = tuple(params["filters"])
        if params.get("channels") is not None:
            params["channels"] = tuple(params["channels"])
        est = cls(**params)
        attrs = dict(state["attributes"])
        est.input_kind_ = attrs.pop("input_kind_")
        est.channels_ = tuple(attrs.pop("channels_"))
        shape = attrs.pop("window_shape_")
        if shape is not None:
            est.window_shape_ = tuple(shape)
        if "feature_names_in_" in attrs:
            est.feature_names_in_ = np.asarray(attrs.pop("feature_names_in_"), dtype=object)
        est._set_target_state(attrs)
        for k, v in attrs.items():
            setattr(est, k, v)
        a = state["architecture"]
        net = _Net(
            int(a["n_channels"]),
            int(a["n_outputs"]),
            tuple(a["filters"]),
            int(a["kernel_size"]),
            float(a["dropout"]),
        )
        sd = {k[len("network.") :]: v for k, v in tensors.items() if k.startswith("network.")}
        net.load_state_dict(sd, strict=True)
        est.network_ = net.eval()
        est.channel_mean_ = tensors["channel_mean_"].numpy().copy()
        est.channel_scale_ = tensors["channel_scale_"].numpy().copy()
        return est

    @staticmethod
    def _adjust_tags(tags: Any) -> Any:
        tags.input_tags.three_d_array = True
        # The network is invariant to circular shifts of a window (the start angle of a
        # recording), so on the generic feature matrices of scikit-learn's checks, where the
        # target hangs on one column position, it cannot reach their score thresholds.
        for sub in (tags.classifier_tags, tags.regressor_tags):
            if sub is not None:
                sub.poor_score = True
        return tags


class CNNClassifier(ClassifierMixin, _CNNBase):
    """1-D CNN wear classifier on raw multichannel acceleration (see the module docstring).

    Parameters
    ----------
    channels : tuple of str or None
        Channel columns to use (``("P1_x", "P7_z")``); None: every channel column
        of the training table, in table order.
    revolutions : int
        Shaft revolutions per window [1].
    samples_per_rev : int
        Samples per revolution [1]; orders below half of it survive.
    input : {"average", "resampled"}
        Windows of a recordings table: synchronous averages (default) or resampled raw
        signal (see the module docstring).
    averages : int
        ``input="average"``: synchronous averages per recording (consecutive parts).
    normalization : {"channel", "window"}
        ``"channel"``: per-channel mean and standard deviation learned in ``fit``;
        ``"window"``: each window divided by its own per-channel RMS first (scale-free).
    filters : tuple of int
        Output channels of each convolution layer.
    kernel_size : int
        Odd kernel length [samples].
    dropout : float
        Dropout before the linear head [1].
    max_epochs, batch_size, learning_rate, weight_decay : int, int, float, float
        Adam training: epochs at most, windows per mini-batch, step size, L2 decay.
    validation_fraction : float
        Fraction of units (or of recordings, without ``unit_id``) held out for
        early stopping; 0 disables it (trains ``max_epochs``).
    patience : int
        Epochs without a better validation loss before stopping.
    max_windows : int or None
        At most this many windows per recording (evenly spread); None: all.
    random_state : int
        Seed of initialisation, shuffling, dropout and the validation split.
    device : {"auto", "cpu", "cuda", "cuda:k"}
        Where to train; ``"auto"`` uses CUDA when available. Prediction runs on the CPU.
    num_threads : int or None
        Torch CPU threads during ``fit`` and prediction (restored afterwards); None:
        unchanged. 1 is best for these small networks on a busy machine.
    verbose : bool
        Print the losses of each epoch.

    Attributes
    ----------
    classes_ : ndarray
        Class labels, sorted.
    channels_ : tuple of str
        Channels used, in the order of the network's input.
    channel_mean_, channel_scale_ : ndarray (channels,)
        Per-channel normalisation learned in ``fit`` [m/s^2, or 1 with ``"window"``].
    network_ : torch.nn.Module
        The trained network (on the CPU).
    history_ : list of dict
        ``epoch``, ``train_loss`` and ``val_loss`` of each epoch.
    n_epochs_, best_epoch_ : int
        Epochs run, and the epoch whose weights were kept.
    """

    _task = "classification"

    def _encode_y(self, y: Any, n: int) -> np.ndarray:
        y = column_or_1d(np.asarray(y) if not hasattr(y, "to_numpy") else y.to_numpy(), warn=True)
        if len(y) != n:
            raise ValueError(f"y has {len(y)} labels for {n} recordings")
        check_classification_targets(y)
        self.classes_, enc = np.unique(y, return_inverse=True)
        if len(self.classes_) < 2:
            raise ValueError(f"got 1 class ({self.classes_[0]!r}); a classifier needs at least 2")
        return enc.astype(np.int64)

    def _n_outputs(self) -> int:
        return len(self.classes_)

    @staticmethod
    def _loss(out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return F.cross_entropy(out, target)

    def _target_state(self) -> dict:
        return {"classes_": self.classes_.tolist(), "classes_dtype": self.classes_.dtype.str}

    def _set_target_state(self, attrs: dict) -> None:
        dtype = attrs.pop("classes_dtype")
        self.classes_ = np.asarray(attrs.pop("classes_"), dtype=np.dtype(dtype))

    def __sklearn_tags__(self) -> Any:
        return self._adjust_tags(super().__sklearn_tags__())

    def fit(self, X: Any, y: Any) -> CNNClassifier:
        """Train on recordings ``X`` (table or windows) with labels ``y`` (one per recording)."""
        return self._fit(X, y)

    def predict_proba(self, X: Any) -> np.ndarray:
        """Class probabilities (n, n_classes): softmax averaged over each recording's windows."""
        logits, rows, n = self._window_outputs(X)
        z = logits - logits.max(axis=1, keepdims=True)
        p = np.exp(z)
        p /= p.sum(axis=1, keepdims=True)
        return self._per_recording(p, rows, n)

    def predict(self, X: Any) -> np.ndarray:
        """Most probable class of each recording (n,)."""
        proba = self.predict_proba(X)
        return self.classes_[np.argmax(proba, axis=1)]


class CNNRegressor(RegressorMixin, _CNNBase):
    """1-D CNN regressor on raw multichannel acceleration (see ``CNNClassifier``).

    The target is standardised internally (``y_mean_``, ``y_scale_``). For the wear
    severity, fit on ``log(wear_factor)``: ``models.make_regressor`` documents
    that its regressors predict the natural logarithm of the factor.

    Attributes
    ----------
    y_mean_, y_scale_ : float
        Mean and standard deviation of the training target.
    (and the attributes of ``CNNClassifier`` except ``classes_``)
    """

    _task = "regression"

    def _encode_y(self, y: Any, n: int) -> np.ndarray:
        y = column_or_1d(np.asarray(y) if not hasattr(y, "to_numpy") else y.to_numpy(), warn=True)
        y = check_array(y, ensure_2d=False, dtype=np.float64)
        if len(y) != n:
            raise ValueError(f"y has {len(y)} targets for {n} recordings")
        self.y_mean_ = float(np.mean(y))
        sd = float(np.std(y))
        self.y_scale_ = sd if sd > 0 else 1.0
        return ((y - self.y_mean_) / self.y_scale_).astype(np.float32)[:, None]

    def _n_outputs(self) -> int:
        return 1

    @staticmethod
    def _loss(out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return F.mse_loss(out, target)

    def _target_state(self) -> dict:
        return {"y_mean_": self.y_mean_, "y_scale_": self.y_scale_}

    def _set_target_state(self, attrs: dict) -> None:
        self.y_mean_ = float(attrs.pop("y_mean_"))
        self.y_scale_ = float(attrs.pop("y_scale_"))

    def __sklearn_tags__(self) -> Any:
        return self._adjust_tags(super().__sklearn_tags__())

    def fit(self, X: Any, y: Any) -> CNNRegressor:
        """Train on recordings ``X`` (table or windows) with targets ``y`` (one per recording)."""
        return self._fit(X, y)

    def predict(self, X: Any) -> np.ndarray:
        """Target of each recording (n,): the network output averaged over its windows."""
        out, rows, n = self._window_outputs(X)
        return self._per_recording(out, rows, n)[:, 0] * self.y_scale_ + self.y_mean_
