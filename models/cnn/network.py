"""The CNN itself (torch): circular convolutions, pooling to band energies, the training loop.

Convolutions with circular padding (a window spans whole revolutions, so the signal is
periodic over it), ReLU and max pooling between them; the last convolution is linear and
each output channel is pooled to its mean and the logarithm of its mean square; then a
linear head. Imported only when a network is built, trained, loaded or run.
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Callable, Iterator

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

#: Added to the mean square before its logarithm (inputs are normalised to unit scale) [1].
_LOG_FLOOR = 1e-4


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


def train(
    net: _Net,
    W: np.ndarray,
    y_win: np.ndarray,
    val_win: np.ndarray,
    dev: torch.device,
    rng: np.random.Generator,
    loss_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    *,
    learning_rate: float,
    weight_decay: float,
    batch_size: int,
    max_epochs: int,
    patience: int,
    verbose: bool = False,
) -> tuple[list[dict], int]:
    """Adam on mini-batches of windows ``W`` with early stopping on the validation windows.

    ``val_win`` marks the validation windows (none: ``max_epochs`` epochs). The weights
    of the best validation epoch are loaded into ``net``. Returns the losses of each
    epoch (``epoch``, ``train_loss``, ``val_loss``) and the epoch whose weights were kept.
    """
    Xt = torch.from_numpy(np.ascontiguousarray(W[~val_win])).to(dev)
    yt = torch.from_numpy(y_win[~val_win]).to(dev)
    has_val = bool(val_win.any())
    Xv = torch.from_numpy(np.ascontiguousarray(W[val_win])).to(dev) if has_val else None
    yv = torch.from_numpy(y_win[val_win]).to(dev) if has_val else None
    opt = torch.optim.Adam(
        net.parameters(), lr=float(learning_rate), weight_decay=float(weight_decay)
    )
    best, best_state, best_epoch, wait = math.inf, None, 0, 0
    history: list[dict] = []
    bs = int(batch_size)
    for epoch in range(1, int(max_epochs) + 1):
        net.train()
        order = torch.from_numpy(rng.permutation(len(Xt))).to(dev)
        total = 0.0
        for s in range(0, len(Xt), bs):
            idx = order[s : s + bs]
            opt.zero_grad()
            loss = loss_fn(net(Xt[idx]), yt[idx])
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        record = {"epoch": epoch, "train_loss": total / len(Xt)}
        if Xv is not None and yv is not None:
            net.eval()
            with torch.no_grad():
                val = float(
                    sum(
                        loss_fn(net(Xv[s : s + bs]), yv[s : s + bs]) * len(yv[s : s + bs])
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
        history.append(record)
        if verbose:
            print(
                f"epoch {epoch}: "
                + ", ".join(f"{k} {v:.4g}" for k, v in record.items() if k != "epoch")
            )
        if has_val and wait >= int(patience):
            break
    if best_state is not None:
        net.load_state_dict(best_state)
    return history, best_epoch if has_val else len(history)


def outputs(net: _Net, W: np.ndarray, what: str, num_threads: int | None) -> np.ndarray:
    """The network's outputs (``what="output"``) or pooled features (``"embed"``) of windows.

    Inference in float64 on a copy: a row's output then does not depend (beyond
    rounding at 1e-16) on which other rows share its batch.
    """
    net = copy.deepcopy(net).double().eval()
    outs = []
    with torch.no_grad(), _threads(num_threads):
        for s in range(0, len(W), 256):
            xb = torch.from_numpy(np.ascontiguousarray(W[s : s + 256]))
            outs.append((net.embed(xb) if what == "embed" else net(xb)).numpy())
    return np.concatenate(outs)


def cross_entropy(out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The classifier's loss."""
    return F.cross_entropy(out, target)


def mse(out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The regressor's loss (of the standardised target)."""
    return F.mse_loss(out, target)


def device(name: str) -> torch.device:
    """The torch device of an estimator's ``device`` parameter (``"auto"``: CUDA when present)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(name)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r} requested but CUDA is not available")
    return dev
