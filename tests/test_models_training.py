"""models.train_model with as-commissioned baseline rows, severity up to the limit, the bound.

Tiny data (3 units x 2 operating points x 4 grades, 0.2 s at 5 kHz, orders <= 98):
the numbers say nothing about accuracy, only that baseline rows are references and never
training or test rows, that the variants use them as documented, and that a severity at
the limit is reported as ">= limit".
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from helpers import tiny_table

from features import FeatureExtractor
from models import evaluate_model, score_recording, train_model
from models.metrics import severity_metrics, severity_reading
from models.targets import is_test_row, target_values

FEATURES_5KHZ = {"max_order": 98}


@pytest.fixture(scope="module")
def table():
    return tiny_table(units=3, baseline=True)


def test_baseline_rows_are_references_never_training_or_test_rows(table):
    tm = train_model(table, "grade", "logistic", test_size=0.34, feature_params=FEATURES_5KHZ)
    train, test = tm.split
    roles = table["role"].to_numpy()
    assert (roles[train] == "test").all() and (roles[test] == "test").all()
    assert len(train) + len(test) == int((roles == "test").sum())
    held = set(table["unit_id"].iloc[test])
    r = tm.metadata["roles"]
    # One baseline per (unit, operating point): 2 per held-out unit, 2 per training unit.
    assert r == {
        "train_test_rows": len(train),
        "train_baseline_rows": 2 * (3 - len(held)),
        "held_out_test_rows": len(test),
        "held_out_baseline_rows": 2 * len(held),
    }
    assert tm.metadata["baseline_reference"] == "as_commissioned"
    assert tm.metadata["baseline_match"] == "same_op"
    assert tm.validation["baseline"]["n"] == len(test)
    assert tm.validation["baseline"]["n_baseline"] == 2 * len(held)
    # The stored validation is what evaluate_model finds on the held-out units' rows
    # with their baseline rows as references.
    rows = table[table["unit_id"].isin(held)]
    rep = evaluate_model(tm.models["baseline"], rows, "grade")
    assert rep.n == len(test) and rep.n_baseline == 2 * len(held)
    assert rep.overall == tm.validation["baseline"]["overall"]


def test_the_baseline_variant_references_the_unit_as_commissioned(table):
    """Its referenced features are those against the unit's own role == "baseline" row."""
    tm = train_model(
        table,
        "beyond_limit",
        "logistic",
        variants=("baseline",),
        test_size=0.34,
        feature_params=FEATURES_5KHZ,
    )
    ext = tm.models["baseline"][0]
    u0 = table[table["unit_id"] == 0]
    out = ext.transform(u0)
    c, ref = "P7_z__order__amp_14", "P7_z__order_ref__amp_14"
    absolute = FeatureExtractor(max_order=98, groups=("order",)).fit(u0).transform(u0)
    for op in (0, 1):
        here = (u0["operating_point"] == op).to_numpy()
        b = absolute[c][here & (u0["role"] == "baseline").to_numpy()].iloc[0]
        np.testing.assert_allclose(out[ref][here], absolute[c][here] / b, rtol=1e-12)
    # At another operating point: op 0 rows refer to op 1's baseline and vice versa.
    other = train_model(
        table,
        "beyond_limit",
        "logistic",
        variants=("baseline",),
        test_size=0.34,
        feature_params=FEATURES_5KHZ,
        baseline_match="other_op",
    )
    assert other.metadata["baseline_match"] == "other_op"
    out2 = other.models["baseline"][0].transform(u0)
    # (a baseline row itself is referenced to a baseline of its own cell: itself here)
    here = ((u0["operating_point"] == 0) & (u0["role"] == "test")).to_numpy()
    b1 = absolute[c][((u0["operating_point"] == 1) & (u0["role"] == "baseline")).to_numpy()]
    np.testing.assert_allclose(out2[ref][here], absolute[c][here] / b1.iloc[0], rtol=1e-12)


