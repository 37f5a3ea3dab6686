"""models.make_classifier / make_regressor / train_model on the tiny simulated table."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.ensemble import (
    HistGradientBoostingClassifier,
    RandomForestClassifier,
    RandomForestRegressor,
)
from sklearn.linear_model import LogisticRegression
from sklearn.preprocessing import StandardScaler
from test_models_data import tiny_table

from features import FeatureExtractor
from models import (
    CNNClassifier,
    CNNRegressor,
    OODDetector,
    evaluate_model,
    make_classifier,
    make_model,
    make_regressor,
    train_model,
)

FEATURES_5KHZ = {"max_order": 98}  # the tiny table is sampled at 5 kHz


@pytest.mark.parametrize(("kind", "cls"), [("forest", RandomForestClassifier),
                                           ("gbm", HistGradientBoostingClassifier),
                                           ("logistic", LogisticRegression)])
@pytest.mark.parametrize("variant", ["plain", "scale_free", "baseline"])
def test_classifiers_are_feature_scaler_model_pipelines(kind, cls, variant):
    m = make_classifier(kind, variant=variant, random_state=3)
    assert [name for name, _ in m.steps] == ["features", "scale", "model"]
    fx, scale, model = (step for _, step in m.steps)
    assert isinstance(fx, FeatureExtractor) and isinstance(scale, StandardScaler)
    assert fx.scale_free == (variant == "scale_free") and fx.baseline == (variant == "baseline")
    assert isinstance(model, cls)
    if kind != "logistic":
        assert model.random_state == 3


def test_regressors_keyword_overrides_and_the_cnn():
    r = make_regressor("forest", n_estimators=7, feature_params={"max_order": 50})
    assert isinstance(r[-1], RandomForestRegressor) and r[-1].n_estimators == 7
    assert r[0].max_order == 50
    c = make_classifier("cnn", variant="scale_free", max_epochs=3)
    assert isinstance(c, CNNClassifier) and c.normalization == "window" and c.max_epochs == 3
    assert isinstance(make_model("cnn", "severity"), CNNRegressor)
    assert isinstance(make_model("cnn", "grade"), CNNClassifier)


@pytest.mark.parametrize(("call", "match"), [
    (lambda: make_classifier("svm"), "classifier kind must be one of"),
    (lambda: make_regressor("logistic"), "regressor kind must be one of"),
    (lambda: make_classifier("forest", variant="raw"), "variant must be one of"),
    (lambda: make_classifier("cnn", variant="baseline"), "no 'baseline' variant"),
])
def test_bad_kinds_and_variants(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@pytest.fixture(scope="module")
def table():
    return tiny_table(units=3, snrs=(np.inf, 30.0))


def test_train_model_holds_out_units_and_validates_each_variant(table):
    tm = train_model(table, "grade", "forest", test_size=0.34, feature_params=FEATURES_5KHZ,
                     n_estimators=50)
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
        assert tm.validation[v]["overall"] == rep["overall"]
        # ... and the wear grades of a new unit are recognised (16 recordings of 4 grades,
        # chance 0.25; the measured accuracy is 0.94 to 1 for every variant).
        assert rep["overall"]["accuracy"] >= 0.8


def test_severity_regressors_predict_the_log_factor(table):
    tm = train_model(table, "severity", "forest", variants=("scale_free",), test_size=0.34,
                     feature_params=FEATURES_5KHZ, n_estimators=50)
    _, test = tm.split
    pred = tm.models["scale_free"].predict(table.iloc[test])
    truth = np.log(table["wear_factor"].iloc[test].to_numpy())
    # Log factors span 0 .. 4.2 (predicting their mean gives an MAE of 1.3); measured 0.31.
    assert np.abs(pred - truth).mean() < 0.5
    lo, hi = tm.metadata["severity_interval_log"]["scale_free"]
    assert lo <= hi and tm.metadata["target_transform"] == "log"


def test_cnn_training_recipe(table):
    tm = train_model(table, "beyond_limit", "cnn", test_size=0.34, max_epochs=5,
                     samples_per_rev=64, num_threads=1)
    assert set(tm.models) == {"plain", "scale_free"}
    assert tm.metadata["labels"] == [False, True]
    assert tm.models["scale_free"].normalization == "window"
    assert "roc_auc" in tm.validation["plain"]["overall"]
