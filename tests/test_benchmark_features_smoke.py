"""benchmarks.features without tsfresh: selection, our timing, the grouped CV, the report."""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd
import pytest

from benchmarks import features as bench
from features import FeatureExtractor
from pipelines.cli import UserError

GRADES = ("healthy", "mild", "moderate", "limit")


def _meta(units: int = 5, per_cell: int = 6) -> pd.DataFrame:
    rows = [
        {"unit_id": u, "grade": g, "grade_index": gi}
        for u in range(units)
        for gi, g in enumerate(GRADES)
        for _ in range(per_cell)
    ]
    return pd.DataFrame(rows)


def _spread(counts: pd.Series) -> int:
    return int(counts.max() - counts.min())


def test_selection_is_stratified_covers_every_unit_and_is_deterministic():
    meta = _meta()  # 5 units x 4 grades x 6 = 120 rows, equal cells
    sel = bench.select_recordings(meta, 50, seed=0)
    assert len(sel) == 50 and len(np.unique(sel)) == 50 and np.all(np.diff(sel) > 0)
    picked = meta.iloc[sel]
    # Equal cells: largest-remainder shares differ by at most one recording.
    assert _spread(picked["grade"].value_counts()) <= 1
    assert picked["unit_id"].nunique() == 5 and _spread(picked["unit_id"].value_counts()) <= 1
    assert _spread(picked.groupby(["grade", "unit_id"]).size()) <= 1
    assert np.array_equal(sel, bench.select_recordings(meta, 50, seed=0))
    assert not np.array_equal(sel, bench.select_recordings(meta, 50, seed=1))
    # Fewest possible: one per unit, still every unit and every grade.
    few = meta.iloc[bench.select_recordings(meta, 5, seed=3)]
    assert few["unit_id"].nunique() == 5 and few["grade"].nunique() == 4


def test_nested_subset_keeps_the_strata_and_unequal_cells_are_respected():
    meta = _meta(units=6, per_cell=12)  # the default dataset's shape: 288 rows
    data = meta.iloc[bench.select_recordings(meta, 200, seed=0)].reset_index(drop=True)
    sub = data.iloc[bench.select_recordings(data, 48, seed=0)]
    assert (sub.groupby(["grade", "unit_id"]).size() == 2).all()  # 48 / 24 cells
    # A unit with only 2 recordings of "limit": its cell is never over-drawn, grades stay
    # proportional to their rows (70, 70, 70, 60 of 270 -> 52, 52, 52, 44 of 200 +- 1).
    uneven = pd.concat(
        [
            meta[~((meta.unit_id == 0) & (meta.grade == "limit"))],
            meta[(meta.unit_id == 0) & (meta.grade == "limit")].iloc[:2],
        ]
    )
    uneven = uneven.drop(uneven[(uneven.unit_id == 1) & (uneven.grade == "limit")].index[:10])
    got = uneven.iloc[bench.select_recordings(uneven, 200, seed=0)]
    assert len(got) == 200
    assert got[(got.unit_id == 0) & (got.grade == "limit")].shape[0] <= 2
    share = uneven["grade"].value_counts() * 200 / len(uneven)
    assert (abs(got["grade"].value_counts() - share) < 1).all()


def test_selection_rejects_impossible_sizes_and_missing_columns():
    meta = _meta(units=3, per_cell=2)
    for n in (0, 3, 25):  # below the 4 grades, above the 24 rows
        with pytest.raises(ValueError, match="n must be"):
            bench.select_recordings(meta, n)
    with pytest.raises(ValueError, match="unit_id"):
        bench.select_recordings(meta.drop(columns="unit_id"), 10)


def _recordings(n: int = 4, fs: float = 20000.0, duration: float = 0.2) -> pd.DataFrame:
    """Piston orders 7 and 14 of a 25 Hz shaft plus noise: 5 revolutions each."""
    rng = np.random.default_rng(0)
    t = np.arange(int(fs * duration)) / fs
    f = 25.0
    rows = []
    for i in range(n):
        chans = {
            c: (
                np.sin(2 * np.pi * 7 * f * t + i)
                + 0.3 * np.sin(2 * np.pi * 14 * f * t)
                + 0.01 * rng.standard_normal(t.size)
            ).astype(np.float32)
            for c in ("P1_x", "P7_z")
        }
        rows.append({"recording_id": f"r{i}", "fs": fs, "omega": 2 * np.pi * f, **chans})
    return pd.DataFrame(rows)


