"""The metrics of a wear model's predictions: classification, severity up to the limit,
detectability against SNR, reliability (calibration) and ROC.

Every function returns plain data (dicts, NumPy arrays, DataFrames). ``mae_log`` is the
mean absolute error of the log wear factor; beyond the limit factor a severity reads
``>= limit`` (``models.evaluation`` explains the targets).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from sklearn import metrics as skm

from .splits import _plain


def _limit(limit_factor: Any) -> float:
    v = float(limit_factor)
    if not (math.isfinite(v) and v > 1):
        raise ValueError(f"limit_factor must be a number > 1, got {limit_factor!r}")
    return v


def _positive(labels: Sequence) -> Any:
    """Positive class of a binary problem: ``True`` if present, else the last label."""
    return True if any(v is True or v is np.True_ for v in labels) else labels[-1]


def classification_metrics(
    y_true: Any, y_pred: Any, *, proba: np.ndarray | None = None, labels: Sequence | None = None
) -> dict:
    """Accuracy, macro-F1, confusion matrix and, for a binary detector, ROC-AUC and Brier score.

    Parameters
    ----------
    y_true, y_pred : array_like (n,)
        True and predicted labels.
    proba : ndarray (n, len(labels)), optional
        Predicted probabilities, columns in the order of ``labels``.
    labels : sequence, optional
        Label order (default: sorted union); the confusion matrix has rows = true,
        columns = predicted, in this order.

    Returns
    -------
    dict
        ``n``, ``accuracy``, ``macro_f1``, ``labels``, ``confusion_matrix`` (list of
        lists), ``recall`` per label, and for two labels with ``proba``:
        ``roc_auc`` (None if only one class is present) and ``brier``.
    """
    yt, yp = np.asarray(y_true), np.asarray(y_pred)
    if yt.shape != yp.shape or yt.ndim != 1:
        raise ValueError(
            f"y_true and y_pred must be 1-D of equal length, got {yt.shape}, {yp.shape}"
        )
    labs = list(labels) if labels is not None else sorted(set(yt.tolist()) | set(yp.tolist()))
    out: dict[str, Any] = {"n": int(yt.size)}
    if yt.size == 0:
        return out | {
            "accuracy": None,
            "macro_f1": None,
            "labels": labs,
            "confusion_matrix": [[0] * len(labs) for _ in labs],
            "recall": {},
        }
    cm = skm.confusion_matrix(yt, yp, labels=labs)
    out["accuracy"] = float(np.mean(yt == yp))
    out["macro_f1"] = float(skm.f1_score(yt, yp, labels=labs, average="macro", zero_division=0))
    out["labels"] = [_plain(v) for v in labs]
    out["confusion_matrix"] = cm.tolist()
    with np.errstate(invalid="ignore", divide="ignore"):
        rec = cm.diagonal() / cm.sum(axis=1)
    out["recall"] = {
        str(_plain(v)): (None if not np.isfinite(r) else float(r))
        for v, r in zip(labs, rec, strict=True)
    }
    if proba is not None and len(labs) == 2:
        p = np.asarray(proba, dtype=float)
        if p.shape != (yt.size, 2):
            raise ValueError(f"proba must have shape ({yt.size}, 2), got {p.shape}")
        pos = _positive(labs)
        score = p[:, labs.index(pos)]
        is_pos = yt == pos
        out["roc_auc"] = (
            float(skm.roc_auc_score(is_pos, score)) if 0 < is_pos.sum() < is_pos.size else None
        )
        out["brier"] = float(np.mean((score - is_pos) ** 2))
    return out


def regression_metrics(y_true_log: Any, y_pred_log: Any) -> dict:
    """Errors of the log wear factor: ``mae_log``, ``rmse_log``, ``median_ae_log``, ``r2``.

    ``factor_error = exp(mae_log)`` is the typical multiplicative error of the
    factor (1.0 is perfect; 2.0 means "within a factor of about 2").
    """
    yt = np.asarray(y_true_log, dtype=float)
    yp = np.asarray(y_pred_log, dtype=float)
    if yt.shape != yp.shape or yt.ndim != 1:
        raise ValueError(
            f"y_true_log and y_pred_log must be 1-D of equal length, got {yt.shape}, {yp.shape}"
        )
    if yt.size == 0:
        return {
            "n": 0,
            "mae_log": None,
            "rmse_log": None,
            "median_ae_log": None,
            "r2": None,
            "factor_error": None,
        }
    err = yp - yt
    mae = float(np.mean(np.abs(err)))
    r2 = float(skm.r2_score(yt, yp)) if yt.size > 1 and np.ptp(yt) > 0 else None
    return {
        "n": int(yt.size),
        "mae_log": mae,
        "rmse_log": float(np.sqrt(np.mean(err**2))),
        "median_ae_log": float(np.median(np.abs(err))),
        "r2": r2,
        "factor_error": float(math.exp(mae)),
    }


def severity_metrics(y_true_log: Any, y_pred_log: Any, limit_factor: float | None) -> dict:
    """Severity errors up to the limit and over all rows, with predictions read as the user is told.

    Parameters
    ----------
    y_true_log : array_like (n,)
        True log wear factors (not capped).
    y_pred_log : array_like (n,)
        Predicted log factors.
    limit_factor : float or None
        The limit factor [1]; None: plain ``regression_metrics`` of all rows.

    Returns
    -------
    dict
        ``regression_metrics`` of all rows with truth and prediction capped at the limit
        (a prediction at or above it reads ``>= limit``, right for every row beyond it),
        plus ``below_limit`` (the same for the rows with factor below the limit, truth not
        capped: the error a user sees), ``limit_factor``, ``n_below_limit``, and
        ``beyond_limit_reported``: the fraction of the rows beyond the limit whose
        prediction reads ``>= limit``.
    """
    yt = np.asarray(y_true_log, dtype=float)
    yp = np.asarray(y_pred_log, dtype=float)
    if limit_factor is None:
        return regression_metrics(yt, yp)
    cap = math.log(_limit(limit_factor))
    below = yt < cap - 1e-12
    out = regression_metrics(np.minimum(yt, cap), np.minimum(yp, cap))
    out["below_limit"] = regression_metrics(yt[below], np.minimum(yp[below], cap))
    out["limit_factor"] = float(limit_factor)
    out["n_below_limit"] = int(below.sum())
    beyond = ~below
    out["beyond_limit_reported"] = (
        float(np.mean(yp[beyond] >= cap - 1e-9)) if beyond.any() else None
    )
    return out


def severity_reading(
    log_factor: float, limit_factor: float | None, interval_log: Sequence[float] | None = None
) -> dict:
    """How a severity prediction is reported: a factor, or ``>= limit`` at the limit.

    Returns ``{"severity": factor or None, "severity_at_limit": bool, "severity_interval":
    [lo, hi] or None}`` [1]; at the limit the factor is None (the recording cannot tell how
    far beyond it the wear is) and the interval runs from its lower end to infinity.
    """
    lo_hi = None
    if interval_log is not None:
        lo_hi = [math.exp(log_factor + interval_log[0]), math.exp(log_factor + interval_log[1])]
    if limit_factor is not None and log_factor >= math.log(_limit(limit_factor)) - 1e-9:
        lo = None if lo_hi is None else min(lo_hi[0], float(limit_factor))
        return {
            "severity": None,
            "severity_at_limit": True,
            "severity_interval": None if lo is None else [lo, math.inf],
        }
    return {
        "severity": math.exp(log_factor),
        "severity_at_limit": False,
        "severity_interval": lo_hi,
    }


def metrics_by_snr(
    snr_db: Any,
    y_true: Any,
    y_pred: Any,
    *,
    proba: np.ndarray | None = None,
    task: str = "classification",
    labels: Sequence | None = None,
) -> pd.DataFrame:
    """The detectability curve: metrics at each SNR [dB] (``inf`` = noiseless), one row each.

    Columns: ``snr_db``, ``n``, and ``accuracy``, ``macro_f1`` (+ ``roc_auc`` for a
    binary task with ``proba``) for ``task="classification"``, or ``mae_log``,
    ``rmse_log``, ``r2`` for ``"regression"``. Rows sorted by SNR, noiseless last.
    """
    snr = np.asarray(snr_db, dtype=float)
    yt, yp = np.asarray(y_true), np.asarray(y_pred)
    if not (snr.shape == yt.shape == yp.shape) or snr.ndim != 1:
        raise ValueError("snr_db, y_true and y_pred must be 1-D of equal length")
    if task not in ("classification", "regression"):
        raise ValueError(f"task must be 'classification' or 'regression', got {task!r}")
    if np.any(np.isnan(snr)):
        raise ValueError("snr_db contains NaN")
    labs = list(labels) if labels is not None else sorted(set(yt.tolist()) | set(yp.tolist()))
    rows = []
    for s in np.unique(snr):
        m = snr == s
        if task == "classification":
            r = classification_metrics(
                yt[m], yp[m], labels=labs, proba=None if proba is None else np.asarray(proba)[m]
            )
            row = {
                "snr_db": float(s),
                "n": r["n"],
                "accuracy": r["accuracy"],
                "macro_f1": r["macro_f1"],
            }
            if "roc_auc" in r:
                row["roc_auc"] = r["roc_auc"]
        else:
            r = regression_metrics(yt[m], yp[m])
            row = {
                "snr_db": float(s),
                "n": r["n"],
                "mae_log": r["mae_log"],
                "rmse_log": r["rmse_log"],
                "r2": r["r2"],
            }
        rows.append(row)
    return pd.DataFrame(rows)


def reliability_curve(
    y_true: Any, proba: np.ndarray, labels: Sequence, *, n_bins: int = 10
) -> pd.DataFrame:
    """Reliability-diagram data: predicted probability against observed frequency, per bin.

    For two labels the predicted probability is that of the positive class
    (``True``, else the last label) and the frequency is the fraction of positives;
    for more labels it is the top-label confidence against the fraction of correct
    predictions. Bins are ``n_bins`` equal intervals of [0, 1]; empty bins are
    left out. Columns: ``bin_lower``, ``bin_upper``, ``count``, ``mean_predicted``,
    ``observed_frequency``. A calibrated model has ``mean_predicted`` close to
    ``observed_frequency``; see ``expected_calibration_error``.
    """
    yt = np.asarray(y_true)
    p = np.asarray(proba, dtype=float)
    labs = list(labels)
    if p.shape != (yt.size, len(labs)):
        raise ValueError(f"proba must have shape ({yt.size}, {len(labs)}), got {p.shape}")
    if isinstance(n_bins, bool) or int(n_bins) != n_bins or n_bins < 1:
        raise ValueError(f"n_bins must be a positive integer, got {n_bins!r}")
    if len(labs) == 2:
        pos = _positive(labs)
        conf = p[:, labs.index(pos)]
        hit = (yt == pos).astype(float)
    else:
        top = np.argmax(p, axis=1)
        conf = p[np.arange(yt.size), top]
        hit = (np.asarray(labs, dtype=object)[top] == yt.astype(object)).astype(float)
    edges = np.linspace(0.0, 1.0, int(n_bins) + 1)
    idx = np.clip(np.searchsorted(edges, conf, side="right") - 1, 0, int(n_bins) - 1)
    rows = []
    for b in range(int(n_bins)):
        m = idx == b
        if m.any():
            rows.append(
                {
                    "bin_lower": float(edges[b]),
                    "bin_upper": float(edges[b + 1]),
                    "count": int(m.sum()),
                    "mean_predicted": float(conf[m].mean()),
                    "observed_frequency": float(hit[m].mean()),
                }
            )
    return pd.DataFrame(
        rows, columns=["bin_lower", "bin_upper", "count", "mean_predicted", "observed_frequency"]
    )


def expected_calibration_error(curve: pd.DataFrame) -> float | None:
    """``sum_b (n_b / n) |observed_b - predicted_b|`` of a ``reliability_curve`` (None if empty)."""
    n = curve["count"].sum() if len(curve) else 0
    if n == 0:
        return None
    gap = (curve["observed_frequency"] - curve["mean_predicted"]).abs()
    return float((curve["count"] * gap).sum() / n)


def roc_curve_data(y_true: Any, score: Any, *, positive: Any = True) -> pd.DataFrame:
    """ROC curve of a detector: columns ``fpr``, ``tpr``, ``threshold`` (score of ``positive``)."""
    yt = np.asarray(y_true) == positive
    s = np.asarray(score, dtype=float)
    if yt.all() or not yt.any():
        raise ValueError("the ROC curve needs both classes among y_true")
    fpr, tpr, thr = skm.roc_curve(yt, s)
    return pd.DataFrame({"fpr": fpr, "tpr": tpr, "threshold": thr})
