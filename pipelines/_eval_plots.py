"""Figures of ``python -m pipelines.evaluate``: confusion, detectability, reliability, ROC.

Each function takes plain data (the dicts and DataFrames of
``models.evaluate_model``) and returns a ``matplotlib.figure.Figure`` on the Agg
canvas; saving is ``pipelines._figures.save`` (atomic). No learning logic here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ._figures import figure as _figure


def _snr_axis(snr: Sequence[float]) -> tuple[np.ndarray, list[str], float]:
    """x positions for SNR values with the noiseless case drawn at the right end."""
    s = np.asarray(snr, dtype=float)
    finite = s[np.isfinite(s)]
    top = (finite.max() + 10.0) if finite.size else 0.0
    x = np.where(np.isfinite(s), s, top)
    labels = [("noiseless" if not math.isfinite(v) else f"{v:g}") for v in s]
    return x, labels, top


def confusion(matrices: Mapping[str, np.ndarray], labels: Sequence[str], title: str) -> Figure:
    """Confusion matrices (rows true, columns predicted), one panel per variant, row-normalised."""
    k = len(matrices)
    fig = _figure(3.6 * k + 0.6, 3.6)
    axes = np.atleast_1d(fig.subplots(1, k, squeeze=False)[0])
    for ax, (variant, cm) in zip(axes, matrices.items(), strict=True):
        cm = np.asarray(cm, dtype=float)
        frac = cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)
        im = ax.imshow(frac, vmin=0, vmax=1, cmap="Blues")
        for i in range(cm.shape[0]):
            for j in range(cm.shape[1]):
                ax.text(
                    j,
                    i,
                    f"{int(cm[i, j])}",
                    ha="center",
                    va="center",
                    color="white" if frac[i, j] > 0.6 else "black",
                    fontsize=9,
                )
        ax.set_xticks(range(len(labels)), [str(v) for v in labels], rotation=30, ha="right")
        ax.set_yticks(range(len(labels)), [str(v) for v in labels])
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.set_title(variant)
    fig.colorbar(im, ax=axes, shrink=0.8, label="fraction of true class")
    fig.suptitle(title)
    return fig


def detectability(
    by_snr: Mapping[str, pd.DataFrame],
    metric: str,
    ylabel: str,
    title: str,
    chance: float | None = None,
) -> Figure:
    """A metric against SNR [dB], one line per variant (the detectability curve)."""
    fig = _figure(6.4, 4.0)
    ax = fig.subplots()
    labels = None
    for variant, df in by_snr.items():
        if df is None or len(df) == 0 or metric not in df:
            continue
        x, labels, _ = _snr_axis(df["snr_db"])
        ax.plot(x, df[metric], "o-", label=variant)
        xs = x
        if "n" in df:
            for xi, yi, ni in zip(x, df[metric], df["n"], strict=True):
                if yi is not None and np.isfinite(yi):
                    ax.annotate(
                        f"n={ni}",
                        (xi, yi),
                        textcoords="offset points",
                        xytext=(4, 4),
                        fontsize=7,
                        color="0.4",
                    )
    if labels is not None:
        ax.set_xticks(xs, labels)
    if chance is not None:
        ax.axhline(
            chance,
            color="0.5",
            ls=":",
            label="chance (majority class)" if metric == "accuracy" else "chance",
        )
    ax.set_xlabel("signal-to-noise ratio [dB]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    return fig


def reliability(curves: Mapping[str, pd.DataFrame], title: str) -> Figure:
    """Reliability diagram: observed frequency against predicted probability per bin."""
    fig = _figure(5.2, 4.4)
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], color="0.5", ls=":", label="perfectly calibrated")
    for variant, df in curves.items():
        if df is None or len(df) == 0:
            continue
        d = df[df["count"] > 0] if "count" in df else df
        ax.plot(d["mean_predicted"], d["observed_frequency"], "o-", label=variant)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("predicted probability")
    ax.set_ylabel("observed frequency")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    ax.set_title(title)
    return fig


def roc(curves: Mapping[str, tuple[pd.DataFrame, float | None]], title: str) -> Figure:
    """ROC curves of the limit-trajectory detector, one per variant, AUC in the legend."""
    fig = _figure(5.2, 4.4)
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], color="0.5", ls=":", label="chance")
    for variant, (df, auc) in curves.items():
        if df is None:
            continue
        lab = variant if auc is None else f"{variant} (AUC {auc:.3f})"
        ax.plot(df["fpr"], df["tpr"], label=lab)
    ax.set_xlabel("false positive rate")
    ax.set_ylabel("true positive rate")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(title)
    return fig


def severity_scatter(
    points: Mapping[str, tuple[np.ndarray, np.ndarray]],
    title: str,
    limit_factor: float | None = None,
) -> Figure:
    """Predicted against true wear factor (log axes), one panel per variant."""
    k = len(points)
    fig = _figure(3.8 * k + 0.4, 3.8)
    axes = np.atleast_1d(fig.subplots(1, k, squeeze=False)[0])
    for ax, (variant, (yt, yp)) in zip(axes, points.items(), strict=True):
        ft, fp = np.exp(yt), np.exp(yp)
        lo, hi = min(ft.min(), fp.min()) / 1.5, max(ft.max(), fp.max()) * 1.5
        ax.loglog([lo, hi], [lo, hi], color="0.5", ls=":")
        ax.scatter(ft, fp, s=10, alpha=0.6)
        if limit_factor:
            ax.axvline(limit_factor, color="C3", lw=0.8, ls="--", label="limit factor")
            ax.axhline(limit_factor, color="C3", lw=0.8, ls="--")
            ax.legend(loc="upper left")
        ax.set_xlabel("true wear factor [1]")
        ax.set_ylabel("predicted wear factor [1]")
        ax.set_title(variant)
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(title)
    return fig
