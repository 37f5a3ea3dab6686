"""models.evaluation: leak-free splits and metrics checked on small known examples."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from models import evaluate_model, leave_units_out
from models.evaluation import severity_interval
from models.metrics import (
    classification_metrics,
    expected_calibration_error,
    metrics_by_snr,
    regression_metrics,
    reliability_curve,
    roc_curve_data,
)
from models.splits import apply_split, group_split, operating_range_split
from models.targets import grade_order, target_values


def _table(units=6, ops=3, grades=4, reps=2):
    rows = []
    for u, op, g, r in itertools.product(range(units), range(ops), range(grades), range(reps)):
        rows.append(
            {
                "unit_id": u,
                "operating_point": op,
                "grade_index": g,
                "grade": ["healthy", "mild", "moderate", "beyond"][g % 4],
                "wear_factor": 2.0 ** (3 * g),
                "beyond_limit": g == 3,
                "omega": 140.0 + 3 * op + u,
                "snr_db": [math.inf, 20.0][r],
            }
        )
    return pd.DataFrame(rows)


@pytest.mark.parametrize(("seed", "test_size"), [(0, 0.25), (1, 0.5), (7, 0.1), (3, 0.9)])
def test_group_split_never_puts_a_unit_on_both_sides(seed, test_size):
    t = _table()
    train, test = group_split(t, test_size=test_size, seed=seed)
    tr_units, te_units = set(t["unit_id"].iloc[train]), set(t["unit_id"].iloc[test])
    assert not tr_units & te_units
    assert tr_units | te_units == set(range(6)) and len(train) + len(test) == len(t)
    # round(test_size * 6) units held out, clipped to [1, 5].
    assert len(te_units) == min(max(1, round(test_size * 6)), 5)


def test_group_split_on_two_columns_is_disjoint_in_both():
    t = _table()
    s = group_split(t, ("unit_id", "operating_point"), test_size=0.34, seed=2)
    for col in ("unit_id", "operating_point"):
        assert not set(t[col].iloc[s.train]) & set(t[col].iloc[s.test])
    # 2 of 6 units and 1 of 3 operating points: test 2/6 * 1/3, train 4/6 * 2/3 of the rows.
    assert len(s.test) == len(t) * 2 // 18 and len(s.train) == len(t) * 8 // 18
    assert s.dropped == len(t) - len(s.test) - len(s.train)
    assert "held out unit_id" in s.description


def test_group_split_is_reproducible_and_rebuilt_from_its_description():
    t = _table()
    a, b = group_split(t, seed=5), group_split(t, seed=5)
    np.testing.assert_array_equal(a.test, b.test)
    c = apply_split(t, a.to_dict())
    np.testing.assert_array_equal(c.train, a.train)
    np.testing.assert_array_equal(c.test, a.test)


def test_bad_group_splits_raise():
    t = _table(units=1)
    with pytest.raises(ValueError, match="unit_id.*1 distinct"):
        group_split(t)
    with pytest.raises(ValueError, match="no column"):
        group_split(_table(), "pump")
    with pytest.raises(ValueError, match="test_size"):
        group_split(_table(), test_size=1.0)


def test_leave_units_out_tests_every_unit_exactly_once():
    t = _table()
    for n_splits, folds in ((None, 6), (3, 3)):
        splits = leave_units_out(t, n_splits=n_splits)
        assert len(splits) == folds
        tested = [u for s in splits for u in set(t["unit_id"].iloc[s.test])]
        assert sorted(tested) == list(range(6))
        for s in splits:
            assert not set(t["unit_id"].iloc[s.train]) & set(t["unit_id"].iloc[s.test])
            assert len(s.train) + len(s.test) == len(t)
    with pytest.raises(ValueError, match="n_splits"):
        leave_units_out(t, n_splits=7)


def test_operating_range_split_separates_the_ranges():
    t = _table()
    s = operating_range_split(t, "omega")
    thr = s.params["threshold"]
    assert thr == np.median(t["omega"])
    assert (t["omega"].iloc[s.train] <= thr).all() and (t["omega"].iloc[s.test] > thr).all()
    h = operating_range_split(t, "omega", threshold=144.0, train="high")
    assert (t["omega"].iloc[h.train] > 144).all() and (t["omega"].iloc[h.test] <= 144).all()
    assert h.held_out == {"omega": [140.0, 144.0]}
    with pytest.raises(ValueError, match="empty side"):
        operating_range_split(t, "omega", threshold=1e9)


def test_targets_and_grade_order():
    t = _table(units=1, ops=1, reps=1)
    assert grade_order(t) == ["healthy", "mild", "moderate", "beyond"]
    np.testing.assert_allclose(target_values(t, "severity"), np.log(2.0) * 3 * np.arange(4))
    assert target_values(t, "beyond_limit").tolist() == [False, False, False, True]
    with pytest.raises(ValueError, match="target must be one of"):
        target_values(t, "wear")


def test_classification_metrics_on_a_known_example():
    m = classification_metrics(["a", "a", "b", "b"], ["a", "b", "b", "b"], labels=["a", "b"])
    assert m["accuracy"] == 0.75
    # F1(a) = 2 * 1 * 0.5 / 1.5 = 2/3, F1(b) = 2 * (2/3) * 1 / (5/3) = 0.8.
    assert m["macro_f1"] == pytest.approx((2 / 3 + 0.8) / 2, rel=1e-12)
    assert m["confusion_matrix"] == [[1, 1], [0, 2]]
    assert m["recall"] == {"a": 0.5, "b": 1.0}


def test_detector_metrics_roc_auc_and_brier():
    y = [False, False, True, True]
    p_true = np.array([0.1, 0.4, 0.35, 0.8])
    m = classification_metrics(
        y, p_true >= 0.5, proba=np.column_stack([1 - p_true, p_true]), labels=[False, True]
    )
    # Of the 4 (positive, negative) pairs, 3 are ordered correctly (0.35 < 0.4 is not).
    assert m["roc_auc"] == pytest.approx(0.75)
    assert m["brier"] == pytest.approx(np.mean((p_true - [0, 0, 1, 1]) ** 2))
    roc = roc_curve_data(y, p_true)
    from sklearn.metrics import auc  # the trapezoid area (numpy < 2 has no np.trapezoid)

    assert auc(roc["fpr"], roc["tpr"]) == pytest.approx(0.75)


def test_regression_metrics_on_a_known_example():
    m = regression_metrics([0.0, 1.0, 2.0, 3.0], [0.5, 1.0, 1.0, 3.0])
    assert m["mae_log"] == pytest.approx(1.5 / 4)
    assert m["rmse_log"] == pytest.approx(math.sqrt(1.25 / 4))
    assert m["median_ae_log"] == pytest.approx(0.25)
    assert m["r2"] == pytest.approx(1 - 1.25 / 5.0)
    assert m["factor_error"] == pytest.approx(math.exp(0.375))


def test_metrics_by_snr_groups_and_orders_rows():
    snr = [math.inf, 10, 10, math.inf, 30, 30]
    yt = ["a", "a", "b", "b", "a", "b"]
    yp = ["a", "b", "b", "b", "b", "a"]
    df = metrics_by_snr(snr, yt, yp)
    assert df["snr_db"].tolist() == [10.0, 30.0, math.inf]
    assert df["n"].tolist() == [2, 2, 2] and df["accuracy"].tolist() == [0.5, 0.0, 1.0]
    reg = metrics_by_snr([0, 0, 5], [1.0, 2.0, 3.0], [1.0, 3.0, 3.5], task="regression")
    assert reg["mae_log"].tolist() == [0.5, 0.5]


def test_reliability_curve_and_calibration_error():
    y = np.array([1, 1, 0, 0, 1])
    p1 = np.array([0.95, 0.85, 0.15, 0.05, 0.55])
    curve = reliability_curve(y, np.column_stack([1 - p1, p1]), [0, 1], n_bins=2)
    # Bin [0, 0.5): p 0.15, 0.05 -> mean 0.1, no positives; [0.5, 1]: mean 0.7833, all positive.
    assert curve["count"].tolist() == [2, 3]
    np.testing.assert_allclose(curve["mean_predicted"], [0.1, (0.95 + 0.85 + 0.55) / 3])
    np.testing.assert_allclose(curve["observed_frequency"], [0.0, 1.0])
    ece = (2 * 0.1 + 3 * (1 - 2.35 / 3)) / 5
    assert expected_calibration_error(curve) == pytest.approx(ece)
    # Multi-class: top-label confidence against accuracy. Confidences 0.7 (x, right),
    # 0.8 (y, wrong) and 0.4 (z, right) fall in bins [0.6, 0.8), [0.8, 1] and [0.4, 0.6).
    P = np.array([[0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [0.3, 0.3, 0.4]])
    mc = reliability_curve(["x", "z", "z"], P, ["x", "y", "z"], n_bins=5)
    np.testing.assert_allclose(mc["bin_lower"], [0.4, 0.6, 0.8], rtol=1e-12)
    assert mc["mean_predicted"].tolist() == [0.4, 0.7, 0.8]
    assert mc["observed_frequency"].tolist() == [1.0, 1.0, 0.0]


def test_severity_interval_covers_the_chosen_fraction():
    rng = np.random.default_rng(0)
    r = rng.standard_normal(10000)
    lo, hi = severity_interval(r, np.zeros_like(r), coverage=0.9)
    # Quantiles 5 % and 95 % of a standard normal: -+1.645 (1e4 samples: +-0.03).
    assert lo == pytest.approx(-1.645, abs=0.05) and hi == pytest.approx(1.645, abs=0.05)


class _Oracle:
    """Predicts from the table's own labels, wrong for one row, with known probabilities."""

    classes_ = np.array([False, True])

    def predict_proba(self, table):
        p = np.where(table["beyond_limit"].to_numpy(), 0.9, 0.2)
        p[0] = 0.6  # a healthy row given 0.6: the one mistake
        return np.column_stack([1 - p, p])

    def predict(self, table):
        return self.predict_proba(table)[:, 1] >= 0.5


