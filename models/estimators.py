"""Wear-state classifiers and severity regressors, and the training recipe the CLIs call.

``make_classifier(kind)`` / ``make_regressor(kind)`` build unfitted estimators that
take the generator's recording table (channel columns, ``fs``, ``omega``, and for
the ``baseline`` variant ``unit_id``, ``operating_point``, ``grade_index``):

* ``"forest"``, ``"gbm"``, ``"logistic"`` (classifier only): the
  ``sklearn.pipeline.Pipeline`` ``features -> scale -> model`` of
  ``features.FeatureExtractor``, ``StandardScaler`` and a random forest, a
  histogram gradient boosting or a logistic regression;
* ``"cnn"``: ``models.cnn.CNNClassifier`` / ``CNNRegressor`` on the raw signals.

Feature variants: ``"plain"`` (all features), ``"scale_free"`` (dimensionless
features only, for casings whose absolute level the simulator does not match;
for the CNN: each window normalised by its own RMS) and ``"baseline"`` (features
divided by those of a healthy recording of the same unit and operating point;
not for the CNN).

Severity: regressors are fitted on, and predict, the natural logarithm of the wear
factor (``models.evaluation.target_values(table, "severity")``); take ``exp`` of a
prediction for the factor.

``train_model`` is the whole recipe of ``pipelines.train``: grouped split, one
estimator per variant fitted on the training units, validation metrics on the
held-out units, an OOD detector per variant, and the metadata that ``models.save``
stores with them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.ensemble import (
    HistGradientBoostingClassifier,
    HistGradientBoostingRegressor,
    RandomForestClassifier,
    RandomForestRegressor,
)
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from .cnn import CNNClassifier, CNNRegressor, table_channels
from .evaluation import (
    Split,
    evaluate_model,
    grade_order,
    group_split,
    severity_interval,
    target_values,
)
from .guards import check_trainable
from .ood import OODDetector, fit_ood

#: Feature variants.
VARIANTS: tuple[str, ...] = ("plain", "scale_free", "baseline")
#: Estimator kinds of ``make_classifier`` and ``make_regressor``.
CLASSIFIER_KINDS: tuple[str, ...] = ("forest", "gbm", "logistic", "cnn")
REGRESSOR_KINDS: tuple[str, ...] = ("forest", "gbm", "cnn")
#: Coverage of the severity interval stored by ``train_model`` [1].
SEVERITY_COVERAGE = 0.9


def _extractor(variant: str, extractor: Any, feature_params: Mapping | None) -> Any:
    if extractor is not None:
        return clone(extractor)
    from features import FeatureExtractor  # the layer below; imported when first needed

    return FeatureExtractor(**({"scale_free": variant == "scale_free",
                                "baseline": variant == "baseline"} | dict(feature_params or {})))


def _check(kind: str, variant: str, kinds: tuple[str, ...], what: str) -> None:
    if kind not in kinds:
        raise ValueError(f"{what} kind must be one of {', '.join(kinds)}, got {kind!r}")
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    if kind == "cnn" and variant == "baseline":
        raise ValueError("the CNN has no 'baseline' variant (use 'plain' or 'scale_free')")


def _pipeline(variant: str, extractor: Any, feature_params: Mapping | None,
              model: Any) -> Pipeline:
    return Pipeline([("features", _extractor(variant, extractor, feature_params)),
                     ("scale", StandardScaler()), ("model", model)])


def make_classifier(kind: str, *, variant: str = "plain", random_state: int = 0,
                    feature_params: Mapping | None = None, extractor: Any = None,
                    **kw: Any) -> Any:
    """An unfitted wear-state classifier (grade or ``beyond_limit``).

    Parameters
    ----------
    kind : {"forest", "gbm", "logistic", "cnn"}
    variant : {"plain", "scale_free", "baseline"}
        Feature variant (``"baseline"`` not for ``"cnn"``).
    random_state : int
        Seed of the model.
    feature_params : mapping, optional
        More ``features.FeatureExtractor`` hyperparameters (e.g. ``{"max_order": 98}``
        for recordings sampled below 10 kHz); ignored for ``"cnn"``.
    extractor : transformer, optional
        Feature stage to use instead of ``features.FeatureExtractor`` (cloned; the
        variant and ``feature_params`` are then not applied; ignored for ``"cnn"``).
    **kw
        Hyperparameters of the final model (``RandomForestClassifier``,
        ``HistGradientBoostingClassifier``, ``LogisticRegression`` or
        ``CNNClassifier``), overriding the defaults here.

    Returns
    -------
    Pipeline or CNNClassifier
    """
    _check(kind, variant, CLASSIFIER_KINDS, "classifier")
    if kind == "cnn":
        params = {"normalization": "window" if variant == "scale_free" else "channel"} | kw
        return CNNClassifier(random_state=random_state, **params)
    if kind == "forest":
        model = RandomForestClassifier(**({"n_estimators": 300, "min_samples_leaf": 1,
                                           "class_weight": "balanced",
                                           "random_state": random_state} | kw))
    elif kind == "gbm":
        model = HistGradientBoostingClassifier(**({"max_iter": 200, "learning_rate": 0.1,
                                                   "random_state": random_state} | kw))
    else:
        model = LogisticRegression(**({"C": 1.0, "max_iter": 5000,
                                       "class_weight": "balanced"} | kw))
    return _pipeline(variant, extractor, feature_params, model)


def make_regressor(kind: str, *, variant: str = "plain", random_state: int = 0,
                   feature_params: Mapping | None = None, extractor: Any = None,
                   **kw: Any) -> Any:
    """An unfitted severity regressor; fit it on, and it predicts, ``log(wear_factor)``.

    Parameters as ``make_classifier``, with ``kind`` in ``"forest"``
    (``RandomForestRegressor``), ``"gbm"`` (``HistGradientBoostingRegressor``) and
    ``"cnn"`` (``CNNRegressor``).
    """
    _check(kind, variant, REGRESSOR_KINDS, "regressor")
    if kind == "cnn":
        params = {"normalization": "window" if variant == "scale_free" else "channel"} | kw
        return CNNRegressor(random_state=random_state, **params)
    if kind == "forest":
        model = RandomForestRegressor(**({"n_estimators": 300, "min_samples_leaf": 1,
                                          "random_state": random_state} | kw))
    else:
        model = HistGradientBoostingRegressor(**({"max_iter": 200, "learning_rate": 0.1,
                                                  "random_state": random_state} | kw))
    return _pipeline(variant, extractor, feature_params, model)


def make_model(kind: str, target: str, **kw: Any) -> Any:
    """``make_regressor`` for ``target="severity"``, else ``make_classifier``."""
    return (make_regressor if target == "severity" else make_classifier)(kind, **kw)


# ------------------------------------------------------------------ train --
@dataclass
class TrainedModel:
    """What ``train_model`` returns: fitted variants, OOD detectors, split, metrics, metadata.

    Attributes
    ----------
    models : dict of str to estimator
        Variant name -> estimator fitted on the training rows of ``split``.
    ood : dict of str to OODDetector
        Variant name -> detector fitted on that estimator's training representation.
    split : Split
        The grouped split used (train / held-out rows).
    validation : dict of str to dict
        Variant name -> metrics on the held-out rows (``models.evaluation.evaluate_model``
        without the per-row arrays).
    metadata : dict
        JSON-able facts for ``models.save``: target, kind, variants, labels, grade
        order, duration [s], fs [Hz], channels, split, seed, validation metrics,
        and for severity the interval ``severity_interval_log`` per variant.
    """

    models: dict[str, Any]
    ood: dict[str, OODDetector]
    split: Split
    validation: dict[str, dict]
    metadata: dict

    def save(self, path: str | Path, metadata: Mapping | None = None) -> Path:
        """``models.save`` of all variants and detectors with ``metadata`` added."""
        from .persist import save

        return save(self.models, path, self.metadata | dict(metadata or {}), ood=self.ood)


def _duration(table: pd.DataFrame) -> float:
    if "duration" in table.columns:
        return float(pd.to_numeric(table["duration"], errors="coerce").median())
    chans = table_channels(table)
    n = np.median([len(v) for v in table[chans[0]]])
    return float(n / pd.to_numeric(table["fs"]).median())


def _summary(report: dict) -> dict:
    keep = ("target", "task", "n", "overall", "labels", "ece")
    out = {k: report[k] for k in keep if k in report}
    if "by_snr" in report:
        out["by_snr"] = report["by_snr"].to_dict(orient="records")
    return out


def train_model(table: pd.DataFrame, target: str, kind: str = "forest", *,
                variants: Sequence[str] | None = None, split: Split | None = None,
                by: Sequence[str] = ("unit_id",), test_size: float = 0.25, seed: int = 0,
                ood_quantile: float = 0.99, feature_params: Mapping | None = None,
                extractor: Any = None, **kw: Any) -> TrainedModel:
    """Train one model per feature variant on the training units and validate on the others.

    Parameters
    ----------
    table : DataFrame
        The generator's recording table (``pandas.read_parquet(DIR)``).
    target : {"grade", "beyond_limit", "severity"}
    kind : {"forest", "gbm", "logistic", "cnn"}
    variants : sequence of str, optional
        Default: ``("plain", "scale_free", "baseline")``, or ``("plain", "scale_free")``
        for the CNN.
    split : Split, optional
        Default ``group_split(table, by, test_size=test_size, seed=seed)``: whole
        units held out.
    seed : int
        Seed of the split and of every estimator.
    ood_quantile : float
        Quantile of the OOD threshold [1] (see ``models.ood``).
    feature_params, extractor
        Passed to ``make_classifier`` / ``make_regressor``.
    **kw
        Hyperparameters of the final estimator.

    Returns
    -------
    TrainedModel
        The estimators are fitted on the training rows only, so that the held-out
        units stay available for ``pipelines.evaluate`` (``metadata["split"]``).
    """
    from simulate.dataset import split_roles

    table, _baselines = split_roles(table)  # baseline rows are never training or test rows
    table = table.reset_index(drop=True)
    y = target_values(table, target)
    variants = tuple(variants) if variants is not None else (
        ("plain", "scale_free") if kind == "cnn" else VARIANTS)
    if not variants:
        raise ValueError("variants must name at least one feature variant")
    split = split if split is not None else group_split(table, by, test_size=test_size, seed=seed)
    train, test = split
    check_trainable(table, y, train, test, target)  # one class would train a model that lies
    tr_table, te_table = table.iloc[train], table.iloc[test]
    groups = tr_table["unit_id"].to_numpy() if "unit_id" in table.columns else None
    models, oods, validation = {}, {}, {}
    intervals = {}
    for v in variants:
        est = make_model(kind, target, variant=v, random_state=seed,
                         feature_params=feature_params, extractor=extractor, **kw)
        if isinstance(est, Pipeline):  # Pipeline.fit, keeping the features for the detector
            feats = est[:-1].fit_transform(tr_table, y[train])
            est[-1].fit(feats, y[train])
            oods[v] = OODDetector(quantile=ood_quantile, random_state=seed).fit(
                feats, groups=groups)
        else:
            est.fit(tr_table, y[train])
            oods[v] = fit_ood(est, tr_table, groups=groups, quantile=ood_quantile,
                              random_state=seed)
        models[v] = est
        report = evaluate_model(est, te_table, target)
        validation[v] = _summary(report)
        if target == "severity":
            intervals[v] = list(severity_interval(report["y_true"], report["y_pred"],
                                                  coverage=SEVERITY_COVERAGE))
    first = models[variants[0]]
    meta: dict[str, Any] = {
        "target": target, "kind": kind, "variants": list(variants), "seed": int(seed),
        "duration": _duration(table), "fs": float(pd.to_numeric(table["fs"]).median()),
        "channels": table_channels(table), "split": split.to_dict(),
        "n_train": int(len(train)), "n_test": int(len(test)), "validation": validation,
        "ood_quantile": float(ood_quantile),
    }
    if target == "grade":
        meta["grade_order"] = grade_order(table)
    if hasattr(first, "classes_"):
        meta["labels"] = [v.item() if isinstance(v, np.generic) else v for v in first.classes_]
    if target == "severity":
        meta |= {"target_transform": "log", "severity_interval_log": intervals,
                 "severity_coverage": SEVERITY_COVERAGE}
    return TrainedModel(models, oods, split, validation, meta)
