"""Wear-state classifiers and severity regressors: what each kind is, built unfitted.

``make_classifier(kind)`` / ``make_regressor(kind)`` build estimators that take the
generator's recording table (channel columns, ``fs``, ``omega``, and for the
``baseline`` variant ``unit_id``, ``operating_point``, ``grade_index``, ``role``):

* ``"logistic"`` (classifier only), ``"forest"``, ``"gbm"``: a
  ``sklearn.pipeline.Pipeline`` of a feature stage and a logistic regression whose ``C``
  is chosen on held-out pump units (``models.linear.GroupedLogisticCV``, ordinal over
  the grades), extremely randomised trees, or a histogram gradient boosting. The feature
  stage is ``features.FeatureExtractor`` -> ``features.LogAngleTransformer``
  (logarithms of amplitudes, (cos, sin) of phases) -> ``StandardScaler``; for the
  ``plain`` and ``scale_free`` variants it is wrapped in
  ``models.physics_projection.PhysicsProjection`` (``physics=True``, the default), which removes
  the feature directions that the physics model says pump-to-pump spread and the
  operating point move (steps ``features -> model``); else the steps are ``features ->
  additive -> scale -> model``;
* ``"cnn"``: ``models.cnn.CNNClassifier`` / ``CNNRegressor`` on the angle-domain
  synchronous average of each channel.

By default the feature models use the ``order`` group of the extractor (the piston
orders' amplitudes and phases, :data:`DEFAULT_FEATURES`): it is what carries the wear
signature across pump units; ``docs/models.md`` gives the measurements behind it.

Feature variants: ``"plain"`` (absolute features), ``"scale_free"`` (dimensionless
features only, for casings whose absolute level the simulator does not match; for the
CNN: each window normalised by its own RMS) and ``"baseline"`` (the absolute features
and the same referenced to a recording of the pump as commissioned; not for the CNN).

Severity: regressors are fitted on, and predict, the natural logarithm of the wear
factor up to the limit factor (``models.targets.target_values``); beyond the limit
the trajectories no longer change, and a prediction at the limit means ``>= limit``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sklearn.base import clone
from sklearn.ensemble import (
    ExtraTreesClassifier,
    ExtraTreesRegressor,
    HistGradientBoostingClassifier,
    HistGradientBoostingRegressor,
)
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from .cnn import CNNClassifier, CNNRegressor
from .kinds import CLASSIFIER_KINDS, REGRESSOR_KINDS, VARIANTS
from .linear import GroupedLogisticCV
from .physics_projection import PhysicsProjection

__all__ = [
    "CLASSIFIER_KINDS",
    "DEFAULT_FEATURES",
    "REGRESSOR_KINDS",
    "VARIANTS",
    "make_classifier",
    "make_model",
    "make_regressor",
]

#: ``features.FeatureExtractor`` hyperparameters of the feature models (overridable).
DEFAULT_FEATURES: dict[str, Any] = {"groups": ("order",)}
#: Share of the predicted nuisance variance that ``PhysicsProjection`` removes [1].
PHYSICS_VARIANCE = 0.99


def extractor_params(variant: str, feature_params: Mapping | None) -> dict[str, Any]:
    """The ``FeatureExtractor`` hyperparameters of a variant's feature stage."""
    return (
        {"scale_free": variant == "scale_free", "baseline": variant == "baseline"}
        | DEFAULT_FEATURES
        | dict(feature_params or {})
    )


def _extractor(variant: str, extractor: Any, feature_params: Mapping | None) -> Any:
    if extractor is not None:
        return clone(extractor)
    from features import FeatureExtractor  # the layer below; imported when first needed

    return FeatureExtractor(**extractor_params(variant, feature_params))


def _check(kind: str, variant: str, kinds: tuple[str, ...], what: str) -> None:
    if kind not in kinds:
        raise ValueError(f"{what} kind must be one of {', '.join(kinds)}, got {kind!r}")
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    if kind == "cnn" and variant == "baseline":
        raise ValueError("the CNN has no 'baseline' variant (use 'plain' or 'scale_free')")


def _pipeline(
    variant: str, extractor: Any, feature_params: Mapping | None, model: Any, physics: bool | None
) -> Pipeline:
    from features.transform import LogAngleTransformer

    ext = _extractor(variant, extractor, feature_params)
    if physics is None:
        physics = variant in ("plain", "scale_free") and extractor is None
    if physics:
        if variant == "baseline":
            raise ValueError(
                "physics=True is for the plain and scale_free variants (the "
                "baseline variant removes the unit's spread by its reference)"
            )
        return Pipeline(
            [
                ("features", PhysicsProjection(extractor=ext, variance=PHYSICS_VARIANCE)),
                ("model", model),
            ]
        )
    return Pipeline(
        [
            ("features", ext),
            ("additive", LogAngleTransformer()),
            ("scale", StandardScaler()),
            ("model", model),
        ]
    )


