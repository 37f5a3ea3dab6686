"""benchmarks.detectability on a tiny design: folds by unit, roles, the report, the bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks import detectability as bench
from benchmarks._bound import log_factor_sd
from benchmarks._design import design_config, simulate_design
from models import leave_units_out


@pytest.fixture(scope="module")
def design():
    cfg = design_config(
        math.inf, units=4, recordings=1, seed=5, fs=5000.0, duration=0.5, harmonics=98
    )
    return cfg, simulate_design(cfg, workers=1, legacy=True, say=lambda *_: None)


def test_the_design_holds_baselines_features_and_averages(design):
    cfg, d = design
    # 4 units x 3 operating points x (1 baseline + 4 grades x 1 recording)
    assert len(d.meta) == 60 and (d.meta["role"] == "baseline").sum() == 12
    assert (d.meta.loc[d.meta["role"] == "baseline", "wear_factor"] == 1.0).all()
    assert d.absolute.shape[0] == 60 and d.legacy.shape[0] == 60
    assert d.revolutions.shape == (60, 7, bench.REV_SAMPLES)
    assert list(d.meta["recording_id"]) == sorted(d.meta["recording_id"])


@pytest.mark.parametrize(
    "row",
    [
        bench.Row("logistic plain", "logistic", "plain"),
        bench.Row("logistic baseline", "logistic", "baseline", "same_op"),
    ],
)
def test_every_test_row_is_predicted_once_by_a_model_that_never_saw_its_unit(design, row):
    cfg, d = design
    tests = d.meta[d.meta["role"] == "test"].reset_index(drop=True)
    folds = leave_units_out(tests, n_splits=2, seed=1)
    seen = []
    for tr, te in bench._fold_rows(d.meta, folds, None, 1):
        assert not set(d.meta["unit_id"].iloc[tr]) & set(d.meta["unit_id"].iloc[te])
        assert (d.meta["role"].iloc[np.r_[tr, te]] == "test").all()
        seen += list(te)
    assert sorted(seen) == list(np.flatnonzero((d.meta["role"] == "test").to_numpy()))
    r = bench.cross_validate(row, d, folds, cfg.channels, seed=1, threads=1, epochs=2)
    assert r["n"] == 48 and 0.0 <= r["accuracy"] <= 1.0 and 0.0 <= r["auc"] <= 1.0
    assert r["seconds_per_fold"] > 0


def test_the_report_states_each_target(design):
    cfg, d = design
    tests = d.meta[d.meta["role"] == "test"].reset_index(drop=True)
    folds = leave_units_out(tests, n_splits=2, seed=1)
    models = {}
    for row in (
        bench.Row("logistic plain", "logistic", "plain"),
        bench.Row("logistic baseline (same op)", "logistic", "baseline", "same_op"),
    ):
        r = bench.cross_validate(row, d, folds, cfg.channels, seed=1, threads=1, epochs=2)
        models[row.name] = {k: v for k, v in r.items() if k != "correct"} | {
            "row": bench.asdict(row),
            "_correct": r["correct"],
        }
    out = {
        "args": {"units": 4, "recordings": 1, "folds": 2, "seed": 1},
        "models": {"inf": models},
        "groups": {},
        "curve": {},
        "bound": {},
        "minirocket": {},
    }
    text = bench.report(out)
    assert "| logistic plain |" in text and "best without a baseline" in text
    assert "target 0.88" in text and "target 0.93" in text and "ROC-AUC" in text


def test_the_bound_falls_with_a_baseline_and_rises_with_noise():
    """Cramer-Rao: more data (a baseline) can only lower it; more noise can only raise it."""
    a = log_factor_sd(2.8, 20.0)
    b = log_factor_sd(2.8, 20.0, "same_op")
    c = log_factor_sd(2.8, 10.0)
    assert 0 < b < a < c
    # sigma scales with the noise where the data, not the prior, decide: 10 dB more noise
    # multiplies it by at most sqrt(10) (exactly that without the prior's help).
    assert c / a <= math.sqrt(10) * (1 + 1e-6)
