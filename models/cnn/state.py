"""A fitted CNN estimator as JSON-able state and tensors, and back (``models.save`` / ``load``).

The tensors (the network's weights and the per-channel normalisation) go to a
safetensors file, the rest (parameters, architecture, attributes) to JSON; nothing
is unpickled.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from sklearn.utils.validation import check_is_fitted

from .network import _Net


def get_state(est: Any) -> tuple[dict, dict[str, torch.Tensor]]:
    """JSON-able architecture and attributes, and the tensors of a fitted estimator."""
    check_is_fitted(est, "network_")
    params = est.get_params()
    params["filters"] = [int(f) for f in est.filters]
    if params["channels"] is not None:
        params["channels"] = [str(c) for c in params["channels"]]
    attrs: dict[str, Any] = {
        "input_kind_": est.input_kind_,
        "channels_": list(est.channels_),
        "window_shape_": list(est.window_shape_) if hasattr(est, "window_shape_") else None,
        "device_": est.device_,
        "n_epochs_": est.n_epochs_,
        "best_epoch_": est.best_epoch_,
        "history_": est.history_,
    }
    if hasattr(est, "n_features_in_"):
        attrs["n_features_in_"] = int(est.n_features_in_)
    if hasattr(est, "feature_names_in_"):
        attrs["feature_names_in_"] = [str(v) for v in est.feature_names_in_]
    attrs.update(est._target_state())
    tensors = {
        f"network.{k}": v.detach().cpu().contiguous() for k, v in est.network_.state_dict().items()
    }
    tensors["channel_mean_"] = torch.from_numpy(est.channel_mean_.copy())
    tensors["channel_scale_"] = torch.from_numpy(est.channel_scale_.copy())
    arch = {
        "n_channels": int(est.channel_mean_.size),
        "n_outputs": est._n_outputs(),
        "filters": params["filters"],
        "kernel_size": int(est.kernel_size),
        "dropout": float(est.dropout),
    }
    return {
        "class": type(est).__name__,
        "params": params,
        "architecture": arch,
        "attributes": attrs,
    }, tensors


#: Attributes ``get_state`` writes (besides the target's, ``_target_state``).
_ATTRIBUTES = (
    "input_kind_",
    "channels_",
    "window_shape_",
    "device_",
    "n_epochs_",
    "best_epoch_",
    "history_",
    "n_features_in_",
    "feature_names_in_",
)
_TARGET_ATTRIBUTES = ("classes_", "classes_dtype", "y_mean_", "y_scale_")
#: Bounds of a network ``get_state`` can describe: channels, outputs, filter widths [1].
_MAX_WIDTH, _MAX_LAYERS = 4096, 32


def _check_state(cls: type, state: Any) -> None:
    """``ValueError`` unless ``state`` is what ``get_state`` writes for ``cls``.

    The hyperparameters pass the estimator's own checks (``_check_params``: those of
    ``fit``), the architecture is that of the hyperparameters within bounds that keep
    the network buildable, and the attributes are the ones ``get_state`` writes.
    """
    parts = ("params", "architecture", "attributes")
    if not isinstance(state, dict) or not all(isinstance(state.get(k), dict) for k in parts):
        raise ValueError("the state must be an object with params, architecture, attributes")
    known = set(cls().get_params())
    unknown = sorted(set(state["params"]) - known)
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {', '.join(map(repr, unknown))}")
    a = state["architecture"]

    def count(name: str, top: int) -> int:
        v = a.get(name)
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= top:
            raise ValueError(f"architecture {name} must be an integer in [1, {top}], got {v!r}")
        return v

    count("n_channels", _MAX_WIDTH)
    count("n_outputs", _MAX_WIDTH)
    count("kernel_size", _MAX_WIDTH)
    filters = a.get("filters")
    if (
        not isinstance(filters, list)
        or not 1 <= len(filters) <= _MAX_LAYERS
        or not all(
            isinstance(f, int) and not isinstance(f, bool) and 1 <= f <= _MAX_WIDTH for f in filters
        )
    ):
        raise ValueError(f"architecture filters {filters!r} are not 1-{_MAX_LAYERS} widths")
    for name in ("filters", "kernel_size", "dropout"):
        if name in state["params"] and state["params"][name] != a.get(name):
            raise ValueError(f"architecture {name} differs from the hyperparameter {name}")
    extra = sorted(set(state["attributes"]) - set(_ATTRIBUTES) - set(_TARGET_ATTRIBUTES))
    if extra:
        raise ValueError(f"unknown attribute(s) {', '.join(map(repr, extra))}")
    dtype = state["attributes"].get("classes_dtype")
    if dtype is not None:
        try:
            ok = np.dtype(dtype).kind in "biufUO" and np.dtype(dtype).itemsize <= 1024
        except TypeError:
            ok = False
        if not ok:
            raise ValueError(f"classes_dtype {dtype!r} is not a dtype of labels")


def from_state(cls: type, state: dict, tensors: dict[str, torch.Tensor]) -> Any:
    """Rebuild an estimator of class ``cls`` from ``get_state`` output (checked first)."""
    _check_state(cls, state)
    params = dict(state["params"])
    params["filters"] = tuple(params["filters"])
    if params.get("channels") is not None:
        params["channels"] = tuple(params["channels"])
    est = cls(**params)
    est._check_params()  # the hyperparameters' rules at fit (num_threads bounded, ...)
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
