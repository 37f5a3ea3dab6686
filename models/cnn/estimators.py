"""The CNN estimators: scikit-learn's API over the angle-domain input and the network.

Training: Adam on cross-entropy (classifier) or squared error of the standardised
target (regressor), early stopping on the validation loss of held-out units (or
recordings), the weights of the best epoch kept; seeded and deterministic on the CPU.
Torch is imported only when a network is fitted, run, saved or rebuilt.
"""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING, Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, RegressorMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_array, check_is_fitted, column_or_1d

from .windows import AngleInput

if TYPE_CHECKING:
    import torch


#: Most torch threads an estimator may ask for (``num_threads``) [1].
MAX_NUM_THREADS = 256


class _CNNBase(AngleInput, BaseEstimator):
    """Shared parameters, fitting, inference and state of the CNN estimators."""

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
        if self.num_threads is not None:
            positive_int("num_threads")
            if self.num_threads > MAX_NUM_THREADS:  # libgomp aborts the process at 100000
                raise ValueError(
                    f"num_threads must be at most {MAX_NUM_THREADS}, got {self.num_threads!r}"
                )

    def _torch_device(self) -> torch.device:
        from .network import device

        return device(self.device)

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
        from .network import _Net, _torch_context, train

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
            self.history_, self.best_epoch_ = train(
                net,
                W,
                y_rec[rows],
                val_rec[rows],
                dev,
                rng,
                self._loss,
                learning_rate=self.learning_rate,
                weight_decay=self.weight_decay,
                batch_size=self.batch_size,
                max_epochs=self.max_epochs,
                patience=self.patience,
                verbose=self.verbose,
            )
        self.n_epochs_ = len(self.history_)
        self.network_ = net.cpu().eval()
        return self

    # ---------------------------------------------------------- inference --
    def _window_outputs(self, X: Any, what: str = "output") -> tuple[np.ndarray, np.ndarray, int]:
        from .network import outputs

        check_is_fitted(self, "network_")
        W, rows, n = self._windows(X, fit=False)
        W = self._normalise(W, fit=False).astype(np.float64)
        return outputs(self.network_, W, what, self.num_threads), rows, n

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
        from .state import get_state

        return get_state(self)

    @classmethod
    def _from_state(cls, state: dict, tensors: dict[str, torch.Tensor]) -> _CNNBase:
        """Rebuild an estimator from ``_get_state`` output (for ``models.load``)."""
        from .state import from_state

        return from_state(cls, state, tensors)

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
    """1-D CNN wear classifier on raw multichannel acceleration (see ``models.cnn``).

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

    __module__ = "models.cnn"  # its name in model files (models.persist.TORCH_CLASSES)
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
        from .network import cross_entropy

        return cross_entropy(out, target)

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

    __module__ = "models.cnn"  # its name in model files (models.persist.TORCH_CLASSES)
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
        from .network import mse

        return mse(out, target)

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
