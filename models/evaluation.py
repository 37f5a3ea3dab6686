"""Honest evaluation: splits that cannot leak, metrics, detectability against SNR, calibration.

Recordings of one simulated pump unit (one draw of the Table 1 tolerances) are
near-identical apart from wear and noise; a random split of rows would put the
same unit, at the same operating point, on both sides and measure memory, not
diagnosis. The splits here hold out whole groups (``group_split``,
``leave_units_out``) or a range of operating conditions
(``operating_range_split``). Every function returns plain data (dicts, NumPy
arrays, DataFrames); plotting belongs to ``pipelines``.

Targets (``target_values``): ``"grade"`` (the grade names), ``"beyond_limit"``
(bool, the limit-trajectory detector; positive class ``True``) and ``"severity"``
(the natural logarithm of ``wear_factor``: severity regressors predict log factor,
and ``mae_log`` is the mean absolute error of that logarithm).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from sklearn import metrics as skm

#: The three targets of the models.
TARGETS: tuple[str, ...] = ("grade", "beyond_limit", "severity")


# ---------------------------------------------------------------- targets --
def target_values(table: pd.DataFrame, target: str) -> np.ndarray:
    """The target of each row: grade names, ``beyond_limit`` (bool) or ``log(wear_factor)``.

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
    return np.log(f)


def grade_order(table: pd.DataFrame) -> list[str]:
    """Grade names ordered by ``grade_index`` (healthy first), for tables and confusion matrices."""
    if "grade_index" not in table.columns:
        return sorted(table["grade"].astype(str).unique().tolist())
    pairs = table[["grade_index", "grade"]].drop_duplicates().sort_values("grade_index")
    return [str(g) for g in pairs["grade"]]


# ----------------------------------------------------------------- splits --
@dataclass(frozen=True)
class Split:
    """Row positions of a train/test split and what was held out.

    ``train, test = split`` unpacks it, and a list of splits can be given to
    scikit-learn as ``cv=``.

    Attributes
    ----------
    train, test : ndarray of int
        Positions (``table.iloc``) of the training and test rows.
    kind : str
        ``"group"`` or ``"operating_range"``.
    held_out : dict
        Column -> held-out values (``"group"``), or ``{column: [lo, hi]}`` of the test
        range (``"operating_range"``).
    description : str
        One line for reports.
    dropped : int
        Rows in neither part (a multi-column group split drops rows that share a
        value with both sides).
    """

    train: np.ndarray
    test: np.ndarray
    kind: str
    held_out: dict
    description: str
    dropped: int = 0
    params: dict = field(default_factory=dict)

    def __iter__(self) -> Iterator[np.ndarray]:
        return iter((self.train, self.test))

    def to_dict(self) -> dict:
        """JSON-able description (kind, held-out values, parameters, sizes) to store."""
        return {"kind": self.kind, "held_out": self.held_out, "params": self.params,
                "description": self.description, "n_train": int(self.train.size),
                "n_test": int(self.test.size), "dropped": int(self.dropped)}


def _columns(table: pd.DataFrame, by: str | Sequence[str]) -> list[str]:
    cols = [by] if isinstance(by, str) else list(by)
    if not cols:
        raise ValueError("by must name at least one column")
    missing = [c for c in cols if c not in table.columns]
    if missing:
        raise ValueError(f"table has no column(s) {', '.join(missing)} to group by")
    return cols


