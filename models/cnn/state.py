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


def from_state(cls: type, state: dict, tensors: dict[str, torch.Tensor]) -> Any:
    """Rebuild an estimator of class ``cls`` from ``get_state`` output."""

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