def test_time_ours_returns_the_extractors_features_serial_and_in_a_pool():
    table = _recordings()
    expected = FeatureExtractor(channels=["P1_x", "P7_z"]).fit_transform(table)
    feats, times = bench.time_ours(table, ["P1_x", "P7_z"], repeats=2)
    assert len(times) == 2 and all(t > 0 for t in times)
    pd.testing.assert_frame_equal(feats, expected)
    pooled, _ = bench.time_ours(table, ["P1_x", "P7_z"], workers=2, repeats=1)
    pd.testing.assert_frame_equal(pooled, expected)  # same rows, same order, same values


def test_grouped_cv_never_sees_the_held_out_unit():
    # 25 trees instead of the benchmark's 500 keep this fast; both cases below are decided by
    # the split (grade absent from training) or by a margin of 100 noise widths, not by luck.
    small = {**bench.FOREST, "n_estimators": 25}
    rng = np.random.default_rng(1)
    units = np.repeat(np.arange(3), 8)
    # Each unit has its own grade and a tight cluster of features: any split that put
    # rows of the held-out unit into training would predict them perfectly. Left out as a
    # group, its grade is absent from training, so every prediction must be wrong.
    X = units[:, None] + 1e-3 * rng.standard_normal((24, 3))
    leaky = bench.grouped_cv_accuracy(X, np.array(GRADES)[units], units, forest=small)
    assert leaky["accuracy"] == 0.0 and leaky["total"] == 24 and len(leaky["folds"]) == 3
    # Grade written into the features, every grade in every unit: perfectly learnable.
    grades = np.tile(np.arange(4), 6)
    good = bench.grouped_cv_accuracy(
        grades[:, None] + 0.01 * rng.standard_normal((24, 2)),
        np.array(GRADES)[grades],
        units,
        forest=small,
    )
    assert good["accuracy"] == 1.0 and good["stderr"] == 0.0


def test_missing_tsfresh_gives_a_clear_message():
    # The project's own interpreter must not have tsfresh (it is a benchmark-only dependency).
    with pytest.raises(UserError, match=r"tsfresh is not importable.*\.bench-venv"):
        bench.find_tsfresh_python(sys.executable)
    with pytest.raises(UserError, match="pip install"):
        bench.find_tsfresh_python("/nonexistent/python")


def test_report_states_extrapolation_and_verdicts():
    acc = {"accuracy": 0.5, "correct": 24, "total": 48, "folds": [0.25, 0.75], "stderr": 0.07}
    better = {**acc, "accuracy": 0.75, "correct": 36}
    result = {
        "n": 200,
        "seed": 0,
        "workers": 1,
        "tsfresh_n": 48,
        "rows": 288,
        "composition": "c",
        "composition_sub": "s",
        "units": 6,
        "channels": ["P1_x"],
        "samples": 20000,
        "features_ours": 10,
        "features_tsfresh": 700,
        "ours_s": 2.0,
        "ours_sub_s": 0.5,
        "est_s": 4.0,
        "est_sub_s": 1.0,
        "tsfresh_sub_s": 25.0,
        "tsfresh_s": 25.0 * 200 / 48,
        "tsfresh_info": {
            "tsfresh": "0",
            "n_jobs": 0,
            "python": "3",
            "numpy": "2",
            "pandas": "3",
            "nonfinite_values": 0,
            "nonfinite_columns": 0,
        },
        "accuracy": {
            "ours": better,
            "ours_sub": better,
            "est": acc,
            "est_sub": acc,
            "tsfresh_sub": acc,
        },
        "ours_nonfinite": 0,
        "same_subset_check": True,
        "cpus": 2,
        "load": 0.0,
    }
    text = bench.report(result)
    assert "x 200/48 (linear scaling)" in text and "104.2*" in text  # 25 s x 200/48
    assert "target >= 100x faster: NOT met (50x)" in text  # 25 s / 0.5 s on the same 48
    assert "accuracy no lower (on the 48 recordings both computed): met" in text