def test_without_baseline_rows_the_reference_is_one_other_healthy_recording():
    t = tiny_table(units=3)
    tm = train_model(
        t, "grade", "logistic", variants=("baseline",), test_size=0.34, feature_params=FEATURES_5KHZ
    )
    assert tm.metadata["baseline_reference"] == "lowest_grade"
    assert tm.metadata["roles"]["train_baseline_rows"] == 0


def test_one_class_on_a_side_of_the_split_is_refused(table):
    healthy = table[table["grade_index"] == 0]
    with pytest.raises(ValueError, match="cannot train a beyond_limit model"):
        train_model(
            healthy, "beyond_limit", "logistic", test_size=0.34, feature_params=FEATURES_5KHZ
        )


def test_severity_is_capped_at_the_limit_and_read_as_at_least_the_limit(table):
    lim = 8.0
    y = target_values(table, "severity", limit_factor=lim)
    assert (
        y.max() == pytest.approx(math.log(lim))
        and (
            y[table["wear_factor"] < lim]
            == np.log(table["wear_factor"])[table["wear_factor"] < lim]
        ).all()
    )
    # A prediction at the limit: no number, the interval open above.
    at = severity_reading(math.log(lim), lim, [-0.2, 0.3])
    assert at["severity"] is None and at["severity_at_limit"]
    assert at["severity_interval"][1] == math.inf
    below = severity_reading(math.log(3.0), lim, [-0.2, 0.3])
    assert below["severity"] == pytest.approx(3.0) and not below["severity_at_limit"]
    np.testing.assert_allclose(below["severity_interval"], [3 * math.exp(-0.2), 3 * math.exp(0.3)])
    # Metrics: below the limit against the truth; every row beyond it read ">= limit".
    truth = np.log([1.0, 2.0, 4.0, 64.0, 1000.0])
    pred = np.log([1.1, 2.0, 5.0, 9.0, 8.0])
    m = severity_metrics(truth, pred, lim)
    assert m["below_limit"]["n"] == 3 and m["n_below_limit"] == 3
    assert m["below_limit"]["mae_log"] == pytest.approx(np.mean(np.abs(np.log([1.1, 1.0, 1.25]))))
    assert m["beyond_limit_reported"] == 1.0
    assert m["mae_log"] == pytest.approx(np.mean(np.abs(np.log([1.1, 1.0, 1.25, 1.0, 1.0]))))


def test_a_worn_recording_scored_at_the_limit_has_no_severity_number(table):
    tm = train_model(
        table,
        "severity",
        "forest",
        variants=("scale_free",),
        test_size=0.34,
        feature_params=FEATURES_5KHZ,
        n_estimators=30,
    )
    # Without the manifest's value the limit is bracketed by the labels: the smallest
    # factor of a beyond-limit row (64 in this table, whose limit is 8).
    assert tm.metadata["limit_factor"] == 64.0
    tm = train_model(
        table,
        "severity",
        "forest",
        variants=("scale_free",),
        test_size=0.34,
        feature_params=FEATURES_5KHZ,
        n_estimators=30,
        limit_factor=8.0,
    )
    assert tm.metadata["limit_factor"] == 8.0
    import tempfile
    from pathlib import Path

    from models import load_bundle

    with tempfile.TemporaryDirectory() as tmp:
        bundle = load_bundle(tm.save(Path(tmp) / "sev.zip"))
    worn = table[(table["wear_factor"] == 64.0) & (table["unit_id"] == 0)].iloc[0]
    res = score_recording(
        bundle,
        {c: worn[c] for c in ("P1_x", "P4_y", "P7_z")},
        5000.0,
        shaft_hz=worn["omega"] / (2 * math.pi),
    )
    # Trained on log factors capped at log 8: a factor-64 recording is predicted at (or
    # near) the cap. Whatever the number, it is reported as the rule says.
    if res.severity_at_limit:
        assert res.severity is None and res.severity_interval[1] == math.inf
    else:
        assert 1.0 < res.severity < 8.0


def test_is_test_row_and_tables_without_roles():
    t = pd.DataFrame({"role": ["baseline", "test", "test"]})
    assert is_test_row(t).tolist() == [False, True, True]
    assert is_test_row(pd.DataFrame({"x": [1, 2]})).all()