def test_evaluate_model_collects_every_metric():
    t = _table(units=1, ops=1)
    rep = evaluate_model(_Oracle(), t, "beyond_limit")
    assert rep.labels == [False, True]
    assert rep.overall["accuracy"] == pytest.approx(7 / 8)
    assert rep.overall["roc_auc"] == 1.0  # the scores still rank every positive first
    assert rep.by_snr["n"].tolist() == [4, 4]
    assert rep.roc is not None and rep.reliability["count"].sum() == 8
    assert rep.ece == pytest.approx(expected_calibration_error(rep.reliability))


def test_evaluation_rows_are_the_held_out_units_on_the_training_dataset():
    from models.targets import evaluation_rows

    t = _table(units=4, ops=1, grades=2, reps=1)
    t["role"] = "test"
    base = t.groupby("unit_id", as_index=False).first().assign(role="baseline")
    t = pd.concat([t, base], ignore_index=True)
    tests = t[t["role"] == "test"].reset_index(drop=True)
    split = group_split(tests, "unit_id", test_size=0.25, seed=0)
    held = set(split.held_out["unit_id"])
    meta = {"dataset": {"identity": "abc"}, "split": split.to_dict()}
    rows, which = evaluation_rows(t, meta, "abc")
    got = t.iloc[rows]
    # the held-out unit's test rows, and its baseline row as a reference
    assert set(got["unit_id"]) == held and "held-out part" in which
    assert (got["role"] == "baseline").sum() == len(held)
    assert (got["role"] == "test").sum() == (tests["unit_id"].isin(held)).sum()
    # another dataset: every test row (and every unit's baseline row) is evaluated
    rows, which = evaluation_rows(t, meta, "other")
    assert len(rows) == len(t) and "not trained on" in which
