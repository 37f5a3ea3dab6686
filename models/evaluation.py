"""Honest evaluation: metrics, detectability against SNR, calibration, severity up to the limit.

Every function returns plain data (dicts, NumPy arrays, DataFrames); plotting belongs
to ``pipelines``. The splits that hold out whole pump units live in
:mod:`models.splits`.

Targets (``target_values``): ``"grade"`` (the grade names), ``"beyond_limit"``
(bool, the limit-trajectory detector; positive class ``True``) and ``"severity"``
(the natural logarithm of ``wear_factor``, at most that of the limit factor: beyond
the limit the phase trajectories change by less than 1 % per doubling of the factor,
so no recording tells 10 from 1e4; a severity at the limit reads ``>= limit``).
``mae_log`` is the mean absolute error of the log factor.

Rows with ``role == "baseline"`` (recordings of a unit as commissioned) serve as
references for the ``baseline`` variant and are never counted as test rows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from sklearn import metrics as skm

from .kinds import TARGETS
from .splits import _plain, apply_split


# ---------------------------------------------------------------- targets --
def target_values(
    table: pd.DataFrame, target: str, *, limit_factor: float | None = None
) -> np.ndarray:
    """The target of each row: grade names, ``beyond_limit`` (bool) or ``log(wear_factor)``.

    For ``"severity"`` with ``limit_factor`` [1], the log factor is capped at
    ``log(limit_factor)``: what the recordings can tell (see the module docstring).
    Raises ``ValueError`` for an unknown target or a missing column.
    """
    if target not in TARGETS:
        raise ValueError(f"target must be one of {', '.join(TARGETS)}, got {target!r}")
    col = {"grade": "grade", "beyond_limit": "beyond_limit", "severity": "wear_factor"}[target]
    if col not in table.columns:
        raise ValueError(f"table has no column {col!r} for target {target!r}")
    if target == "grade":
        return table["grade"].astype(str).to_numpy()
    if target == "beyond_limit":
        return table["beyond_limit"].astype(bool).to_numpy()
    f = pd.to_numeric(table["wear_factor"], errors="coerce").to_numpy(float)
    if not np.all(np.isfinite(f) & (f > 0)):
        raise ValueError("wear_factor must be finite and positive for the severity target")
    out = np.log(f)
    if limit_factor is not None:
        out = np.minimum(out, math.log(_limit(limit_factor)))
    return out


def _limit(limit_factor: Any) -> float:
    v = float(limit_factor)
    if not (math.isfinite(v) and v > 1):
        raise ValueError(f"limit_factor must be a number > 1, got {limit_factor!r}")
    return v


def is_test_row(table: pd.DataFrame) -> np.ndarray:
    """Boolean mask of the rows that count as test rows (``role != "baseline"``)."""
    if "role" not in table.columns:
        return np.ones(len(table), dtype=bool)
    return (table["role"].astype(str) != "baseline").to_numpy()


def with_references(table: pd.DataFrame, rows: np.ndarray) -> np.ndarray:
    """``rows`` plus the baseline rows of the units they belong to (sorted positions).

    The baseline variant references every recording to one of its unit's baseline
    recordings, so they go along with the rows they serve (never counted as test rows).
    """
    if "role" not in table.columns or "unit_id" not in table.columns:
        return np.sort(rows)
    units = set(table["unit_id"].iloc[rows])
    base = np.flatnonzero(~is_test_row(table) & table["unit_id"].isin(units).to_numpy())
    return np.union1d(rows, base)


def evaluation_rows(
    table: pd.DataFrame,
    metadata: Mapping[str, Any],
    identity: str | None,
    *,
    all_rows: bool = False,
) -> tuple[np.ndarray, str]:
    """The rows of ``table`` on which a saved model is evaluated, and what they are.

    On the dataset the model was trained on (``identity`` equals the dataset identity in
    the model's ``metadata``, which holds its ``split``) only the held-out part of the
    split counts; on any other dataset every test row does; ``all_rows`` takes every
    recording, training rows included. The baseline rows of the evaluated units go along
    (``with_references``).

    Parameters
    ----------
    table : DataFrame
        The dataset's recordings table.
    metadata : mapping
        The model file's metadata (``dataset``, ``split``).
    identity : str or None
        The identity of the dataset of ``table`` (its manifest's ``identity``).
    all_rows : bool
        Evaluate every recording.

    Returns
    -------
    rows : ndarray of int
        Sorted positions in ``table``.
    which : str
        A one-line description of the rows, for reports.
    """
    trained_on = (metadata.get("dataset") or {}).get("identity")
    is_test = is_test_row(table)
    if all_rows:
        rows, which = np.arange(len(table)), "all recordings (--all-rows; includes training rows)"
    elif trained_on == identity and metadata.get("split"):
        split = apply_split(table[is_test].reset_index(drop=True), metadata["split"])
        rows = np.flatnonzero(is_test)[split.test]
        which = f"held-out part of the training split: {split.description}"
    else:
        rows = np.arange(len(table))
        which = "all recordings (a dataset the model was not trained on)"
    rows = rows[is_test[rows]]
    if len(rows):
        rows = with_references(table, rows)
    return rows, which


def infer_limit_factor(table: pd.DataFrame) -> float | None:
    """The limit factor bracketed by a table's labels: the smallest ``wear_factor`` of its
    ``beyond_limit`` rows (None when it has none or lacks the columns)."""
    if not {"wear_factor", "beyond_limit"} <= set(table.columns):
        return None
    beyond = table["beyond_limit"].astype(bool).to_numpy()
    if not beyond.any():
        return None
    return float(pd.to_numeric(table["wear_factor"]).to_numpy(float)[beyond].min())


def grade_order(table: pd.DataFrame) -> list[str]:
    """Grade names ordered by ``grade_index`` (healthy first), for tables and confusion matrices."""
    if "grade_index" not in table.columns:
        return sorted(table["grade"].astype(str).unique().tolist())
    pairs = table[["grade_index", "grade"]].drop_duplicates().sort_values("grade_index")
    return [str(g) for g in pairs["grade"]]


# ---------------------------------------------------------------- metrics --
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


# ------------------------------------------------------------ whole model --
def evaluate_predictions(
    table: pd.DataFrame,
    target: str,
    y_pred: Any,
    proba: np.ndarray | None = None,
    *,
    classes: Sequence | None = None,
    labels: Sequence | None = None,
    limit_factor: float | None = None,
    n_bins: int = 10,
) -> dict:
    """Every metric of a target from predictions of ``table``'s rows (all of them test rows).

    See :func:`evaluate_model` for the result; ``proba`` columns follow ``classes``.
    """
    y = target_values(table, target)
    snr = table["snr_db"].to_numpy(float) if "snr_db" in table.columns else None
    out: dict[str, Any] = {"target": target, "n": int(len(table))}
    if target == "severity":
        yp = np.asarray(y_pred, dtype=float)
        out |= {
            "task": "regression",
            "overall": severity_metrics(y, yp, limit_factor),
            "y_true": y,
            "y_pred": yp,
            "proba": None,
            "limit_factor": limit_factor,
        }
        if snr is not None:
            cap = math.log(limit_factor) if limit_factor is not None else math.inf
            out["by_snr"] = metrics_by_snr(
                snr, np.minimum(y, cap), np.minimum(yp, cap), task="regression"
            )
        return out
    yp = np.asarray(y_pred)
    classes = list(classes) if classes is not None else sorted(set(yp.tolist()))
    labs = (
        list(labels)
        if labels is not None
        else (grade_order(table) if target == "grade" and "grade" in table.columns else classes)
    )
    labs = labs + [c for c in classes if c not in labs]
    if proba is not None and classes != labs:  # reorder columns to ``labs``
        full = np.zeros((len(yp), len(labs)))
        for j, c in enumerate(classes):
            full[:, labs.index(c)] = np.asarray(proba)[:, j]
        proba = full
    out |= {
        "task": "classification",
        "labels": labs,
        "y_true": y,
        "y_pred": yp,
        "proba": proba,
        "overall": classification_metrics(y, yp, proba=proba, labels=labs),
    }
    if snr is not None:
        out["by_snr"] = metrics_by_snr(snr, y, yp, proba=proba, task="classification", labels=labs)
    if proba is not None:
        curve = reliability_curve(y, proba, labs, n_bins=n_bins)
        out["reliability"] = curve
        out["ece"] = expected_calibration_error(curve)
        if len(labs) == 2:
            pos = _positive(labs)
            try:
                out["roc"] = roc_curve_data(y, proba[:, labs.index(pos)], positive=pos)
            except ValueError:
                out["roc"] = None
    return out


def predict_table(
    model: Any, table: pd.DataFrame, target: str
) -> tuple[np.ndarray, np.ndarray | None]:
    """``(labels or log factors, probabilities or None)`` of every row of ``table``.

    A classifier with ``predict_proba`` is run once: its label is the most probable class
    (what ``predict`` returns for scikit-learn's classifiers and the CNN).
    """
    if target == "severity":
        return np.asarray(model.predict(table), dtype=float), None
    if hasattr(model, "predict_proba"):
        proba = np.asarray(model.predict_proba(table))
        return np.asarray(model.classes_)[np.argmax(proba, axis=1)], proba
    return np.asarray(model.predict(table)), None


def evaluate_model(
    model: Any,
    table: pd.DataFrame,
    target: str,
    *,
    labels: Sequence | None = None,
    limit_factor: float | None = None,
    n_bins: int = 10,
) -> dict:
    """Predict ``table`` with ``model`` and compute every metric of its ``target``.

    Rows with ``role == "baseline"`` are predicted with the others (the ``baseline``
    variant references every row to one of them) but are not test rows: the metrics are
    those of the other rows, and ``n_baseline`` says how many references there were.

    Returns a dict of plain data: ``target``, ``task``, ``n`` (test rows), ``n_baseline``,
    ``overall`` (the metrics dict; for severity :func:`severity_metrics`), ``by_snr``
    (DataFrame, if the table has ``snr_db``), and for classifiers with ``predict_proba``:
    ``reliability`` (DataFrame), ``ece``, and for ``beyond_limit`` ``roc`` (DataFrame or
    None). Predictions are in ``y_true``/``y_pred`` (log factor for ``severity``),
    ``proba`` (ndarray or None).
    """
    yp, proba = predict_table(model, table, target)
    keep = is_test_row(table)
    classes = list(getattr(model, "classes_", [])) or None
    out = evaluate_predictions(
        table[keep],
        target,
        yp[keep],
        None if proba is None else proba[keep],
        classes=classes,
        labels=labels,
        limit_factor=limit_factor,
        n_bins=n_bins,
    )
    out["n_baseline"] = int((~keep).sum())
    return out


def severity_interval(
    y_true_log: Any, y_pred_log: Any, *, coverage: float = 0.9
) -> tuple[float, float]:
    """Residual quantiles ``(lo, hi)`` of log factor on held-out data (a split-conformal band).

    A new prediction ``p`` (log factor) gets the interval ``exp(p + lo) .. exp(p + hi)``
    of the factor, which covered about ``coverage`` of the held-out recordings.
    """
    if not 0.0 < float(coverage) < 1.0:
        raise ValueError(f"coverage must lie in (0, 1), got {coverage!r}")
    r = np.asarray(y_true_log, dtype=float) - np.asarray(y_pred_log, dtype=float)
    if r.size == 0:
        raise ValueError("severity_interval needs at least one held-out recording")
    a = (1.0 - float(coverage)) / 2
    lo, hi = np.quantile(r, [a, 1.0 - a])
    return float(lo), float(hi)
