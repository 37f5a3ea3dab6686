"""Honest evaluation: every metric of a model on the test rows of a table.

``evaluate_model`` / ``evaluate_predictions`` return an :class:`Evaluation` (a frozen
result, ``to_dict()`` for JSON); the metrics themselves are in :mod:`models.metrics`;
which rows are test rows and their targets (``target_values``: grade names,
``beyond_limit``, the log wear factor capped at the limit) in :mod:`models.targets`;
the report built from an evaluation in :mod:`models.report`; plotting belongs to
``pipelines``. The splits that hold out whole pump units live in :mod:`models.splits`.
``mae_log`` is the mean absolute error of the log factor.

Rows with ``role == "baseline"`` (recordings of a unit as commissioned) serve as
references for the ``baseline`` variant and are never counted as test rows.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from .metrics import (
    _positive,
    classification_metrics,
    expected_calibration_error,
    metrics_by_snr,
    reliability_curve,
    roc_curve_data,
    severity_metrics,
)
from .targets import grade_order, is_test_row, target_values

__all__ = [
    "Evaluation",
    "evaluate_model",
    "evaluate_predictions",
    "ood_rate",
    "predict_table",
    "severity_interval",
]


# ------------------------------------------------------------ whole model --
def _records(df: pd.DataFrame | None) -> list[dict] | None:
    return None if df is None else df.to_dict(orient="records")


def _array(a: np.ndarray | None) -> list | None:
    return None if a is None else np.asarray(a).tolist()


@dataclass(frozen=True)
class Evaluation:
    """Every metric of one target on the test rows of a table (``evaluate_model``).

    Attributes
    ----------
    target : str
        ``"grade"``, ``"beyond_limit"`` or ``"severity"``.
    task : str
        ``"classification"`` or ``"regression"`` (severity).
    n : int
        Test rows evaluated.
    overall : dict
        The metrics (:func:`classification_metrics`; for severity
        :func:`severity_metrics`).
    y_true, y_pred : ndarray (n,)
        Targets and predictions (log wear factor [1] for severity).
    proba : ndarray (n, labels) or None
        Class probabilities, columns in ``labels`` order.
    labels : list or None
        Class labels in order (classification).
    limit_factor : float or None
        The limit factor severity is capped at (regression).
    by_snr : DataFrame or None
        The metrics per SNR [dB] (when the table has ``snr_db``).
    reliability : DataFrame or None
        The reliability curve (classifiers with probabilities).
    ece : float or None
        Expected calibration error [1] of ``reliability``.
    roc : DataFrame or None
        ROC curve of a two-class target (None when it cannot be drawn).
    n_baseline : int or None
        Baseline (reference) rows predicted beside the test rows (``evaluate_model``).
    """

    target: str
    task: str
    n: int
    overall: dict
    y_true: np.ndarray
    y_pred: np.ndarray
    proba: np.ndarray | None = None
    labels: list | None = None
    limit_factor: float | None = None
    by_snr: pd.DataFrame | None = None
    reliability: pd.DataFrame | None = None
    ece: float | None = None
    roc: pd.DataFrame | None = None
    n_baseline: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-ready data: arrays as lists, tables as lists of records.

        A key is present where it applies: ``labels``, and with probabilities
        ``reliability``, ``ece`` (and for two classes ``roc``), for a classifier;
        ``limit_factor`` for severity; ``by_snr`` with an SNR column; ``n_baseline``
        from ``evaluate_model``.
        """
        out: dict[str, Any] = {"target": self.target, "n": self.n, "task": self.task}
        if self.task == "classification":
            out["labels"] = list(self.labels or [])
        out |= {
            "y_true": _array(self.y_true),
            "y_pred": _array(self.y_pred),
            "proba": _array(self.proba),
            "overall": self.overall,
        }
        if self.task == "regression":
            out["limit_factor"] = self.limit_factor
        if self.by_snr is not None:
            out["by_snr"] = _records(self.by_snr)
        if self.reliability is not None:
            out["reliability"] = _records(self.reliability)
            out["ece"] = self.ece
            if len(self.labels or []) == 2:
                out["roc"] = _records(self.roc)
        if self.n_baseline is not None:
            out["n_baseline"] = self.n_baseline
        return out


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
) -> Evaluation:
    """Every metric of a target from predictions of ``table``'s rows (all of them test rows).

    See :func:`evaluate_model` for the result; ``proba`` columns follow ``classes``.
    """
    y = target_values(table, target)
    snr = table["snr_db"].to_numpy(float) if "snr_db" in table.columns else None
    n = int(len(table))
    if target == "severity":
        yp = np.asarray(y_pred, dtype=float)
        by_snr = None
        if snr is not None:
            cap = math.log(limit_factor) if limit_factor is not None else math.inf
            by_snr = metrics_by_snr(snr, np.minimum(y, cap), np.minimum(yp, cap), task="regression")
        return Evaluation(
            target=target,
            task="regression",
            n=n,
            overall=severity_metrics(y, yp, limit_factor),
            y_true=y,
            y_pred=yp,
            limit_factor=limit_factor,
            by_snr=by_snr,
        )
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
    by_snr = curve = ece = roc = None
    if snr is not None:
        by_snr = metrics_by_snr(snr, y, yp, proba=proba, task="classification", labels=labs)
    if proba is not None:
        curve = reliability_curve(y, proba, labs, n_bins=n_bins)
        ece = expected_calibration_error(curve)
        if len(labs) == 2:
            pos = _positive(labs)
            try:
                roc = roc_curve_data(y, proba[:, labs.index(pos)], positive=pos)
            except ValueError:
                roc = None
    return Evaluation(
        target=target,
        task="classification",
        n=n,
        overall=classification_metrics(y, yp, proba=proba, labels=labs),
        y_true=y,
        y_pred=yp,
        proba=proba,
        labels=labs,
        by_snr=by_snr,
        reliability=curve,
        ece=ece,
        roc=roc,
    )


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
) -> Evaluation:
    """Predict ``table`` with ``model`` and compute every metric of its ``target``.

    Rows with ``role == "baseline"`` are predicted with the others (the ``baseline``
    variant references every row to one of them) but are not test rows: the metrics are
    those of the other rows, and ``n_baseline`` says how many references there were.

    Returns an :class:`Evaluation`: ``target``, ``task``, ``n`` (test rows),
    ``n_baseline``, ``overall`` (the metrics dict; for severity :func:`severity_metrics`),
    ``by_snr`` (DataFrame, if the table has ``snr_db``), and for classifiers with
    ``predict_proba``: ``reliability`` (DataFrame), ``ece``, and for ``beyond_limit``
    ``roc`` (DataFrame or None). Predictions are in ``y_true``/``y_pred`` (log factor for
    ``severity``), ``proba`` (ndarray or None). ``to_dict()`` gives it as JSON-ready data.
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
    return dataclasses.replace(out, n_baseline=int((~keep).sum()))


def ood_rate(model: Any, detector: Any, table: pd.DataFrame) -> float | None:
    """Fraction [1] of ``table``'s test rows that ``detector`` flags out of distribution.

    ``detector`` is the model's ``models.ood`` detector (a row is flagged when its score
    exceeds 1); None without one. The baseline rows are scored with the others (the
    baseline variant's features need them) but not counted.
    """
    if detector is None:
        return None
    from .ood import model_features, row_scores

    scores = row_scores(detector, model_features(model, table))[is_test_row(table)]
    return float(np.mean(scores > 1.0))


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