def make_classifier(
    kind: str,
    *,
    variant: str = "plain",
    random_state: int = 0,
    feature_params: Mapping | None = None,
    extractor: Any = None,
    physics: bool | None = None,
    **kw: Any,
) -> Any:
    """An unfitted wear-state classifier (grade or ``beyond_limit``).

    Parameters
    ----------
    kind : {"logistic", "forest", "gbm", "cnn"}
    variant : {"plain", "scale_free", "baseline"}
        Feature variant (``"baseline"`` not for ``"cnn"``).
    random_state : int
        Seed of the model.
    feature_params : mapping, optional
        ``features.FeatureExtractor`` hyperparameters over :data:`DEFAULT_FEATURES` (e.g.
        ``{"max_order": 98}`` for recordings sampled below 10 kHz); ignored for ``"cnn"``.
    extractor : transformer, optional
        Feature stage to use instead of ``features.FeatureExtractor`` (cloned; the
        variant and ``feature_params`` are then not applied; ignored for ``"cnn"``).
    physics : bool, optional
        Wrap the feature stage in ``PhysicsProjection`` (default: for the ``plain`` and
        ``scale_free`` variants of ``features.FeatureExtractor``).
    **kw
        Hyperparameters of the final model (``GroupedLogisticCV`` — e.g. ``order``, the
        grades from least to most worn, for an ordinal model —, ``ExtraTreesClassifier``,
        ``HistGradientBoostingClassifier`` or ``CNNClassifier``), overriding the defaults.

    Returns
    -------
    Pipeline or CNNClassifier
    """
    _check(kind, variant, CLASSIFIER_KINDS, "classifier")
    if kind == "cnn":
        params: dict[str, Any] = {
            "normalization": "window" if variant == "scale_free" else "channel"
        } | kw
        return CNNClassifier(random_state=random_state, **params)
    if kind == "forest":
        model = ExtraTreesClassifier(
            **(
                {
                    "n_estimators": 300,
                    "max_features": 0.3,
                    "class_weight": "balanced",
                    "random_state": random_state,
                }
                | kw
            )
        )
    elif kind == "gbm":
        model = HistGradientBoostingClassifier(
            **(
                {
                    "max_iter": 300,
                    "learning_rate": 0.05,
                    "max_leaf_nodes": 8,
                    "l2_regularization": 1.0,
                    "random_state": random_state,
                }
                | kw
            )
        )
    else:
        model = GroupedLogisticCV(**kw)
    return _pipeline(variant, extractor, feature_params, model, physics)


def make_regressor(
    kind: str,
    *,
    variant: str = "plain",
    random_state: int = 0,
    feature_params: Mapping | None = None,
    extractor: Any = None,
    physics: bool | None = None,
    **kw: Any,
) -> Any:
    """An unfitted severity regressor; fit it on, and it predicts, ``log(wear_factor)``.

    Parameters as ``make_classifier``, with ``kind`` in ``"forest"``
    (``ExtraTreesRegressor``), ``"gbm"`` (``HistGradientBoostingRegressor``) and
    ``"cnn"`` (``CNNRegressor``).
    """
    _check(kind, variant, REGRESSOR_KINDS, "regressor")
    if kind == "cnn":
        params: dict[str, Any] = {
            "normalization": "window" if variant == "scale_free" else "channel"
        } | kw
        return CNNRegressor(random_state=random_state, **params)
    if kind == "forest":
        model = ExtraTreesRegressor(
            **({"n_estimators": 300, "max_features": 0.3, "random_state": random_state} | kw)
        )
    else:
        model = HistGradientBoostingRegressor(
            **(
                {
                    "max_iter": 300,
                    "learning_rate": 0.05,
                    "max_leaf_nodes": 8,
                    "l2_regularization": 1.0,
                    "random_state": random_state,
                }
                | kw
            )
        )
    return _pipeline(variant, extractor, feature_params, model, physics)


def make_model(kind: str, target: str, **kw: Any) -> Any:
    """``make_regressor`` for ``target="severity"``, else ``make_classifier``."""
    return (make_regressor if target == "severity" else make_classifier)(kind, **kw)