def _plain(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def _group_rows(table: pd.DataFrame, cols: list[str], held: dict[str, list]
                ) -> tuple[np.ndarray, np.ndarray, int]:
    in_test = np.ones(len(table), dtype=bool)
    in_train = np.ones(len(table), dtype=bool)
    for c in cols:
        isin = table[c].isin(held[c]).to_numpy()
        in_test &= isin
        in_train &= ~isin
    dropped = int(len(table) - in_test.sum() - in_train.sum())
    return np.flatnonzero(in_train), np.flatnonzero(in_test), dropped


def group_split(table: pd.DataFrame, by: str | Sequence[str] = ("unit_id",), *,
                test_size: float = 0.25, seed: int = 0) -> Split:
    """Hold out whole groups: no value of any ``by`` column is on both sides.

    For each column of ``by``, a random ``test_size`` fraction of its distinct values
    (at least one, at most all but one) is held out. Test rows hold a held-out value
    in every column; training rows hold none; rows with a mix are dropped. With the
    default ``by=("unit_id",)`` whole pump units are held out (and with them their
    operating points, which are drawn per unit).

    Parameters
    ----------
    table : DataFrame
        One row per recording.
    by : str or sequence of str
        Grouping column(s), e.g. ``"unit_id"`` or ``("unit_id", "operating_point")``.
    test_size : float
        Fraction of each column's distinct values held out [1], in (0, 1).
    seed : int
        Seed of the choice.
    """
    cols = _columns(table, by)
    if not 0.0 < float(test_size) < 1.0:
        raise ValueError(f"test_size must lie in (0, 1), got {test_size!r}")
    rng = np.random.default_rng(seed)
    held: dict[str, list] = {}
    for c in cols:
        values = np.sort(table[c].dropna().unique())
        if values.size < 2:
            raise ValueError(f"column {c!r} has {values.size} distinct value(s); a group split "
                             "needs at least 2")
        k = min(max(1, int(round(float(test_size) * values.size))), values.size - 1)
        held[c] = sorted(_plain(v) for v in rng.permutation(values)[:k])
    train, test, dropped = _group_rows(table, cols, held)
    if train.size == 0 or test.size == 0:
        raise ValueError(f"group split by {', '.join(cols)} leaves an empty side")
    desc = (f"grouped split by {', '.join(cols)}: held out "
            + "; ".join(f"{c} = {', '.join(map(str, held[c]))}" for c in cols)
            + f" ({test.size} test, {train.size} train rows" + (f", {dropped} dropped)"
                                                                 if dropped else ")"))
    return Split(train, test, "group", held, desc, dropped,
                 {"by": cols, "test_size": float(test_size), "seed": int(seed)})


def leave_units_out(table: pd.DataFrame, *, n_splits: int | None = None,
                    by: str = "unit_id", seed: int = 0) -> list[Split]:
    """Cross-validation folds that each hold out whole units (every unit is tested once).

    ``n_splits=None`` leaves one unit out per fold; otherwise the units are shuffled
    (``seed``) and dealt into ``n_splits`` folds.
    """
    (col,) = _columns(table, by)
    units = np.sort(table[col].dropna().unique())
    k = units.size if n_splits is None else int(n_splits)
    if not 2 <= k <= units.size:
        raise ValueError(f"n_splits must lie in [2, {units.size}] for {units.size} values of "
                         f"{col!r}, got {n_splits!r}")
    order = units if n_splits is None else np.random.default_rng(seed).permutation(units)
    folds = []
    for f in range(k):
        held = {col: sorted(_plain(v) for v in order[f::k])}
        train, test, _ = _group_rows(table, [col], held)
        desc = f"fold {f + 1}/{k}: held out {col} = {', '.join(map(str, held[col]))}"
        folds.append(Split(train, test, "group", held, desc, 0,
                           {"by": [col], "fold": f, "n_splits": k, "seed": int(seed)}))
    return folds


def operating_range_split(table: pd.DataFrame, column: str = "omega", *,
                          threshold: float | None = None, train: str = "low") -> Split:
    """Train on one range of an operating condition and test on the other.

    Rows with ``column <= threshold`` form the low range, the rest the high range
    (``threshold`` default: the median). ``train="low"`` trains on the low range
    and tests on the high one; ``"high"`` the reverse. Use it for ``omega``
    [rad/s], ``p1`` [Pa] or ``dp`` [Pa] to see whether a model extrapolates to
    speeds or pressures it has not seen.
    """
    (col,) = _columns(table, column)
    if train not in ("low", "high"):
        raise ValueError(f"train must be 'low' or 'high', got {train!r}")
    x = pd.to_numeric(table[col], errors="coerce").to_numpy(float)
    if not np.all(np.isfinite(x)):
        raise ValueError(f"column {col!r} must be numeric and finite")
    thr = float(np.median(x)) if threshold is None else float(threshold)
    low = x <= thr
    tr, te = (low, ~low) if train == "low" else (~low, low)
    if not tr.any() or not te.any():
        raise ValueError(f"threshold {thr!r} on {col!r} leaves an empty side "
                         f"(range {x.min()!r} .. {x.max()!r})")
    lo, hi = float(x[te].min()), float(x[te].max())
    rel = "<=" if train == "low" else ">"
    desc = (f"operating-range split on {col}: train {train} ({col} {rel} {thr:.6g}), "
            f"test {lo:.6g} .. {hi:.6g} ({te.sum()} test, {tr.sum()} train rows)")
    return Split(np.flatnonzero(tr), np.flatnonzero(te), "operating_range", {col: [lo, hi]},
                 desc, 0, {"column": col, "threshold": thr, "train": train})


def apply_split(table: pd.DataFrame, split: dict) -> Split:
    """Rebuild a stored split (``Split.to_dict()``) on ``table`` from what it held out."""
    kind, held, params = split.get("kind"), split.get("held_out"), split.get("params", {})
    if kind == "group" and isinstance(held, dict):
        cols = _columns(table, list(held))
        train, test, dropped = _group_rows(table, cols, held)
        return Split(train, test, "group", held, str(split.get("description", "")), dropped,
                     dict(params))
    if kind == "operating_range":
        return operating_range_split(table, params["column"], threshold=params["threshold"],
                                     train=params["train"])
    raise ValueError(f"unknown split description {split!r}")


# ---------------------------------------------------------------- metrics --
def _positive(labels: Sequence) -> Any:
    """Positive class of a binary problem: ``True`` if present, else the last label."""
    return True if any(v is True or v is np.True_ for v in labels) else labels[-1]


def classification_metrics(y_true: Any, y_pred: Any, *, proba: np.ndarray | None = None,
                           labels: Sequence | None = None) -> dict:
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
        raise ValueError(f"y_true and y_pred must be 1-D of equal length, got {yt.shape}, "
                         f"{yp.shape}")
    labs = list(labels) if labels is not None else sorted(set(yt.tolist()) | set(yp.tolist()))
    out: dict[str, Any] = {"n": int(yt.size)}
    if yt.size == 0:
        return out | {"accuracy": None, "macro_f1": None, "labels": labs,
                      "confusion_matrix": [[0] * len(labs) for _ in labs], "recall": {}}
    cm = skm.confusion_matrix(yt, yp, labels=labs)
    out["accuracy"] = float(np.mean(yt == yp))
    out["macro_f1"] = float(skm.f1_score(yt, yp, labels=labs, average="macro", zero_division=0))
    out["labels"] = [_plain(v) for v in labs]
    out["confusion_matrix"] = cm.tolist()
    with np.errstate(invalid="ignore", divide="ignore"):
        rec = cm.diagonal() / cm.sum(axis=1)
    out["recall"] = {str(_plain(v)): (None if not np.isfinite(r) else float(r))
                     for v, r in zip(labs, rec, strict=True)}
    if proba is not None and len(labs) == 2:
        p = np.asarray(proba, dtype=float)
        if p.shape != (yt.size, 2):
            raise ValueError(f"proba must have shape ({yt.size}, 2), got {p.shape}")
        pos = _positive(labs)
        score = p[:, labs.index(pos)]
        is_pos = yt == pos
        out["roc_auc"] = (float(skm.roc_auc_score(is_pos, score))
                          if 0 < is_pos.sum() < is_pos.size else None)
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
        raise ValueError(f"y_true_log and y_pred_log must be 1-D of equal length, got "
                         f"{yt.shape}, {yp.shape}")
    if yt.size == 0:
        return {"n": 0, "mae_log": None, "rmse_log": None, "median_ae_log": None, "r2": None,
                "factor_error": None}
    err = yp - yt
    mae = float(np.mean(np.abs(err)))
    r2 = float(skm.r2_score(yt, yp)) if yt.size > 1 and np.ptp(yt) > 0 else None
    return {"n": int(yt.size), "mae_log": mae, "rmse_log": float(np.sqrt(np.mean(err**2))),
            "median_ae_log": float(np.median(np.abs(err))), "r2": r2,
            "factor_error": float(math.exp(mae))}


def metrics_by_snr(snr_db: Any, y_true: Any, y_pred: Any, *, proba: np.ndarray | None = None,
                   task: str = "classification", labels: Sequence | None = None) -> pd.DataFrame:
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
            r = classification_metrics(yt[m], yp[m], labels=labs,
                                       proba=None if proba is None else np.asarray(proba)[m])
            row = {"snr_db": float(s), "n": r["n"], "accuracy": r["accuracy"],
                   "macro_f1": r["macro_f1"]}
            if "roc_auc" in r:
                row["roc_auc"] = r["roc_auc"]
        else:
            r = regression_metrics(yt[m], yp[m])
            row = {"snr_db": float(s), "n": r["n"], "mae_log": r["mae_log"],
                   "rmse_log": r["rmse_log"], "r2": r["r2"]}
        rows.append(row)
    return pd.DataFrame(rows)


def reliability_curve(y_true: Any, proba: np.ndarray, labels: Sequence, *,
                      n_bins: int = 10) -> pd.DataFrame:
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
            rows.append({"bin_lower": float(edges[b]), "bin_upper": float(edges[b + 1]),
                         "count": int(m.sum()), "mean_predicted": float(conf[m].mean()),
                         "observed_frequency": float(hit[m].mean())})
    return pd.DataFrame(rows, columns=["bin_lower", "bin_upper", "count", "mean_predicted",
                                       "observed_frequency"])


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
def evaluate_model(model: Any, table: pd.DataFrame, target: str, *,
                   labels: Sequence | None = None, n_bins: int = 10) -> dict:
    """Predict ``table`` with ``model`` and compute every metric of its ``target``.

    Returns a dict of plain data: ``target``, ``task``, ``n``, ``overall`` (the
    metrics dict), ``by_snr`` (DataFrame, if the table has ``snr_db``), and for
    classifiers with ``predict_proba``: ``reliability`` (DataFrame), ``ece``, and for
    ``beyond_limit`` ``roc`` (DataFrame or None). Predictions are in
    ``y_true``/``y_pred`` (log factor for ``severity``), ``proba`` (ndarray or None).
    A classifier with ``predict_proba`` is run once: its label is the most probable
    class (what ``predict`` returns for scikit-learn's classifiers and the CNN).
    """
    y = target_values(table, target)
    snr = table["snr_db"].to_numpy(float) if "snr_db" in table.columns else None
    out: dict[str, Any] = {"target": target, "n": int(len(table))}
    if target == "severity":
        yp = np.asarray(model.predict(table), dtype=float)
        out |= {"task": "regression", "overall": regression_metrics(y, yp),
                "y_true": y, "y_pred": yp, "proba": None}
        if snr is not None:
            out["by_snr"] = metrics_by_snr(snr, y, yp, task="regression")
        return out
    classes = list(getattr(model, "classes_", []))
    if hasattr(model, "predict_proba"):  # one pass; the label is the most probable class
        proba = np.asarray(model.predict_proba(table))
        yp = np.asarray(model.classes_)[np.argmax(proba, axis=1)]
    else:
        proba, yp = None, np.asarray(model.predict(table))
    labs = list(labels) if labels is not None else (
        grade_order(table) if target == "grade" and "grade" in table.columns else classes)
    labs = labs + [c for c in classes if c not in labs]
    if proba is not None and classes != labs:  # reorder columns to ``labs``
        full = np.zeros((len(yp), len(labs)))
        for j, c in enumerate(classes):
            full[:, labs.index(c)] = proba[:, j]
        proba = full
    out |= {"task": "classification", "labels": labs, "y_true": y, "y_pred": yp, "proba": proba,
            "overall": classification_metrics(y, yp, proba=proba, labels=labs)}
    if snr is not None:
        out["by_snr"] = metrics_by_snr(snr, y, yp, proba=proba, task="classification",
                                       labels=labs)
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


def severity_interval(y_true_log: Any, y_pred_log: Any, *, coverage: float = 0.9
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
