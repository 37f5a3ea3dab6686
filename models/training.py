"""The training recipe of ``pipelines.train``: held-out units, every variant, OOD, metadata.

``train_model`` splits the test rows of a recording table by pump unit (or by a range
of operating conditions), fits one estimator per feature variant on the training units,
validates each on the held-out units, fits an out-of-distribution detector per variant,
and gathers the metadata that ``models.save`` stores with them.

Rows with ``role == "baseline"`` (each unit as commissioned) are never training or
validation rows: the ``baseline`` variant references every row to one of them
(``features.reference``), at the same operating point or at another one
(``baseline_match``). The absolute features of every row are computed once and shared
by the variants.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from sklearn.pipeline import Pipeline

from .estimators import VARIANTS, make_model
from .evaluation import Evaluation, evaluate_model, evaluate_predictions, severity_interval
from .feature_stage import fit_feature_stage, reference_rule, shared_absolute_features, shared_stage
from .guards import check_trainable
from .ood import OODDetector, fit_ood
from .splits import Split, group_split, operating_range_split
from .targets import grade_order, infer_limit_factor, is_test_row, target_values, with_references

__all__ = [
    "SEVERITY_COVERAGE",
    "TrainedModel",
    "default_max_order",
    "held_out_speed_range",
    "train_model",
]

#: Coverage of the severity interval stored by ``train_model`` [1].
SEVERITY_COVERAGE = 0.9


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
        The split of the test rows (``table.iloc`` positions of the whole table).
    validation : dict of str to dict
        Variant name -> metrics on the held-out rows (``models.evaluation.evaluate_model``
        without the per-row arrays).
    metadata : dict
        JSON-able facts for ``models.save``: target, kind, variants, labels, grade
        order, duration [s], fs [Hz], channels, split, seed, validation metrics, the
        rows of each role used, the reference rule of the baseline variant, the limit
        factor, and for severity the interval ``severity_interval_log`` per variant.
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
    from features.tables import channel_columns

    chans = channel_columns(table)
    n = np.median([len(v) for v in table[chans[0]]])
    return float(n / pd.to_numeric(table["fs"]).median())


def _summary(report: Evaluation) -> dict:
    data = report.to_dict()
    keep = ("target", "task", "n", "n_baseline", "overall", "labels", "ece", "by_snr")
    return {k: data[k] for k in keep if k in data}


def _fit_final(model: Any, Z: np.ndarray, y: np.ndarray, groups: np.ndarray | None) -> None:
    if groups is not None and "groups" in inspect.signature(model.fit).parameters:
        model.fit(Z, y, groups=groups)
    else:
        model.fit(Z, y)


def train_model(
    table: pd.DataFrame,
    target: str,
    kind: str = "forest",
    *,
    variants: Sequence[str] | None = None,
    split: Split | None = None,
    by: Sequence[str] = ("unit_id",),
    test_size: float = 0.25,
    seed: int = 0,
    ood_quantile: float = 0.99,
    feature_params: Mapping | None = None,
    extractor: Any = None,
    limit_factor: float | None = None,
    baseline_match: str = "same_op",
    **kw: Any,
) -> TrainedModel:
    """Train one model per feature variant on the training units and validate on the others.

    Parameters
    ----------
    table : DataFrame
        The generator's recording table (``simulate.dataset.read_dataset``).
    target : {"grade", "beyond_limit", "severity"}
    kind : {"logistic", "forest", "gbm", "cnn"}
    variants : sequence of str, optional
        Default: ``("plain", "scale_free", "baseline")``, or ``("plain", "scale_free")``
        for the CNN.
    split : Split, optional
        A split of the table's test rows (positions among them); default
        ``group_split(test_rows, by, test_size=test_size, seed=seed)``: whole units.
    seed : int
        Seed of the split and of every estimator.
    ood_quantile : float
        Quantile of the OOD threshold [1] (see ``models.ood``).
    feature_params, extractor
        Passed to ``make_classifier`` / ``make_regressor``.
    limit_factor : float, optional
        The limit factor [1] (the dataset manifest's); default: the smallest wear factor
        of the ``beyond_limit`` rows. Severity targets are capped at it.
    baseline_match : {"same_op", "other_op"}
        Which as-commissioned recording references a row in the ``baseline`` variant.
    **kw
        Hyperparameters of the final estimator.

    Returns
    -------
    TrainedModel
        The estimators are fitted on the training rows only, so that the held-out
        units stay available for ``pipelines.evaluate`` (``metadata["split"]``).

    Raises
    ------
    ValueError
        For a classifier target with one class only among the training or the held-out
        rows, and for everything ``make_model`` and the split refuse.
    """
    table = table.reset_index(drop=True)
    test_pos = np.flatnonzero(is_test_row(table))
    if test_pos.size == 0:
        raise ValueError("the table holds no test rows (only role == 'baseline')")
    variants = (
        tuple(variants)
        if variants is not None
        else (("plain", "scale_free") if kind == "cnn" else VARIANTS)
    )
    if not variants:
        raise ValueError("variants must name at least one feature variant")
    limit = limit_factor if limit_factor is not None else infer_limit_factor(table)
    y = target_values(table, target, limit_factor=limit if target == "severity" else None)
    outer, tests = _outer_split(table, test_pos, y, target, split, by, test_size, seed)
    if kind == "logistic" and target == "grade" and "order" not in kw:
        kw = kw | {"order": grade_order(tests)}
    train, test = outer.train, outer.test
    fit = _VariantFit(
        table=table,
        y=y,
        train=train,
        test=test,
        groups=table["unit_id"].to_numpy()[train] if "unit_id" in table.columns else None,
        target=target,
        limit=limit,
        seed=seed,
        ood_quantile=ood_quantile,
        baseline_match=baseline_match,
    )
    shared = None
    models, oods, validation, intervals, rules = {}, {}, {}, {}, {}
    for v in variants:
        est = make_model(
            kind,
            target,
            variant=v,
            random_state=seed,
            feature_params=feature_params,
            extractor=extractor,
            **kw,
        )
        stage = shared_stage(est) if extractor is None else None
        if stage is not None and shared is None:
            shared = shared_absolute_features(table, feature_params)
        oods[v], rep, rule = fit.run(est, v, stage, shared)
        if rule is not None:
            rules[v] = rule
        models[v] = est
        validation[v] = _summary(rep)
        if target == "severity":
            intervals[v] = _severity_band(rep, limit)
    meta = _metadata(fit, kind, variants, outer, validation, rules, tests)
    first = models[variants[0]]
    if hasattr(first, "classes_"):
        meta["labels"] = [v.item() if isinstance(v, np.generic) else v for v in first.classes_]
    if target == "severity":
        meta |= _severity_metadata(intervals, limit)
    return TrainedModel(models, oods, outer, validation, meta)


def _severity_metadata(intervals: Mapping[str, Any], limit: float | None) -> dict[str, Any]:
    """The metadata of a severity model: log target, residual bands, coverage, cap."""
    return {
        "target_transform": "log",
        "severity_interval_log": intervals,
        "severity_coverage": SEVERITY_COVERAGE,
        "severity_cap": "log(limit_factor)" if limit is not None else None,
    }


def _outer_split(
    table: pd.DataFrame,
    test_pos: np.ndarray,
    y: np.ndarray,
    target: str,
    split: Split | None,
    by: Sequence[str],
    test_size: float,
    seed: int,
) -> tuple[Split, pd.DataFrame]:
    """The split as positions in the whole table, and the test rows (``role != baseline``,
    at ``test_pos``).

    ``split`` (or the default ``group_split`` of whole units) is of the test rows; the
    result is checked with ``models.guards.check_trainable``.
    """
    tests = table.iloc[test_pos].reset_index(drop=True)
    inner = split if split is not None else group_split(tests, by, test_size=test_size, seed=seed)
    train, test = test_pos[inner.train], test_pos[inner.test]
    outer = Split(
        train, test, inner.kind, inner.held_out, inner.description, inner.dropped, inner.params
    )
    check_trainable(table, y, train, test, target)  # every target, severity by its grades
    return outer, tests


@dataclass(frozen=True)
class _VariantFit:
    """What fitting one feature variant needs: the rows, targets, split and settings."""

    table: pd.DataFrame
    y: np.ndarray
    train: np.ndarray
    test: np.ndarray
    groups: np.ndarray | None
    target: str
    limit: float | None
    seed: int
    ood_quantile: float
    baseline_match: str

    def _ood(self) -> OODDetector:
        return OODDetector(quantile=self.ood_quantile, random_state=self.seed)

    def run(
        self, est: Any, variant: str, stage: str | None, shared: Any
    ) -> tuple[Any, Evaluation, str | None]:
        """Fit ``est`` (in place) and its OOD detector; ``(ood, validation, reference rule)``.

        With a shared feature ``stage`` the pipeline's features come from the shared
        absolute features; a pipeline of its own is fitted on the training rows with their
        references; a bare estimator on the training rows.
        """
        table, y, train, test, groups = self.table, self.y, self.train, self.test, self.groups
        target, limit = self.target, self.limit
        part_tr, part_te = with_references(table, train), with_references(table, test)
        if stage is not None:
            rule = None
            if stage == "extractor" and variant == "baseline":
                est[0].set_params(baseline_match=self.baseline_match)
            Z, Z_test = fit_feature_stage(est, stage, shared, table, train, test)
            if variant == "baseline":
                rule = reference_rule(shared[1], self.baseline_match)
            _fit_final(est[-1], Z, y[train], groups)
            ood = self._ood().fit(Z, groups=groups)
            rep = _validate(est[-1], Z_test, table.iloc[test], target, limit)
            return ood, dataclasses.replace(rep, n_baseline=int(part_te.size - test.size)), rule
        if isinstance(est, Pipeline):
            F = est[0].fit(table.iloc[part_tr]).transform(table.iloc[part_tr])
            keep = is_test_row(table.iloc[part_tr])
            Z = est[1:-1].fit_transform(F[keep])
            _fit_final(est[-1], Z, y[part_tr][keep], groups)
            ood = self._ood().fit(Z, groups=groups)
            return ood, evaluate_model(est, table.iloc[part_te], target, limit_factor=limit), None
        est.fit(table.iloc[train], y[train])
        ood = fit_ood(
            est,
            table.iloc[train],
            groups=groups,
            quantile=self.ood_quantile,
            random_state=self.seed,
        )
        return ood, evaluate_model(est, table.iloc[test], target, limit_factor=limit), None


def _severity_band(rep: Evaluation, limit: float | None) -> list[float]:
    """The held-out residual band [ln] of a severity model, from the rows below the limit."""
    below = rep.y_true < (np.log(limit) if limit is not None else np.inf)
    rows = below if below.any() else np.ones_like(below)
    return list(severity_interval(rep.y_true[rows], rep.y_pred[rows], coverage=SEVERITY_COVERAGE))


def _metadata(
    fit: _VariantFit,
    kind: str,
    variants: Sequence[str],
    outer: Split,
    validation: Mapping[str, Any],
    rules: Mapping[str, Any],
    tests: pd.DataFrame,
) -> dict[str, Any]:
    """The model file's metadata of a training (labels and severity fields added after)."""
    from features.tables import channel_columns

    table, train, test, limit = fit.table, fit.train, fit.test, fit.limit
    part_tr, part_te = with_references(table, train), with_references(table, test)
    units = table["unit_id"] if "unit_id" in table.columns else None
    meta: dict[str, Any] = {
        "target": fit.target,
        "kind": kind,
        "variants": list(variants),
        "seed": int(fit.seed),
        "duration": _duration(table),
        "fs": float(pd.to_numeric(table["fs"]).median()),
        "channels": channel_columns(table),
        "split": outer.to_dict(),
        "n_train": int(len(train)),
        "n_test": int(len(test)),
        "validation": validation,
        "ood_quantile": float(fit.ood_quantile),
        "n_train_units": None if units is None else int(units.iloc[train].nunique()),
        "roles": {
            "train_test_rows": int(len(train)),
            "train_baseline_rows": int(part_tr.size - train.size),
            "held_out_test_rows": int(len(test)),
            "held_out_baseline_rows": int(part_te.size - test.size),
        },
        "baseline_reference": rules.get("baseline"),
        "baseline_match": fit.baseline_match,
        "limit_factor": None if limit is None else float(limit),
    }
    if fit.target == "grade":
        meta["grade_order"] = grade_order(tests)
    return meta


def held_out_speed_range(table: pd.DataFrame, test_size: float) -> Split:
    """The split that trains on the low speeds and holds out the top ``test_size`` share.

    The threshold is the ``1 - test_size`` quantile of ``omega`` [rad/s]
    (``models.splits.operating_range_split``; ``pipelines.train --split operating-range``).
    """
    threshold = float(table["omega"].quantile(1.0 - test_size))
    return operating_range_split(table, "omega", threshold=threshold, train="low")


def default_max_order(manifest: Mapping[str, Any]) -> int:
    """The feature models' highest shaft order [1]: the dataset's ``harmonics`` (else 200)."""
    return int((manifest.get("config") or {}).get("harmonics", 200))


def _validate(
    final: Any, Z: np.ndarray, rows: pd.DataFrame, target: str, limit: float | None
) -> Evaluation:
    """Metrics of a fitted final estimator on held-out rows from their model inputs ``Z``."""
    if target == "severity":
        return evaluate_predictions(rows, target, final.predict(Z), limit_factor=limit)
    proba = final.predict_proba(Z) if hasattr(final, "predict_proba") else None
    pred = (
        np.asarray(final.classes_)[np.argmax(proba, axis=1)]
        if proba is not None
        else final.predict(Z)
    )
    return evaluate_predictions(rows, target, pred, proba, classes=list(final.classes_))
