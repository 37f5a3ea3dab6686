"""models.make_classifier / make_regressor / train_model on the tiny simulated table."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import tiny_table
from sklearn.ensemble import (
    ExtraTreesClassifier,
    ExtraTreesRegressor,
    HistGradientBoostingClassifier,
)
from sklearn.preprocessing import StandardScaler
from sklearn.utils.estimator_checks import parametrize_with_checks

from features import FeatureExtractor
from features.transform import LogAngleTransformer
from models import OODDetector, evaluate_model, make_classifier, make_regressor, train_model
from models.cnn import CNNClassifier, CNNRegressor
from models.estimators import make_model
from models.linear import GroupedLogisticCV
from models.physics_projection import PhysicsProjection

FEATURES_5KHZ = {"max_order": 98}  # the tiny table is sampled at 5 kHz


@pytest.mark.parametrize(
    ("kind", "cls"),
    [
        ("forest", ExtraTreesClassifier),
        ("gbm", HistGradientBoostingClassifier),
        ("logistic", GroupedLogisticCV),
    ],
)
@pytest.mark.parametrize("variant", ["plain", "scale_free", "baseline"])
def test_classifiers_are_feature_additive_scaler_model_pipelines(kind, cls, variant):
    m = make_classifier(kind, variant=variant, random_state=3)
    if variant == "baseline":  # the reference removes the unit's spread: no projection
        assert [name for name, _ in m.steps] == ["features", "additive", "scale", "model"]
        fx, add, scale, model = (step for _, step in m.steps)
        assert isinstance(scale, StandardScaler) and isinstance(add, LogAngleTransformer)
    else:  # the physics projection holds the extractor, the additive scale and the scaler
        assert [name for name, _ in m.steps] == ["features", "model"]
        proj, model = (step for _, step in m.steps)
        assert isinstance(proj, PhysicsProjection) and proj.variance == 0.99
        fx = proj.extractor
        plain = make_classifier(kind, variant=variant, physics=False)
        assert [name for name, _ in plain.steps] == ["features", "additive", "scale", "model"]
    assert isinstance(fx, FeatureExtractor)
    assert fx.scale_free == (variant == "scale_free") and fx.baseline == (variant == "baseline")
    assert fx.groups == ("order",)  # models.DEFAULT_FEATURES
    assert isinstance(model, cls)
    if kind != "logistic":
        assert model.random_state == 3


def test_regressors_keyword_overrides_and_the_cnn():
    r = make_regressor("forest", n_estimators=7, feature_params={"max_order": 50})
    assert isinstance(r[-1], ExtraTreesRegressor) and r[-1].n_estimators == 7
    assert r[0].extractor.max_order == 50
    with pytest.raises(ValueError, match="physics=True"):
        make_classifier("logistic", variant="baseline", physics=True)
    c = make_classifier("cnn", variant="scale_free", max_epochs=3)
    assert isinstance(c, CNNClassifier) and c.normalization == "window" and c.max_epochs == 3
    assert isinstance(make_model("cnn", "severity"), CNNRegressor)
    assert isinstance(make_model("cnn", "grade"), CNNClassifier)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: make_classifier("svm"), "classifier kind must be one of"),
        (lambda: make_regressor("logistic"), "regressor kind must be one of"),
        (lambda: make_classifier("forest", variant="raw"), "variant must be one of"),
        (lambda: make_classifier("cnn", variant="baseline"), "no 'baseline' variant"),
    ],
)
def test_bad_kinds_and_variants(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@pytest.fixture(scope="module")
def table():
    return tiny_table(units=3, snrs=(np.inf, 30.0))


def test_train_model_holds_out_units_and_validates_each_variant(table):
    tm = train_model(
        table, "grade", "forest", test_size=0.34, feature_params=FEATURES_5KHZ, n_estimators=50
    )
    train, test = tm.split
    assert not set(table["unit_id"].iloc[train]) & set(table["unit_id"].iloc[test])
    assert set(tm.models) == set(tm.ood) == {"plain", "scale_free", "baseline"}
    assert all(isinstance(d, OODDetector) for d in tm.ood.values())
    meta = tm.metadata
    assert meta["grade_order"] == ["healthy", "mild", "moderate", "beyond"]
    assert meta["duration"] == 0.2 and meta["fs"] == 5000.0
    assert meta["channels"] == ["P1_x", "P4_y", "P7_z"]
    assert meta["n_test"] == len(test) == 16 and meta["split"]["held_out"]
    for v, est in tm.models.items():
        # The stored validation is that of the held-out unit ...
        rep = evaluate_model(est, table.iloc[test], "grade")
        assert tm.validation[v]["overall"] == rep.overall
        # ... and the wear grades of a new unit are recognised (16 recordings of 4 grades,
        # chance 0.25; the measured accuracy is 0.94 to 1 for every variant).
        assert rep.overall["accuracy"] >= 0.8


def test_severity_regressors_predict_the_log_factor(table):
    tm = train_model(
        table,
        "severity",
        "forest",
        variants=("scale_free",),
        test_size=0.34,
        feature_params=FEATURES_5KHZ,
        n_estimators=50,
    )
    _, test = tm.split
    pred = tm.models["scale_free"].predict(table.iloc[test])
    truth = np.log(table["wear_factor"].iloc[test].to_numpy())
    # Log factors span 0 .. 4.2 (predicting their mean gives an MAE of 1.3); measured 0.31.
    assert np.abs(pred - truth).mean() < 0.5
    lo, hi = tm.metadata["severity_interval_log"]["scale_free"]
    assert lo <= hi and tm.metadata["target_transform"] == "log"


def test_cnn_training_recipe(table):
    tm = train_model(
        table,
        "beyond_limit",
        "cnn",
        test_size=0.34,
        max_epochs=5,
        samples_per_rev=64,
        num_threads=1,
    )
    assert set(tm.models) == {"plain", "scale_free"}
    assert tm.metadata["labels"] == [False, True]
    assert tm.models["scale_free"].normalization == "window"
    assert "roc_auc" in tm.validation["plain"]["overall"]


def _ordinal_xfails(est):
    if est.order is None:
        return {}
    why = "the ordinal model's order names its classes (0, 1, 2); this check uses other labels"
    return {"check_dtype_object": why, "check_classifiers_classes": why}


@parametrize_with_checks(
    [
        GroupedLogisticCV(Cs=(0.1, 1.0), n_splits=2),
        GroupedLogisticCV(Cs=(1.0,), n_splits=2, order=(0, 1, 2)),
    ],
    expected_failed_checks=_ordinal_xfails,
)
def test_grouped_logistic_is_a_scikit_learn_classifier(estimator, check):
    check(estimator)


def test_grouped_logistic_chooses_C_on_held_out_groups():
    """Groups that differ by an offset the classes do not: only unseen groups reveal it."""
    rng = np.random.default_rng(0)
    n_groups, per = 12, 40
    g = np.repeat(np.arange(n_groups), per)
    y = np.tile(np.repeat([0, 1, 2, 3], per // 4), n_groups)
    offset = rng.normal(size=(n_groups, 6))[g]  # unit-to-unit spread in every feature
    X = (
        offset * 3
        + 0.6 * y[:, None] * np.array([1, 0, 0, 0, 0, 0])
        + rng.normal(size=(g.size, 6)) * 0.3
    )
    m = GroupedLogisticCV(order=(0, 1, 2, 3)).fit(X, y, groups=g)
    assert m.ordinal_ and m.C_ in m.Cs and np.isfinite(m.cv_scores_).all()
    P = m.predict_proba(X)
    np.testing.assert_allclose(P.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(P >= -1e-12)
    with pytest.raises(ValueError, match="not in order"):
        GroupedLogisticCV(order=(0, 1)).fit(X, y)
    with pytest.raises(ValueError, match="1 class"):
        GroupedLogisticCV().fit(X, np.zeros(len(y)))
